# Paper Table 2, sample-efficient regime: N = 10 critics, UTD 20, one env per seed.
backend: host
ensemble_size: 10
total_steps: 300000
updates_per_step: 20
parallel_envs: 1
batch_size: 256
warmup_steps: 5000
buffer_size: 1000000
eval_every: 5000
