# MuJoCo Playground's dm_control_suite ports on mjx (cheetah-run, walker-run, humanoid-run, ...):
# under the massive regime, the shape and step sizes of Playground's own SAC preset for them
# (mujoco_playground.config.dm_control_suite_params.brax_sac_config, which the peer runs:
# dea_mjx/peer.py): 128 envs, Adam 1e-3, 4M rows of replay; its batch 512, 8 updates per vector
# step, 8192 warm-up steps, obs normalisation and LayerNorm critic are the regime's already.
# On cheetah-run and walker-run DEA learned more with them than at the regime's ant-sized
# defaults (docs/results.md, massive mode). tests/test_cli.py checks them against Playground's.
massive:
  parallel_envs: 128
  actor_lr: 0.001
  critic_lr: 0.001
  buffer_size: 4194304
