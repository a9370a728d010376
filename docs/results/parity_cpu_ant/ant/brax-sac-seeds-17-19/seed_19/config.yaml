{
 "env": "ant",
 "algo": "brax-sac",
 "seeds": 1,
 "seed": 19,
 "backend": "mjx",
 "ensemble_size": 2,
 "peer": "brax.training.agents.sac",
 "num_timesteps": 3000000,
 "num_envs": 1024,
 "grad_updates_per_step": 8,
 "batch_size": 512,
 "learning_rate": 0.0003,
 "discounting": 0.99,
 "tau": 0.005,
 "normalize_observations": true,
 "network_factory": {
  "q_network_layer_norm": true
 },
 "min_replay_size": 8192,
 "max_replay_size": 1000000,
 "num_evals": 7,
 "episode_length": 1000,
 "action_repeat": 1,
 "reward_scaling": 1.0,
 "deterministic_eval": true,
 "num_eval_envs": 100
}
