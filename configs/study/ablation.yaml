# CPU ablations beside the committed interactive cheetah-run runs (docs/results/interactive_cpu):
# 5 seeds, 50k env steps, N = 2, UTD 1. cost_s: whole-cell seconds on the 2-core CPU.
name: ablation
cells:
  # Sec. 7's initialisation ablation: with N = 2, kappa-bar = -0.5 is SAC's target (min).
  - {task: cheetah-run, algo: dea, name: dea-kbar-0.5, regime: interactive, seeds: 5, steps: 50000,
     cost_s: 1800, extra: [kappa_bar_init=-0.5, buffer_size=100000]}
  # The kappa steps read the critics before lines 6-7 (the cheaper reading of Algorithm 1).
  - {task: cheetah-run, algo: dea, name: dea-pre-update, regime: interactive, seeds: 5, steps: 50000,
     cost_s: 1800, extra: [kappa_critics=pre_update, buffer_size=100000]}
