# Massively parallel MJX regime (ours): thousands of envs per seed on one GPU.
# Batch and updates per vector step follow the Playground DMC SAC preset's shape
# (batch 512, 8 updates per vector step), with obs normalisation and a LayerNorm critic.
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
