# walker-run under the massive regime, over its suite's settings (dm_control_suite.yaml): 16
# updates per vector step, as cheetah-run. DEA with it: 692, AULC 635 (the peer 650 / 494),
# against 647 / 539 at the suite's U = 8 (5 seeds each; docs/results.md, "The preset's choices
# on cheetah-run and walker-run"). α's step and the replay stay the suite's (1e-3, 4M rows):
# cheetah-run's 3e-4 and 1M rows learned less here.
# Measured on Playground's port (mjx); the host's dm_control task reads none of it.
backends: [mjx]
massive:
  updates_per_step: 16
