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
