# Massively parallel MJX regime (ours): thousands of envs per seed on one GPU.
# Batch and updates per vector step follow the Playground DMC SAC preset's shape
# (batch 512, 8 updates per vector step), with obs normalisation and a LayerNorm critic.
# A task or suite may set its own values under this regime: configs/env/.
backend: mjx
parallel_envs: 1024
ensemble_size: 10
batch_size: 512
updates_per_step: 8
total_steps: 5000000
warmup_steps: 8192
buffer_size: 1000000
normalize_obs: true
critic_layer_norm: true
eval_every: 250000
log_every: 50000
# Brax SAC's choice for every switch where SAC implementations differ (configs/profile/brax.yaml):
# in this regime both our SAC rule and DEA learned more with them than with the paper's reading
# (docs/results.md, massive mode, ant). profile=none sets the switches back to the defaults.
profile: brax
# Chosen on ant (5 seeds, H100; docs/results.md, massive mode, the search): α's Adam step 1e-3
# instead of 3e-4 (8 updates per 1024-env step make few updates: at 3e-4 α falls, at up to
# about Adam's full step, for 2.25M steps of a 3M-step run, and the policy's entropy meets its
# target at 2.5M; at 1e-3 at 1.5M), and DEA's κ steps on the critics from before this update's
# critic step (two ensemble passes fewer per update; on ant it learned at least as well as the
# literal order, and level with it on the CPU's hopper cell). With both, DEA passed the peer on
# ant and walker-run's AULC, but on cheetah-run learned less than with α's step at 3e-4 (the
# cell dea-preset-alpha-lr-3e-4; docs/results.md, massive mode): 1e-3 wins on two tasks of three,
# and cheetah-run takes 3e-4 in its own file (configs/env/cheetah-run.yaml, with 1M rows and
# 16 updates per vector step, where DEA passes the peer). Playground's tasks
# take Playground's shape and step sizes (configs/env/dm_control_suite.yaml), and walker-run
# 16 updates per vector step as well (configs/env/walker-run.yaml).
alpha_lr: 0.001
kappa_critics: pre_update
