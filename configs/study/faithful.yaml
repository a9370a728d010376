# The paper's protocol (one env per seed, batch 256) with the learner on a GPU and CPU MuJoCo
# envs on the device machine's CPUs. cost_s: whole-cell seconds on an H100/H200 (estimates).
name: faithful
cells:
  # Sample-efficient regime (N = 10, UTD 20), 25k env steps = 400k updates per seed after the
  # 5k-step warm-up. cost_s from the cells' H100 walls (363, 291, 274 s).
  - {task: Hopper-v5, algo: dea, regime: sample_efficient, seeds: 5, steps: 25000, cost_s: 370}
  - {task: Hopper-v5, algo: redq, regime: sample_efficient, seeds: 5, steps: 25000, cost_s: 300}
  - {task: Hopper-v5, algo: sac, regime: sample_efficient, seeds: 5, steps: 25000, cost_s: 280}
  # DEA with the two options that change numerics for speed (docs/benchmarks.md, the faithful
  # update): kappa on the critics before the critic step, bfloat16 matmul operands; the DEA
  # cell's seeds, so the two compare. cost_s: the DEA cell's wall less the learner's speed-up.
  - {task: Hopper-v5, algo: dea, name: dea-pre-update-bf16, regime: sample_efficient, seeds: 5, steps: 25000,
     cost_s: 300, extra: [kappa_critics=pre_update, matmul_dtype=bfloat16]}
  # Interactive regime (N = 2, UTD 1), dm_control on CPU MuJoCo, 100k env steps. The DEA cell's
  # cut attempt on an H100 (92% in 569 s: 4.6 ms a vector step while training, ~14 s each of
  # seven evaluations of 10 episodes per seed) put the cell at ~620 s, over the ~570 s a call
  # leaves. Now six evaluations (dea_mjx/study.py) of 100 envs over 8 worker processes: cost_s
  # is that attempt less ~80 s of evaluation, an estimate until a cell runs.
  # The DEA and SAC cells ran whole on a 2-core CPU instead (8,499 s, 7,115 s) when no device
  # machine started. The REDQ cell was cut at 50% (8,187 s) on a 2-core CPU half as fast,
  # then run again, checkpointed, on another as slow.
  - {task: cheetah-run, algo: dea, regime: interactive, seeds: 10, steps: 100000, cost_s: 545,
     extra: [buffer_size=100000, eval_workers=8]}
  # REDQ checkpoints at every log point, so an attempt cut by its budget (or a session's end)
  # is resumed from there by the next one rather than redone (dea_mjx/study.py).
  - {task: cheetah-run, algo: redq, regime: interactive, seeds: 10, steps: 100000, cost_s: 545,
     extra: [buffer_size=100000, eval_workers=8, checkpoint_every=8334]}
  - {task: cheetah-run, algo: sac, regime: interactive, seeds: 10, steps: 100000, cost_s: 545,
     extra: [buffer_size=100000, eval_workers=8]}
