{
 "env": "walker-run",
 "algo": "brax-sac",
 "seeds": 1,
 "seed": 3,
 "backend": "mjx",
 "ensemble_size": 2,
 "peer": "brax.training.agents.sac",
 "action_repeat": 1,
 "batch_size": 512,
 "discounting": 0.99,
 "episode_length": 1000,
 "grad_updates_per_step": 16,
 "learning_rate": 0.001,
 "max_replay_size": 1000000,
 "min_replay_size": 8192,
 "network_factory": {
  "q_network_layer_norm": true
 },
 "normalize_observations": true,
 "num_envs": 128,
 "num_evals": 7,
 "num_timesteps": 2000000,
 "reward_scaling": 1.0,
 "deterministic_eval": true,
 "num_eval_envs": 10
}
