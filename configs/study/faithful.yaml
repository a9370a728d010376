# The paper's protocol (one env per seed, batch 256) with the learner on a GPU and CPU MuJoCo
# envs on the device machine's CPUs. cost_s: whole-cell seconds on an H100/H200 (estimates).
name: faithful
cells:
  # Sample-efficient regime (N = 10, UTD 20), 25k env steps = 400k updates per seed after the
  # 5k-step warm-up. cost_s from the cells' H100 walls (363, 291, 274 s).
  - {task: Hopper-v5, algo: dea, regime: sample_efficient, seeds: 5, steps: 25000, cost_s: 370}
  - {task: Hopper-v5, algo: redq, regime: sample_efficient, seeds: 5, steps: 25000, cost_s: 300}
  - {task: Hopper-v5, algo: sac, regime: sample_efficient, seeds: 5, steps: 25000, cost_s: 280}
  # Interactive regime (N = 2, UTD 1), dm_control on CPU MuJoCo, 100k env steps.
  - {task: cheetah-run, algo: dea, regime: interactive, seeds: 10, steps: 100000, cost_s: 500,
     extra: [buffer_size=100000]}
  - {task: cheetah-run, algo: redq, regime: interactive, seeds: 10, steps: 100000, cost_s: 500,
     extra: [buffer_size=100000]}
  - {task: cheetah-run, algo: sac, regime: interactive, seeds: 10, steps: 100000, cost_s: 500,
     extra: [buffer_size=100000]}
