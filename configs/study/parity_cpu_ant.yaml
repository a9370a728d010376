# Peer parity at the GPU cells' own shape, on a 2-core CPU: Brax's ant (MJX), 1024 envs,
# U = 8, batch 512, 3M env steps, the massive learner otherwise (N = 2, LayerNorm critic, obs
# normalisation, Adam 3e-4, 8192 warm-up steps, 1M-row replay): the massive study's
# ant/sac-brax-profile and ant/brax-sac cells with 3 seeds, slower but the same arithmetic, so
# the question whether profile=brax closes the ant gap does not wait for a GPU.
# cost_s: whole-cell seconds on a 2-core CPU.
name: parity_cpu_ant
cells:
  - {task: ant, algo: sac, name: sac-brax-profile, regime: massive, seeds: 3, steps: 3000000, cost_s: 1700,
     extra: [ensemble_size=2, profile=brax, alpha_lr=0.0003]}
  - {task: ant, algo: brax-sac, seeds: 3, steps: 3000000, cost_s: 1900}
  # The peer's first seed again, now that the peer logs Brax's α and losses (dea_mjx/peer.py:
  # TRAINING_METRICS): whether its α settles where ours does (near 0.04 from 2M steps on), the
  # one learning signal the two sides' logs could not yet compare.
  - {task: ant, algo: brax-sac, name: brax-sac-alpha, seeds: 1, steps: 3000000, cost_s: 700}
  # Two more of our seeds (3 and 4) beside the three above: the ant gap's final return rests on
  # few seeds, each noisy by hundreds on ten episodes.
  - {task: ant, algo: sac, name: sac-brax-profile-seeds-3-4, regime: massive, seeds: 2, steps: 3000000, cost_s: 1000,
     extra: [ensemble_size=2, profile=brax, alpha_lr=0.0003, seed=3]}
  # The peer's seeds 3 and 4 (``seed``: the first seed's number), so that each side has five
  # seeds on the CPU: the gap in final return (ours 1,581, the peer's 1,765 over three) rests on
  # few seeds.
  - {task: ant, algo: brax-sac, name: brax-sac-seeds-3-4, seed: 3, seeds: 2, steps: 3000000, cost_s: 1900}
  # Three more seeds a side (5, 6 and 7): with five a side the peer ends 11% above ours on the
  # CPU (1.4 standard errors over both devices' ten), and the AULCs are level; eight a side say
  # whether the final gap is the seeds' noise.
  - {task: ant, algo: sac, name: sac-brax-profile-seeds-5-7, regime: massive, seeds: 3, steps: 3000000, cost_s: 1200,
     extra: [ensemble_size=2, profile=brax, alpha_lr=0.0003, seed=5]}
  - {task: ant, algo: brax-sac, name: brax-sac-seeds-5-7, seed: 5, seeds: 3, steps: 3000000, cost_s: 1750}
  # Three more a side (8, 9 and 10): at eight a side ours end 4.3% below the peer on the same
  # episodes (0.4 standard errors), inside the 5% the parity target allows but near it; eleven
  # a side say whether that holds.
  - {task: ant, algo: sac, name: sac-brax-profile-seeds-8-10, regime: massive, seeds: 3, steps: 3000000, cost_s: 1500,
     extra: [ensemble_size=2, profile=brax, alpha_lr=0.0003, seed=8]}
  - {task: ant, algo: brax-sac, name: brax-sac-seeds-8-10, seed: 8, seeds: 3, steps: 3000000, cost_s: 2200}
  # Three more a side (11, 12 and 13): at eleven a side ours end 9.3% below the peer on the same
  # episodes (1.1 standard errors), the AULC 4.8%; the final evaluations swing by hundreds
  # between 2.5M and 3M steps on both sides, so fourteen a side say more than a bisection of
  # draws whose laws the exact tests show equal.
  - {task: ant, algo: sac, name: sac-brax-profile-seeds-11-13, regime: massive, seeds: 3, steps: 3000000, cost_s: 1500,
     extra: [ensemble_size=2, profile=brax, alpha_lr=0.0003, seed=11]}
  - {task: ant, algo: brax-sac, name: brax-sac-seeds-11-13, seed: 11, seeds: 3, steps: 3000000, cost_s: 2000}
  # Three more a side (14, 15 and 16), each evaluation on 100 episodes: at fourteen a side the
  # seed means are 10% apart on the same episodes (1.5 standard errors), and on ten episodes one
  # policy's final return moves by about 290 between two sets of episodes, most of a seed's
  # spread (docs/results.md); at 100 that noise is about a third.
  - {task: ant, algo: sac, name: sac-brax-profile-seeds-14-16, regime: massive, seeds: 3, steps: 3000000, cost_s: 1700,
     eval_episodes: 100, extra: [ensemble_size=2, profile=brax, alpha_lr=0.0003, seed=14]}
  - {task: ant, algo: brax-sac, name: brax-sac-seeds-14-16, seed: 14, seeds: 3, steps: 3000000, cost_s: 2300,
     eval_episodes: 100}
  # Three more a side (17, 18 and 19) on 100 episodes: with the GPU's five a side (seeds 5-9 of
  # configs/study/massive.yaml), eight a side on 100 episodes end ours 1,945 against the peer's
  # 1,843 on the same episodes; eleven a side say whether ours stay ahead.
  - {task: ant, algo: sac, name: sac-brax-profile-seeds-17-19, regime: massive, seeds: 3, steps: 3000000, cost_s: 1950,
     eval_episodes: 100, extra: [ensemble_size=2, profile=brax, alpha_lr=0.0003, seed=17]}
  - {task: ant, algo: brax-sac, name: brax-sac-seeds-17-19, seed: 17, seeds: 3, steps: 3000000, cost_s: 2300,
     eval_episodes: 100}
