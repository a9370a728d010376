# Paper Table 2, interactive regime: small ensemble, UTD 1, one env per seed, the real tasks on CPU MuJoCo.
backend: host
ensemble_size: 2
total_steps: 1000000
updates_per_step: 1
parallel_envs: 1
batch_size: 256
warmup_steps: 5000
buffer_size: 1000000
eval_every: 10000
