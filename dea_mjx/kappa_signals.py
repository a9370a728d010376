"""The signals that move κ̄ and κ in a finished DEA run, split by terminal and other transitions.

    python -m dea_mjx.kappa_signals RUN_DIR [--every-checkpoint] [--samples 16384] [--json FILE]

Restores the run's newest checkpoint (``--every-checkpoint``: each kept one in turn; its
config from ``RUN_DIR/config.yaml``), draws
transitions uniformly from each seed's replay, and computes on them, with the run's own
critics, targets, actor and κ̄, κ, the residual r = Q̃_κ(s, a) − y_κ̄ of Eqs. 6 and 7. Per
sample, κ̄'s gradient (before the tanh factor) is −γ(1 − d)·sign(r) and κ's is sign(r)
(``dea_mjx/learner.py``): the two agree but for the factor γ(1 − d), which is 0 on a
terminal transition. Adam removes constant factors, so where terminal transitions are rare
ρ̄ = atanh κ̄ and ρ = atanh κ move by equal and opposite steps; this prints, per seed, the
share of terminal transitions and the mean sign(r) on terminal and on other transitions, so
one can see whether the terminal ones push κ where κ̄ gets no push.

``--adam N`` instead trains on from the newest checkpoint (``--from STEP``: that one) for N
vector steps and prints, every ``--every`` steps and per seed, ρ̄ and ρ with each one's Adam
step m/√v (lr times it is the step Adam takes), and ``scale_memory``: Adam's remembered ratio
of κ̄'s to κ's gradient scale, √(v̄/v), over the ratio the tanh factors give now,
γ(1 − κ̄²)/(1 − κ²). Adam divides by a second moment averaged over about 1/(1 − β₂) = 1000
updates, so where κ̄ has moved its gradient scale and this is above 1, κ̄'s steps are the
smaller for the same sign signal and the two stop mirroring.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax

from dea_mjx import aggregation as agg
from dea_mjx.learner import make_learner, update_keys
from dea_mjx.rules import KappaState
from dea_mjx.runs import RunError, open_state
from dea_mjx.train import normalizer


def open_run(run_dir: Path):
    """(cfg, driver, checkpointer, kept steps) of a finished DEA run; ``driver.restore(ckpt,
    step)`` loads one."""
    try:
        cfg, driver, ckpt, steps = open_state(run_dir)
    except RunError as err:
        raise SystemExit(f"error: {err}") from None
    if not isinstance(driver.run_state().learner.rule, KappaState):
        ckpt.close()
        raise SystemExit(f"error: {run_dir} is a {cfg.algo} run; κ̄ and κ exist only in dea runs")
    return cfg, driver, ckpt, steps


def signals(cfg, learner, state, key, samples: int) -> dict:
    """The residual's signs on ``samples`` replay rows of one seed's state, with the run's own
    normalisation, target and κ (``learner``: ``make_learner`` of the run's config)."""
    from dea_mjx import buffer
    from dea_mjx.learner import bootstrap_target

    k_rows, k_update = jax.random.split(key)
    rows = buffer.sample(state.replay, k_rows, samples)
    normalize = normalizer(cfg)
    rows = rows._replace(obs=normalize(state.obs_stats, rows.obs), next_obs=normalize(state.obs_stats, rows.next_obs))
    ls = state.learner
    target = bootstrap_target(learner.parts, ls, rows, update_keys(k_update))
    q_sa = learner.critic.apply(ls.critic_params, rows.obs, rows.action)
    q_tilde = learner.parts.rule.actor_reference(cfg, q_sa, ls.rule)  # Q̃_κ, as the κ̄ and κ steps see it
    sign = np.asarray(jnp.sign(q_tilde - target.y))
    terminal = np.asarray(rows.terminated) > 0.5
    mean = lambda x: float(np.mean(x)) if x.size else float("nan")  # noqa: E731
    return {"terminal_share": float(np.mean(terminal)),
            "sign_terminal": mean(sign[terminal]), "sign_other": mean(sign[~terminal]),
            "kappa_bar_signal": -cfg.gamma * mean(sign * (1.0 - terminal)),  # mean of −γ(1−d) sign
            "kappa_signal": mean(sign),
            "kappa_bar": float(agg.kappa_from_rho(ls.rule.rho_bar)),
            "kappa": float(agg.kappa_from_rho(ls.rule.rho)),
            "atanh_sum": float(ls.rule.rho_bar + ls.rule.rho)}


def adam_rows(cfg, learner, env_steps: int) -> list[dict]:
    """Per seed: ρ̄, ρ, each Adam step m/√v, and the scale memory (see the module doc)."""

    def moments(opt):  # Adam's first and second moments, by their names in optax's state
        return tuple(np.asarray(optax.tree_utils.tree_get(opt, name)).reshape(-1) for name in ("mu", "nu"))

    kappa = learner.rule
    (mu_bar, nu_bar), (mu, nu) = moments(kappa.rho_bar_opt), moments(kappa.rho_opt)
    rho_bar, rho = np.asarray(kappa.rho_bar).reshape(-1), np.asarray(kappa.rho).reshape(-1)
    now = cfg.gamma * (1 - np.tanh(rho_bar) ** 2) / (1 - np.tanh(rho) ** 2)
    return [{"env_steps": env_steps, "seed": i, "rho_bar": float(rho_bar[i]), "rho": float(rho[i]),
             "adam_step_bar": float(mu_bar[i] / np.sqrt(nu_bar[i])), "adam_step": float(mu[i] / np.sqrt(nu[i])),
             "scale_memory": float(np.sqrt(nu_bar[i] / nu[i]) / now[i]),
             "atanh_sum": float(rho_bar[i] + rho[i])} for i in range(len(rho))]


def checkpoint_signals(cfg, driver, ckpt, steps: list[int], samples: int) -> list[dict]:
    """``signals`` per seed at each of ``steps``' checkpoints, printed as a table as they come."""
    from envs import get_task

    task = get_task(cfg.env)
    learner = make_learner(cfg, task.obs_size, task.action_size)
    print("| env steps | seed | terminal share | mean sign(r), terminal | mean sign(r), other "
          "| κ̄'s signal −γ(1−d)sign | κ's signal sign | κ̄ | κ | atanh κ̄ + atanh κ |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for step in steps:
        driver.restore(ckpt, step)
        for seed in range(cfg.seeds):
            state = jax.tree.map(lambda x: x[seed], driver.state)  # one seed too has the seeds axis
            rows.append({"env_steps": step, "seed": seed, **signals(
                cfg, learner, state, jax.random.PRNGKey(seed), samples)})
            print("| {env_steps:,} | {seed} | {terminal_share:.3f} | {sign_terminal:+.3f} | {sign_other:+.3f} "
                  "| {kappa_bar_signal:+.3f} | {kappa_signal:+.3f} | {kappa_bar:.3f} | {kappa:.3f} "
                  "| {atanh_sum:.3f} |".format(**rows[-1]), flush=True)
    return rows


ADAM_ROW = ("| {env_steps:,} | {seed} | {rho_bar:.4f} | {rho:.4f} | {adam_step_bar:+.3f} | "
            "{adam_step:+.3f} | {scale_memory:.3f} | {atanh_sum:.4f} |")


def train_on(cfg, driver, ckpt, step: int, vector_steps: int, every: int) -> list[dict]:
    """``adam_rows`` every ``every`` vector steps while the run trains on from checkpoint ``step``."""
    iteration = driver.restore(ckpt, step)["iteration"]
    end, rows = iteration + vector_steps, []
    print("| env steps | seed | ρ̄ | ρ | Adam step of ρ̄ (m/√v) | of ρ | scale memory | atanh κ̄ + atanh κ |")
    print("|---|---|---|---|---|---|---|---|")
    while True:
        new = adam_rows(cfg, driver.run_state().learner, iteration * cfg.parallel_envs)
        rows += new
        for r in new:
            print(ADAM_ROW.format(**r), flush=True)
        if iteration >= end:
            return rows
        n = min(every, end - iteration)
        driver.advance(iteration, n, True)
        iteration += n


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--every-checkpoint", action="store_true", help="each kept checkpoint, oldest first")
    parser.add_argument("--samples", type=int, default=16384)
    parser.add_argument("--json", type=Path, help="also write the rows here")
    parser.add_argument("--adam", type=int, metavar="N", help="train on N vector steps from a "
                        "checkpoint, printing ρ̄, ρ and their Adam steps (see the module doc)")
    parser.add_argument("--from", dest="start", type=int, help="with --adam: this checkpoint's step")
    parser.add_argument("--every", type=int, default=25, help="with --adam: a row every this many vector steps")
    args = parser.parse_args(argv)
    if args.adam is not None and args.adam < 1:
        raise SystemExit(f"error: --adam {args.adam}: give a number of vector steps, 1 or more")

    cfg, driver, ckpt, steps = open_run(args.run_dir)
    if args.adam:
        start = args.start if args.start is not None else steps[-1]
        if start not in steps:
            raise SystemExit(f"error: --from {start}: no such checkpoint; kept: {', '.join(map(str, steps))}")
        print(f"{args.run_dir} ({cfg.env}), trained on from checkpoint {start:,} for {args.adam:,} vector steps")
        report = {"from": start, "rows": train_on(cfg, driver, ckpt, start, args.adam, max(args.every, 1))}
    else:
        print(f"{args.run_dir} ({cfg.env}, {args.samples:,} replay rows per seed and checkpoint)")
        chosen = steps if args.every_checkpoint else steps[-1:]
        report = {"rows": checkpoint_signals(cfg, driver, ckpt, chosen, args.samples)}
    ckpt.close()
    if args.json:
        args.json.write_text(json.dumps({"run_dir": str(args.run_dir), **report}, indent=2))
    return 0

if __name__ == "__main__":
    raise SystemExit(main())
