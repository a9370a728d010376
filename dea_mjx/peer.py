"""The Brax SAC peer: its training runs in our run format, and its one update, from its own parts.

``python -m dea_mjx.peer --env cheetah-run --seeds 5 --out runs/study/cheetah-run/brax-sac``

Trains ``brax.training.agents.sac`` (always 2 critics) with MuJoCo Playground's DMC SAC preset
(``brax_sac_config``: 128 envs, batch 512, 8 updates per vector step, lr 1e-3, LayerNorm critic,
obs normalisation) on a Playground task, and with our massive preset's settings on a Brax env
(``like_ours``), unless overridden (``--set key=value``), one seed after another (Brax does not
vmap seeds), and writes ``seed_<i>/config.yaml`` + ``seed_<i>/metrics.jsonl`` (+ ``summary.json``
once the seed is finished: a rerun skips finished seeds) with ``env_steps``, ``eval/return`` and
``time/elapsed`` (wall seconds since the seed's start, compilation included), and from the
second evaluation on Brax's training metrics under our names (``TRAINING_METRICS``: α, its loss,
the critic's and the actor's losses), so that a report draws them beside ours (``--metrics
alpha/value``). Both sides log means over the updates since the previous row: Brax's rows are
its evaluations, so read a peer's row against ours averaged over the same steps.

The peer is measured as we measure ourselves: ``eval/return`` is Brax's own evaluator run on
the **deterministic** policy over ``--eval-episodes`` episodes (10, as our study cells), and the
final row adds ``eval/return_our_episodes``, the final policy on exactly the episodes (the
reset keys) our evaluation of that seed uses. ``--stochastic-eval N`` adds, apart, Brax's
default measure: the stochastic policy on N envs (``eval/return_stochastic``, final row only).

(``dea_mjx/brax_sac.py`` rebuilds Brax SAC's one gradient update from its own parts.)
"""

from __future__ import annotations

import argparse
import functools
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp

from dea_mjx.brax_sac import shim_brax_replication
from dea_mjx.io import host_description

# Brax SAC's training metrics (``training/<name>`` in its progress rows) as our runs log them.
TRAINING_METRICS = {"training/alpha": "alpha/value", "training/alpha_loss": "alpha/loss",
                    "training/critic_loss": "critic/loss", "training/actor_loss": "actor/loss"}


def preset(task) -> dict:
    """Playground's tuned Brax SAC config for a Playground task (its DMC preset); for a Brax
    env, the settings of our massive preset (``like_ours``), as plain kwargs."""
    if task.playground_name is None:
        return like_ours(task)
    from mujoco_playground.config import dm_control_suite_params

    cfg = dm_control_suite_params.brax_sac_config(task.playground_name).to_dict()
    cfg.pop("num_resets_per_eval", None)  # a PPO-era key brax's SAC train() does not take
    return cfg


def like_ours(task) -> dict:
    """Brax SAC set as ``regime=massive`` sets ours (configs/regime/massive.yaml): 1024 envs,
    8 updates per vector step, batch 512, Adam 3e-4, γ 0.99, τ 0.005, obs normalisation,
    LayerNorm critic, 8192 warm-up steps, 1M-row replay. Not α's step size: Brax's ``train()``
    fixes it at 3e-4, where our preset's is 1e-3."""
    return {"num_timesteps": 5_000_000, "num_envs": 1024, "grad_updates_per_step": 8,
            "batch_size": 512, "learning_rate": 3e-4, "discounting": 0.99, "tau": 0.005,
            "normalize_observations": True, "network_factory": {"q_network_layer_norm": True},
            "min_replay_size": 8192, "max_replay_size": 1_000_000, "num_evals": 6,
            "episode_length": task.episode_length, "action_repeat": task.action_repeat,
            "reward_scaling": 1.0}


def measured_as_ours(cfg: dict, eval_episodes: int) -> dict:
    """The peer's evaluation set as ours is: the deterministic policy, ``eval_episodes``
    episodes (Brax's defaults are the stochastic policy on 128 envs)."""
    return cfg | {"deterministic_eval": True, "num_eval_envs": eval_episodes}


def run_config(task, args) -> dict:
    """Brax SAC's ``train()`` arguments for one run: the preset (its replay size included),
    measured as ours, then ``--set`` items (values read as JSON) and the size flags."""
    cfg = measured_as_ours(preset(task), args.eval_episodes)
    for item in args.set:
        name, _, value = item.partition("=")
        try:
            cfg[name] = json.loads(value)
        except json.JSONDecodeError:
            cfg[name] = value
    for key, value in (("num_timesteps", args.steps), ("num_envs", args.num_envs),
                       ("num_evals", args.num_evals), ("min_replay_size", args.min_replay)):
        if value:
            cfg[key] = value
    return cfg


def our_episodes_return(task, act, seed: int, at: int, episodes: int) -> float:
    """Mean return of ``act(obs, t) -> action`` on the very episodes our evaluation at env step
    ``at`` of seed ``seed`` plays (our eval env, the task's episode length, its reset key)."""
    from dea_mjx.drivers.common import seed_eval_key
    from dea_mjx.drivers.mjx import episode_returns
    from envs import MjxVecEnv

    env = MjxVecEnv(task, episodes)
    key = seed_eval_key(seed, at)
    return float(jnp.mean(jax.jit(lambda k: episode_returns(env, act, k)[0])(key)))


