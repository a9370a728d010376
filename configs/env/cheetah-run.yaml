# cheetah-run under the massive regime, over its suite's settings (dm_control_suite.yaml):
# α's Adam step 3e-4 and 1M rows of replay (the peer's). DEA with them: 794, AULC 677 against the
# suite's settings' 721 / 620 (5 seeds each; docs/results.md, "The preset's choices on
# cheetah-run and walker-run"); on walker-run the same two changes learned less, so they are
# cheetah-run's alone.
massive:
  alpha_lr: 0.0003
  buffer_size: 1000000
