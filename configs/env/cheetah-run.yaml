# cheetah-run under the massive regime, over its suite's settings (dm_control_suite.yaml):
# α's Adam step 3e-4, 1M rows of replay (the peer's) and 16 updates per vector step. DEA with
# them: 850, AULC 746 (the peer 813 / 673), against 794 / 677 at U = 8 and the suite's settings'
# 721 / 620 (5 seeds each; docs/results.md, "The preset's choices on cheetah-run and
# walker-run"). On walker-run α's step and the replay learned less, so they are cheetah-run's
# alone; U = 16 helped there too (configs/env/walker-run.yaml).
# Measured on Playground's port (mjx); the host's dm_control task reads none of it.
backends: [mjx]
massive:
  alpha_lr: 0.0003
  buffer_size: 1000000
  updates_per_step: 16
