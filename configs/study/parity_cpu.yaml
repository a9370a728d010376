# Peer parity, sized for a 2-core CPU: Brax's hopper (MJX), 16 envs, the massive learner
# otherwise (N = 2, LayerNorm critic, obs normalisation, Adam 3e-4, 8192 warm-up steps, 1M-row
# replay) at U = 2 and batch 256 (replay ratio 32, Playground's cheetah-run preset's), 5 seeds,
# 200k env steps. Our SAC rule with profile=brax beside Brax SAC (the same settings through
# dea_mjx.peer's like_ours), and beside our SAC rule with our own switches.
# cost_s: whole-cell seconds on a 2-core CPU.
name: parity_cpu
cells:
  - {task: hopper, algo: sac, name: sac-brax-profile, regime: massive, seeds: 5, steps: 200000, cost_s: 1100,
     extra: [ensemble_size=2, profile=brax, alpha_lr=0.0003, parallel_envs=16, updates_per_step=2, batch_size=256]}
  - {task: hopper, algo: brax-sac, seeds: 5, steps: 200000, cost_s: 1500,
     extra: {num_envs: 16, grad_updates_per_step: 2, batch_size: 256}}
  - {task: hopper, algo: sac, regime: massive, seeds: 5, steps: 200000, cost_s: 1100,
     extra: [profile=none, alpha_lr=0.0003, ensemble_size=2, parallel_envs=16, updates_per_step=2, batch_size=256]}
  # DEA (N = 10) with the same profile and cell shape: the aggregation rule the only difference
  # from the first row, a CPU proxy for the massive preset's DEA beside the peer (~3,400 s on a
  # 2-core CPU); it checkpoints at its evaluations so that a cut attempt resumes.
  - {task: hopper, algo: dea, name: dea-brax-profile, regime: massive, seeds: 5, steps: 200000, cost_s: 5400,
     extra: [profile=brax, alpha_lr=0.0003, kappa_critics=updated, parallel_envs=16, updates_per_step=2, batch_size=256, checkpoint_every=33334]}
  # The update shape at this scale: half the updates on twice the batch (the same rows per vector
  # step), against the DEA cell above; on the GPU the same question is ant/dea-u4-b1024.
  - {task: hopper, algo: dea, name: dea-u1-b512, regime: massive, seeds: 5, steps: 200000, cost_s: 2200,
     extra: [profile=brax, alpha_lr=0.0003, kappa_critics=updated, parallel_envs=16, updates_per_step=1, batch_size=512, checkpoint_every=33334]}
  # κ's steps read the critics from before this update's critic step (kappa_critics=pre_update):
  # two ensemble passes fewer per update (the launches benchmark's FLOPs fall by about a quarter),
  # against the DEA cell above; it becomes the massive preset's choice only if it learns as well.
  - {task: hopper, algo: dea, name: dea-kappa-pre-update, regime: massive, seeds: 5, steps: 200000, cost_s: 3600,
     extra: [profile=brax, alpha_lr=0.0003, parallel_envs=16, updates_per_step=2, batch_size=256, kappa_critics=pre_update,
             checkpoint_every=33334]}
  # α's step size at 1e-3 (Brax's is fixed at 3e-4; on both sides log α falls at Adam's full
  # step for much of a run), against the DEA cell above; on the GPU the same question is
  # ant/dea-alpha-lr-1e-3.
  - {task: hopper, algo: dea, name: dea-alpha-lr-1e-3, regime: massive, seeds: 5, steps: 200000, cost_s: 3600,
     extra: [profile=brax, kappa_critics=updated, parallel_envs=16, updates_per_step=2, batch_size=256, alpha_lr=0.001,
             checkpoint_every=33334]}
  # The massive preset as the ant search left it (α's step 1e-3, κ on the critics before the
  # critic step, profile=brax), at this cell's shape: the CPU's check of the preset on a second
  # task, against the DEA cell above and the peer.
  - {task: hopper, algo: dea, name: dea-preset, regime: massive, seeds: 5, steps: 200000, cost_s: 4300,
     extra: [parallel_envs=16, updates_per_step=2, batch_size=256, checkpoint_every=33334]}
  # The update shape's other way: twice the updates per vector step (U = 4, a transition read 64
  # times), against dea-preset above (U = 2, 32 times: the reads of cheetah-run's 128 envs at U = 8
  # and batch 512): the CPU's proxy for the GPU cells *-u16. Three seeds, to fit a session.
  - {task: hopper, algo: dea, name: dea-preset-u4, regime: massive, seeds: 3, steps: 200000, cost_s: 5000,
     extra: [parallel_envs=16, updates_per_step=4, batch_size=256, checkpoint_every=33334]}
  # The peer at the same U = 4: whether Brax SAC uses the extra updates as DEA does.
  - {task: hopper, algo: brax-sac, name: brax-sac-u4, seeds: 3, steps: 200000, cost_s: 1800,
     extra: {num_envs: 16, grad_updates_per_step: 4, batch_size: 256}}
  # Our SAC rule (N = 2) with the same preset at U = 4: whether the rise from twice the updates
  # is the ensemble's or the update count's (on the GPU's cheetah-run at U = 16 the SAC rule
  # rose as DEA did).
  - {task: hopper, algo: sac, name: sac-preset-u4, regime: massive, seeds: 3, steps: 200000, cost_s: 1800,
     extra: [ensemble_size=2, parallel_envs=16, updates_per_step=4, batch_size=256, checkpoint_every=33334]}
