# Bisecting the parity cell (configs/study/parity_cpu.yaml): our SAC rule with profile=brax and
# one switch set back to ours, each beside hopper/sac-brax-profile there. Same sizes: Brax's
# hopper, 16 envs, U = 2, batch 256, 5 seeds, 200k env steps, on a 2-core CPU (cost_s).
name: parity_cpu_switches
cells:
  - {task: hopper, algo: sac, name: brax-but-target-entropy-scale, regime: massive, seeds: 5, steps: 200000, cost_s: 1100,
     extra: [ensemble_size=2, profile=brax, alpha_lr=0.0003, parallel_envs=16, updates_per_step=2, batch_size=256, target_entropy_scale=1.0]}
  - {task: hopper, algo: sac, name: brax-but-alpha-loss, regime: massive, seeds: 5, steps: 200000, cost_s: 1100,
     extra: [ensemble_size=2, profile=brax, alpha_lr=0.0003, parallel_envs=16, updates_per_step=2, batch_size=256, alpha_loss=log_alpha]}
  - {task: hopper, algo: sac, name: brax-but-truncation, regime: massive, seeds: 5, steps: 200000, cost_s: 1100,
     extra: [ensemble_size=2, profile=brax, alpha_lr=0.0003, parallel_envs=16, updates_per_step=2, batch_size=256, truncation=bootstrap]}
  - {task: hopper, algo: sac, name: brax-but-autoreset, regime: massive, seeds: 5, steps: 200000, cost_s: 1100,
     extra: [ensemble_size=2, profile=brax, alpha_lr=0.0003, parallel_envs=16, updates_per_step=2, batch_size=256, autoreset=fresh]}
  - {task: hopper, algo: sac, name: brax-but-warmup-actions, regime: massive, seeds: 5, steps: 200000, cost_s: 1100,
     extra: [ensemble_size=2, profile=brax, alpha_lr=0.0003, parallel_envs=16, updates_per_step=2, batch_size=256, warmup_actions=uniform]}
  - {task: hopper, algo: sac, name: brax-but-layer-norm-at, regime: massive, seeds: 5, steps: 200000, cost_s: 1100,
     extra: [ensemble_size=2, profile=brax, alpha_lr=0.0003, parallel_envs=16, updates_per_step=2, batch_size=256, layer_norm_at=pre_activation]}
  - {task: hopper, algo: sac, name: brax-but-policy-std, regime: massive, seeds: 5, steps: 200000, cost_s: 1100,
     extra: [ensemble_size=2, profile=brax, alpha_lr=0.0003, parallel_envs=16, updates_per_step=2, batch_size=256, policy_std=exp_clip]}
  - {task: hopper, algo: sac, name: brax-but-actor-critics, regime: massive, seeds: 5, steps: 200000, cost_s: 1100,
     extra: [ensemble_size=2, profile=brax, alpha_lr=0.0003, parallel_envs=16, updates_per_step=2, batch_size=256, actor_critics=updated]}