def progress_row(step, metrics: dict, elapsed: float) -> dict:
    """One of Brax SAC's progress reports (``progress_fn(step, metrics)``) as a row of our
    ``metrics.jsonl``."""
    row = {"env_steps": int(step), "time/elapsed": elapsed}
    if "eval/episode_reward" in metrics:
        row["eval/return"] = float(metrics["eval/episode_reward"])
    if "training/sps" in metrics:
        row["time/sps"] = float(metrics["training/sps"])
    return row | {ours: float(metrics[theirs]) for theirs, ours in TRAINING_METRICS.items() if theirs in metrics}


def train_seed(task, cfg: dict, seed: int, out: Path, eval_at: int, stochastic_envs: int = 0) -> dict:
    from brax.training.agents.sac import networks as sac_networks
    from brax.training.agents.sac import train as brax_sac
    from mujoco_playground import wrapper

    from envs.mjx import load_upstream

    shim_brax_replication()
    out.mkdir(parents=True, exist_ok=True)
    config = {"env": task.name, "algo": "brax-sac", "seeds": 1, "seed": seed, "backend": "mjx",
              "ensemble_size": 2, "peer": "brax.training.agents.sac", **cfg}
    (out / "config.yaml").write_text(json.dumps(config, indent=1) + "\n")  # JSON is YAML
    kwargs = dict(cfg)
    factory = functools.partial(sac_networks.make_sac_networks, **kwargs.pop("network_factory", {}))
    start = time.perf_counter()
    rows = []
    with open(out / "metrics.jsonl", "w") as log:
        def progress(step, metrics):
            row = progress_row(step, metrics, time.perf_counter() - start)
            rows.append(row)
            log.write(json.dumps(row) + "\n")
            log.flush()
            print(f"brax-sac {task.name} seed {seed}: {row}", flush=True)

        if task.playground_name is not None:  # Playground envs need Playground's Brax wrapper
            kwargs["wrap_env_fn"] = wrapper.wrap_for_brax_training
        make_policy, params, _ = brax_sac.train(environment=load_upstream(task), network_factory=factory,
                                                progress_fn=progress, seed=seed, **kwargs)
    wall = time.perf_counter() - start
    greedy = make_policy(params, deterministic=True)
    final = {"eval/return_our_episodes": our_episodes_return(
        task, lambda obs, t: greedy(obs, jax.random.PRNGKey(0))[0], seed, eval_at, int(cfg["num_eval_envs"]))}
    if stochastic_envs:
        sample, noise = make_policy(params, deterministic=False), jax.random.PRNGKey(seed)
        final["eval/return_stochastic"] = our_episodes_return(
            task, lambda obs, t: sample(obs, jax.random.fold_in(noise, t))[0], seed, eval_at, stochastic_envs)
    rows[-1] |= final  # the last progress row is the final evaluation
    (out / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    done = {"seed": seed, "wall_s": wall, "device_kind": jax.devices()[0].device_kind, "host": host_description(),
            **final}
    (out / "summary.json").write_text(json.dumps(done) + "\n")
    return done


def main(argv=None) -> int:
    from envs import quiet_upstream
    from envs import get_task

    quiet_upstream()  # as the training CLI does: upstream notices a user cannot act on

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", required=True)
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--steps", type=int, default=0, help="env steps (0 = the preset's)")
    parser.add_argument("--num-envs", type=int, default=0, help="parallel envs (0 = the preset's)")
    parser.add_argument("--num-evals", type=int, default=0, help="eval points, one at step 0 (0 = the preset's)")
    parser.add_argument("--min-replay", type=int, default=0, help="prefill size (0 = the preset's)")
    parser.add_argument("--eval-episodes", type=int, default=10,
                        help="deterministic evaluation episodes per eval point (ours: the study's 10)")
    parser.add_argument("--stochastic-eval", type=int, default=0, metavar="N",
                        help="also score the final stochastic policy on N envs, apart (Brax's default: 128)")
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                        help="other brax SAC train() arguments (values read as JSON)")
    args = parser.parse_args(argv)
    task = get_task(args.env)
    if "mjx" not in task.backends:
        parser.error(f"--env {args.env!r} has no mjx implementation; Brax SAC needs one")
    cfg = run_config(task, args)
    envs = int(cfg["num_envs"])  # our final evaluation: at the first whole vector step past the budget
    eval_at = -(-int(cfg["num_timesteps"]) // envs) * envs
    for i in range(args.seeds):
        seed_dir = args.out / f"seed_{args.seed + i}"
        if (seed_dir / "summary.json").exists():  # finished by an earlier, interrupted call
            continue
        done = train_seed(task, cfg, args.seed + i, seed_dir, eval_at, args.stochastic_eval)
        print(f"done brax-sac {task.name} seed {done['seed']} in {done['wall_s']:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
