# The massive-mode study (GPU): ours (DEA, REDQ at N = 10; SAC at N = 2) beside the Brax SAC
# peer at the same envs, updates per vector step and batch. Each cell fits one call of ~9 min
# on an H100/H200 (cost_s: whole-cell seconds, compile included; replaced by measured ones).
# Each cell names the settings the preset had when it ran and that the preset has changed since
# (profile=none: our, the paper's, switches; alpha_lr=0.0003, kappa_critics=updated: before the
# search below chose 1e-3 and pre_update), so that it runs again as it ran.
name: massive
device: gpu  # cost_s are a GPU's: on a machine without one the study runs only with --on-cpu
cells:
  - {task: ant, algo: dea, regime: massive, seeds: 5, steps: 3000000, cost_s: 200,
     extra: [profile=none, alpha_lr=0.0003, kappa_critics=updated]}
  - {task: ant, algo: sac, regime: massive, seeds: 5, steps: 3000000, cost_s: 150,
     extra: [profile=none, alpha_lr=0.0003, ensemble_size=2]}
  - {task: ant, algo: redq, regime: massive, seeds: 5, steps: 3000000, cost_s: 200, extra: [profile=none, alpha_lr=0.0003]}
  # Brax SAC set like our massive preset (dea_mjx/peer.py: like_ours), 3M steps per seed.
  - {task: ant, algo: brax-sac, seeds: 5, steps: 3000000, cost_s: 450}
  # Brax SAC's target entropy, -|A|/2 (-4 on ant), in ours (SAC's and the paper's is -|A|):
  # the one learner setting of the pair above that is known to differ.
  - {task: ant, algo: sac, name: sac-entropy-half, regime: massive, seeds: 5, steps: 3000000,
     cost_s: 100, extra: [profile=none, alpha_lr=0.0003, ensemble_size=2, target_entropy=-4]}
  - {task: ant, algo: dea, name: dea-entropy-half, regime: massive, seeds: 5, steps: 3000000,
     cost_s: 130, extra: [profile=none, alpha_lr=0.0003, kappa_critics=updated, target_entropy=-4]}
  # bf16 matmul operands (float32 accumulation and parameters): its speed beside its effect on
  # learning, against ant/dea above (an option that changes the numerics, off by default).
  - {task: ant, algo: dea, name: dea-bf16, regime: massive, seeds: 5, steps: 3000000,
     cost_s: 130, extra: [profile=none, alpha_lr=0.0003, kappa_critics=updated, matmul_dtype=bfloat16]}
  # cheetah-run at the Playground SAC preset's shape: 128 envs, batch 512, U = 8 (the regime's
  # step sizes 3e-4 and 1M rows of replay, not those cheetah-run's files in configs/env/ now set).
  - {task: cheetah-run, algo: dea, regime: massive, seeds: 5, steps: 2000000, cost_s: 500,
     extra: [profile=none, alpha_lr=0.0003, actor_lr=0.0003, critic_lr=0.0003, kappa_critics=updated, parallel_envs=128, updates_per_step=8]}
  - {task: cheetah-run, algo: sac, regime: massive, seeds: 5, steps: 2000000, cost_s: 450,
     extra: [profile=none, alpha_lr=0.0003, actor_lr=0.0003, critic_lr=0.0003, parallel_envs=128, updates_per_step=8, ensemble_size=2]}
  - {task: cheetah-run, algo: redq, regime: massive, seeds: 5, steps: 2000000, cost_s: 500,
     extra: [profile=none, alpha_lr=0.0003, actor_lr=0.0003, critic_lr=0.0003, parallel_envs=128, updates_per_step=8]}
  # The peer with Playground's own CheetahRun preset (128 envs, batch 512, U = 8, lr 1e-3),
  # scored as ours are: the deterministic policy on 10 episodes per seed (dea_mjx.peer; the
  # cut attempt scored Brax's default way, the stochastic policy on 128 envs, is kept apart as
  # brax-sac-stochastic.partial). Its seeds run one after another (~170 s per 1M steps on an
  # H100, compilation included) and each finished seed is kept, so the cell may take several calls.
  # Its seeds so far ran with the replay capped at 1M rows (the peer's runner then capped it);
  # Playground's preset, and our cells on this task, hold 4M: the cell goes on as it ran, and
  # brax-sac-replay-4m below is the peer at its own preset's replay.
  - {task: cheetah-run, algo: brax-sac, seeds: 5, steps: 2000000, cost_s: 1100,
     extra: {max_replay_size: 1000000}}
  # Our SAC rule with profile=brax (every switch where our learner and Brax's differ set to
  # Brax's: tests/test_peer.py) at the peer's settings: on ant our massive preset's, which the
  # peer's ant cell uses too; on cheetah-run Playground's preset (lr 1e-3 for actor and critics,
  # Brax's fixed 3e-4 for alpha; the SAC cell below ran with our 1M-row replay, the DEA cell has
  # the preset's 4M rows, which hold all of a 2M-step run). Level with the peer, or the gap is named.
  - {task: ant, algo: sac, name: sac-brax-profile, regime: massive, seeds: 5, steps: 3000000, cost_s: 110,
     extra: [ensemble_size=2, profile=brax, alpha_lr=0.0003]}
  - {task: cheetah-run, algo: sac, name: sac-brax-profile, regime: massive, seeds: 5, steps: 2000000,
     cost_s: 180, extra: [parallel_envs=128, updates_per_step=8, ensemble_size=2, profile=brax, alpha_lr=0.0003, actor_lr=0.001, critic_lr=0.001]}
  # DEA (N = 10) with the same profile: the aggregation rule the only difference from the row above.
  - {task: ant, algo: dea, name: dea-brax-profile, regime: massive, seeds: 5, steps: 3000000, cost_s: 140,
     extra: [profile=brax, alpha_lr=0.0003, kappa_critics=updated]}
  - {task: cheetah-run, algo: dea, name: dea-brax-profile, regime: massive, seeds: 5, steps: 2000000,
     cost_s: 290, extra: [parallel_envs=128, updates_per_step=8, profile=brax, alpha_lr=0.0003, kappa_critics=updated, actor_lr=0.001, critic_lr=0.001, buffer_size=4194304]}
  # A third task for the massive preset's choice: Playground's walker-run at its SAC preset's
  # shape (as cheetah-run above), the peer with that preset, ours with the massive preset
  # (profile=brax) at the preset's lr 1e-3 and replay.
  - {task: walker-run, algo: brax-sac, seeds: 5, steps: 2000000, cost_s: 1100,
     extra: {max_replay_size: 1000000}}  # as cheetah-run's: its seeds so far ran with 1M rows
  - {task: walker-run, algo: dea, name: dea-brax-profile, regime: massive, seeds: 5, steps: 2000000,
     cost_s: 300, extra: [parallel_envs=128, updates_per_step=8, profile=brax, alpha_lr=0.0003, kappa_critics=updated, actor_lr=0.001, critic_lr=0.001, buffer_size=4194304]}
  - {task: walker-run, algo: sac, name: sac-brax-profile, regime: massive, seeds: 5, steps: 2000000,
     cost_s: 200, extra: [parallel_envs=128, updates_per_step=8, ensemble_size=2, profile=brax, alpha_lr=0.0003, actor_lr=0.001, critic_lr=0.001, buffer_size=4194304]}
  # The search for the massive preset's defaults (issue: learn better than the peer), on ant
  # first (its cells are the cheapest): the preset (profile=brax, above) with one choice changed
  # each. The update shape (half or a quarter of the updates on twice or four times the batch:
  # the same rows per vector step, fewer launches), the learning rates, α's step size, the
  # entropy target and LayerNorm's place. The winners then run on cheetah-run and walker-run.
  - {task: ant, algo: dea, name: dea-u4-b1024, regime: massive, seeds: 5, steps: 3000000, cost_s: 110,
     extra: [profile=brax, alpha_lr=0.0003, kappa_critics=updated, updates_per_step=4, batch_size=1024]}
  - {task: ant, algo: dea, name: dea-u2-b2048, regime: massive, seeds: 5, steps: 3000000, cost_s: 100,
     extra: [profile=brax, alpha_lr=0.0003, kappa_critics=updated, updates_per_step=2, batch_size=2048]}
  - {task: ant, algo: dea, name: dea-lr-1e-3, regime: massive, seeds: 5, steps: 3000000, cost_s: 140,
     extra: [profile=brax, alpha_lr=0.0003, kappa_critics=updated, actor_lr=0.001, critic_lr=0.001]}
  - {task: ant, algo: dea, name: dea-alpha-lr-1e-3, regime: massive, seeds: 5, steps: 3000000, cost_s: 140,
     extra: [profile=brax, kappa_critics=updated, alpha_lr=0.001]}
  - {task: ant, algo: dea, name: dea-entropy-full, regime: massive, seeds: 5, steps: 3000000, cost_s: 140,
     extra: [profile=brax, alpha_lr=0.0003, kappa_critics=updated, target_entropy_scale=1.0]}
  - {task: ant, algo: dea, name: dea-layer-norm-pre, regime: massive, seeds: 5, steps: 3000000, cost_s: 140,
     extra: [profile=brax, alpha_lr=0.0003, kappa_critics=updated, layer_norm_at=pre_activation]}
  # κ's steps on the critics from before this update's critic step: two ensemble passes fewer
  # per update; level with the default on the CPU's hopper cell (docs/results/parity_cpu/report_kappa).
  - {task: ant, algo: dea, name: dea-kappa-pre-update, regime: massive, seeds: 5, steps: 3000000, cost_s: 120,
     extra: [profile=brax, alpha_lr=0.0003, kappa_critics=pre_update]}
  # The massive preset as the search above left it (configs/regime/massive.yaml: profile=brax,
  # α's step 1e-3, κ on the critics before the critic step): DEA on the three tasks against the
  # peer, the SAC rule (N = 2) and REDQ (N = 10, M = 2) beside it. On cheetah-run and walker-run
  # at Playground's SAC preset's shape and learning rates, as their cells above (what
  # configs/env/dm_control_suite.yaml now sets; each cell names its settings, so that it runs
  # again as it ran whatever configs/env/ comes to say). On cheetah-run at α's step 1e-3 and 4M
  # rows: cheetah-run's own settings (configs/env/cheetah-run.yaml) are the cells named
  # *-preset-alpha-lr-3e-4-replay-1m below.
  - {task: ant, algo: dea, name: dea-preset, regime: massive, seeds: 5, steps: 3000000, cost_s: 90}
  - {task: walker-run, algo: dea, name: dea-preset, regime: massive, seeds: 5, steps: 2000000,
     cost_s: 330, extra: [parallel_envs=128, updates_per_step=8, actor_lr=0.001, critic_lr=0.001, buffer_size=4194304]}
  - {task: cheetah-run, algo: dea, name: dea-preset, regime: massive, seeds: 5, steps: 2000000,
     cost_s: 260, extra: [parallel_envs=128, updates_per_step=8, actor_lr=0.001, critic_lr=0.001, buffer_size=4194304, alpha_lr=0.001]}
  - {task: ant, algo: sac, name: sac-preset, regime: massive, seeds: 5, steps: 3000000, cost_s: 110,
     extra: [ensemble_size=2]}
  - {task: ant, algo: redq, name: redq-preset, regime: massive, seeds: 5, steps: 3000000, cost_s: 140}
  - {task: cheetah-run, algo: redq, name: redq-preset, regime: massive, seeds: 5, steps: 2000000,
     cost_s: 260, extra: [parallel_envs=128, updates_per_step=8, actor_lr=0.001, critic_lr=0.001, buffer_size=4194304, alpha_lr=0.001]}
  - {task: walker-run, algo: redq, name: redq-preset, regime: massive, seeds: 5, steps: 2000000,
     cost_s: 260, extra: [parallel_envs=128, updates_per_step=8, actor_lr=0.001, critic_lr=0.001, buffer_size=4194304]}
  - {task: walker-run, algo: sac, name: sac-preset, regime: massive, seeds: 5, steps: 2000000,
     cost_s: 250, extra: [parallel_envs=128, updates_per_step=8, ensemble_size=2, actor_lr=0.001, critic_lr=0.001, buffer_size=4194304]}
  - {task: cheetah-run, algo: sac, name: sac-preset, regime: massive, seeds: 5, steps: 2000000,
     cost_s: 200, extra: [parallel_envs=128, updates_per_step=8, ensemble_size=2, actor_lr=0.001, critic_lr=0.001, buffer_size=4194304, alpha_lr=0.001]}
  # On cheetah-run the preset's DEA cell (721, AULC 620) ended below DEA at the profile with α's
  # step 3e-4 and κ on the updated critics (759, 652): the preset with α's step back at 3e-4
  # tells which of its two changes moved it (128 envs make 125,000 updates per seed in 2M steps,
  # 5x ant's 23,437 in 3M, where α's step size should matter little).
  - {task: cheetah-run, algo: dea, name: dea-preset-alpha-lr-3e-4, regime: massive, seeds: 5, steps: 2000000,
     cost_s: 220, extra: [parallel_envs=128, updates_per_step=8, actor_lr=0.001, critic_lr=0.001, buffer_size=4194304, alpha_lr=0.0003]}
  # The peer at its own preset's replay (Playground's 4M rows, as our cells on these tasks).
  - {task: cheetah-run, algo: brax-sac, name: brax-sac-replay-4m, seeds: 5, steps: 2000000, cost_s: 1100}
  - {task: walker-run, algo: brax-sac, name: brax-sac-replay-4m, seeds: 5, steps: 2000000, cost_s: 1100}
  # The peer's cheetah-run seeds ran with 1M rows of replay: DEA with the preset at that replay,
  # like for like with them (the peer at 4M is the cell above).
  - {task: cheetah-run, algo: dea, name: dea-preset-replay-1m, regime: massive, seeds: 5, steps: 2000000,
     cost_s: 260, extra: [parallel_envs=128, updates_per_step=8, actor_lr=0.001, critic_lr=0.001, buffer_size=1000000, alpha_lr=0.001]}
  # bf16 matmul operands (float32 parameters and accumulation) with the preset: DEA's chunk runs
  # faster with them (docs/benchmarks.md, bf16 matmuls); the preset takes them only if DEA
  # learns as well on all three tasks.
  - {task: ant, algo: dea, name: dea-preset-bf16, regime: massive, seeds: 5, steps: 3000000, cost_s: 90,
     extra: [matmul_dtype=bfloat16]}
  - {task: cheetah-run, algo: dea, name: dea-preset-bf16, regime: massive, seeds: 5, steps: 2000000,
     cost_s: 260, extra: [parallel_envs=128, updates_per_step=8, actor_lr=0.001, critic_lr=0.001, buffer_size=4194304, matmul_dtype=bfloat16, alpha_lr=0.001]}
  - {task: walker-run, algo: dea, name: dea-preset-bf16, regime: massive, seeds: 5, steps: 2000000,
     cost_s: 330, extra: [parallel_envs=128, updates_per_step=8, actor_lr=0.001, critic_lr=0.001, buffer_size=4194304, matmul_dtype=bfloat16]}
  # On cheetah-run each of α's step at 3e-4 (766, AULC 659) and the peer's 1M rows of replay (745,
  # 626) moved DEA with the preset up from 721 (620), neither to the peer's 813: the two together.
  - {task: cheetah-run, algo: dea, name: dea-preset-alpha-lr-3e-4-replay-1m, regime: massive, seeds: 5,
     steps: 2000000, cost_s: 260, extra: [parallel_envs=128, updates_per_step=8, actor_lr=0.001, critic_lr=0.001, buffer_size=1000000, alpha_lr=0.0003]}
  # The same two changes on walker-run, where α's step at 1e-3 helped (AULC 539 against the
  # profile's 469): whether one preset for the 128-env tasks can take them.
  - {task: walker-run, algo: dea, name: dea-preset-alpha-lr-3e-4-replay-1m, regime: massive, seeds: 5,
     steps: 2000000, cost_s: 330, extra: [parallel_envs=128, updates_per_step=8, actor_lr=0.001, critic_lr=0.001, buffer_size=1000000, alpha_lr=0.0003]}
  # The update shape on cheetah-run: at 128 envs and U = 8 an env step's transition is read
  # 32 times (0.0625 updates per transition, the paper's UTD protocols run at 1 and 20), and
  # ensembles are made for more updates per transition: DEA at cheetah-run's settings with U = 16.
  - {task: cheetah-run, algo: dea, name: dea-preset-alpha-lr-3e-4-replay-1m-u16, regime: massive, seeds: 5,
     steps: 2000000, cost_s: 380, extra: [parallel_envs=128, actor_lr=0.001, critic_lr=0.001, buffer_size=1000000, alpha_lr=0.0003, updates_per_step=16]}
  # Cheetah-run's own massive settings (configs/env/cheetah-run.yaml: α's step 3e-4, 1M rows of
  # replay, U = 16; DEA with them 850, AULC 746, the cell above): the SAC rule and REDQ at the same.
  - {task: cheetah-run, algo: sac, name: sac-preset-alpha-lr-3e-4-replay-1m-u16, regime: massive, seeds: 5,
     steps: 2000000, cost_s: 280, extra: [parallel_envs=128, updates_per_step=16, ensemble_size=2, actor_lr=0.001, critic_lr=0.001, buffer_size=1000000, alpha_lr=0.0003]}
  - {task: cheetah-run, algo: redq, name: redq-preset-alpha-lr-3e-4-replay-1m-u16, regime: massive, seeds: 5,
     steps: 2000000, cost_s: 364, extra: [parallel_envs=128, updates_per_step=16, actor_lr=0.001, critic_lr=0.001, buffer_size=1000000, alpha_lr=0.0003]}
  # The peer at the same U = 16 (its cheetah-run seeds' 1M rows): on the CPU's hopper cell Brax SAC
  # used twice the updates as DEA did (parity_cpu/hopper/brax-sac-u4), so whether DEA's lead at
  # U = 16 holds against the peer at U = 16 is this cell's question. Seeds one after another:
  # about three calls.
  - {task: cheetah-run, algo: brax-sac, name: brax-sac-u16, seeds: 5, steps: 2000000, cost_s: 1700,
     extra: {max_replay_size: 1000000, grad_updates_per_step: 16}}
  # The same question on walker-run, at its own settings (the walker-run preset cell: α's step
  # 1e-3, 4M rows), where all three rules end level with the peer (642-660 against 650) at U = 8.
  - {task: walker-run, algo: dea, name: dea-preset-u16, regime: massive, seeds: 5,
     steps: 2000000, cost_s: 480, extra: [parallel_envs=128, actor_lr=0.001, critic_lr=0.001, buffer_size=4194304, updates_per_step=16]}
  # Walker-run's own massive settings (configs/env/walker-run.yaml: U = 16; DEA with it 692,
  # AULC 635, the cell above): the SAC rule and REDQ at the same, and the peer at the same U.
  - {task: walker-run, algo: sac, name: sac-preset-u16, regime: massive, seeds: 5,
     steps: 2000000, cost_s: 260, extra: [parallel_envs=128, updates_per_step=16, ensemble_size=2, actor_lr=0.001, critic_lr=0.001, buffer_size=4194304]}
  - {task: walker-run, algo: redq, name: redq-preset-u16, regime: massive, seeds: 5,
     steps: 2000000, cost_s: 380, extra: [parallel_envs=128, updates_per_step=16, actor_lr=0.001, critic_lr=0.001, buffer_size=4194304]}
  - {task: walker-run, algo: brax-sac, name: brax-sac-u16, seeds: 5, steps: 2000000, cost_s: 1250,
     extra: {max_replay_size: 1000000, grad_updates_per_step: 16}}
  # At U = 16 the three rules and the peer end level on cheetah-run (847-860): the extra
  # updates lift all alike. Ensembles are made for many updates per transition (REDQ's
  # premise), so whether DEA's ten critics pull ahead of two where two start to overfit is a
  # question of a larger U: DEA, the SAC rule and the peer at U = 32, cheetah-run's settings.
  # cost_s: estimates from U = 8 to 16 (+100 s for DEA's five seeds, x2 for the peer's, H200).
  - {task: cheetah-run, algo: dea, name: dea-preset-alpha-lr-3e-4-replay-1m-u32, regime: massive, seeds: 5,
     steps: 2000000, cost_s: 500, extra: [parallel_envs=128, actor_lr=0.001, critic_lr=0.001, buffer_size=1000000, alpha_lr=0.0003, updates_per_step=32]}
  - {task: cheetah-run, algo: sac, name: sac-preset-alpha-lr-3e-4-replay-1m-u32, regime: massive, seeds: 5,
     steps: 2000000, cost_s: 330, extra: [parallel_envs=128, updates_per_step=32, ensemble_size=2, actor_lr=0.001, critic_lr=0.001, buffer_size=1000000, alpha_lr=0.0003]}
  - {task: cheetah-run, algo: brax-sac, name: brax-sac-u32, seeds: 5, steps: 2000000, cost_s: 1150,
     extra: {max_replay_size: 1000000, grad_updates_per_step: 32}}
  # The ant parity on the GPU at five more seeds a side (5-9), the peer now scored on our
  # episodes too (eval/return_our_episodes, which its first five seeds predate): on the CPU at
  # this shape, seventeen seeds a side are 7% apart on the same episodes (1.2 standard errors,
  # docs/results.md), the GPU's five a side 12% on each side's own. 100 episodes per
  # evaluation: on ten, one policy's final return moves by about 290 between two sets of
  # episodes, most of a seed's spread (docs/results.md).
  - {task: ant, algo: sac, name: sac-brax-profile-seeds-5-9, regime: massive, seeds: 5, steps: 3000000, cost_s: 120,
     eval_episodes: 100, extra: [ensemble_size=2, profile=brax, alpha_lr=0.0003, seed=5]}
  - {task: ant, algo: brax-sac, name: brax-sac-seeds-5-9, seed: 5, seeds: 5, steps: 3000000, cost_s: 470,
     eval_episodes: 100}
