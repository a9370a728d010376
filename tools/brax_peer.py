"""The Brax SAC peer as a run of our own format, so ``tools/report.py`` reads it beside ours.

``python tools/brax_peer.py --env cheetah-run --seeds 5 --out runs/study/cheetah-run/brax-sac``

Trains ``brax.training.agents.sac`` (always 2 critics) with MuJoCo Playground's DMC SAC preset
(``brax_sac_config``: 128 envs, batch 512, 8 updates per vector step, lr 1e-3, LayerNorm critic,
obs normalisation) on a Playground task, and with our massive preset's settings on a Brax env
(``like_ours``), unless overridden (``--set key=value``), one seed after another (Brax does not vmap seeds), and
writes ``seed_<i>/config.yaml`` + ``seed_<i>/metrics.jsonl`` (+ ``summary.json`` once the seed
is finished: a rerun skips finished seeds) with ``env_steps``,
``eval/return`` and ``time/elapsed`` (wall seconds since the seed's start, compilation included).
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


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
    LayerNorm critic, 8192 random warm-up steps, 1M-row replay; deterministic evaluation."""
    return {"num_timesteps": 5_000_000, "num_envs": 1024, "grad_updates_per_step": 8,
            "batch_size": 512, "learning_rate": 3e-4, "discounting": 0.99, "tau": 0.005,
            "normalize_observations": True, "network_factory": {"q_network_layer_norm": True},
            "min_replay_size": 8192, "max_replay_size": 1_000_000, "num_evals": 6,
            "episode_length": task.episode_length, "action_repeat": task.action_repeat,
            "num_eval_envs": 16, "deterministic_eval": True, "reward_scaling": 1.0}


def train_seed(task, cfg: dict, seed: int, out: Path) -> dict:
    from brax.training.agents.sac import networks as sac_networks
    from brax.training.agents.sac import train as brax_sac
    from mujoco_playground import wrapper

    from envs.mjx import load_upstream
    from tools.benchmark import shim_brax_replication

    shim_brax_replication()
    out.mkdir(parents=True, exist_ok=True)
    config = {"env": task.name, "algo": "brax-sac", "seeds": 1, "seed": seed, "backend": "mjx",
              "ensemble_size": 2, "peer": "brax.training.agents.sac", **cfg}
    (out / "config.yaml").write_text(json.dumps(config, indent=1) + "\n")  # JSON is YAML
    kwargs = dict(cfg)
    factory = functools.partial(sac_networks.make_sac_networks, **kwargs.pop("network_factory", {}))
    start = time.perf_counter()
    with open(out / "metrics.jsonl", "w") as log:
        def progress(step, metrics):
            row = {"env_steps": int(step), "time/elapsed": time.perf_counter() - start}
            if "eval/episode_reward" in metrics:
                row["eval/return"] = float(metrics["eval/episode_reward"])
            if "training/sps" in metrics:
                row["time/sps"] = float(metrics["training/sps"])
            log.write(json.dumps(row) + "\n")
            log.flush()
            print(f"brax-sac {task.name} seed {seed}: {row}", flush=True)

        if task.playground_name is not None:  # Playground envs need Playground's Brax wrapper
            kwargs["wrap_env_fn"] = wrapper.wrap_for_brax_training
        brax_sac.train(environment=load_upstream(task), network_factory=factory,
                       progress_fn=progress, seed=seed, **kwargs)
    done = {"seed": seed, "wall_s": time.perf_counter() - start}
    (out / "summary.json").write_text(json.dumps(done) + "\n")
    return done


def main(argv=None) -> int:
    from dea_mjx.run import quiet_upstream
    from envs import get_task

    quiet_upstream()  # as the training CLI does: upstream notices a user cannot act on

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", required=True)
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--steps", type=int, default=0, help="env steps (0 = the preset's)")
    parser.add_argument("--num-envs", type=int, default=0, help="parallel envs (0 = the preset's)")
    parser.add_argument("--num-evals", type=int, default=0, help="eval points (0 = the preset's)")
    parser.add_argument("--min-replay", type=int, default=0, help="prefill size (0 = the preset's)")
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                        help="other brax SAC train() arguments (values read as JSON)")
    args = parser.parse_args(argv)
    task = get_task(args.env)
    if "mjx" not in task.backends:
        parser.error(f"--env {args.env!r} has no mjx implementation; Brax SAC needs one")
    cfg = preset(task)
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
    cfg["max_replay_size"] = min(cfg["max_replay_size"], 1_000_000)  # as ours: 1M rows per seed
    for i in range(args.seeds):
        seed_dir = args.out / f"seed_{args.seed + i}"
        if (seed_dir / "summary.json").exists():  # finished by an earlier, interrupted call
            continue
        done = train_seed(task, cfg, args.seed + i, seed_dir)
        print(f"done brax-sac {task.name} seed {done['seed']} in {done['wall_s']:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
