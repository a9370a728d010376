"""Times the host path's jitted per-env-step call (store, U updates, next action).

``python tools/profile_step.py SEEDS,BUFFER,N,U[,ALGO[,key=value...]] ...``, e.g.
``python tools/profile_step.py 1,1000,2,1 1,1000000,2,1 1,100000,10,20,sac``.
Shapes are cheetah-run's (obs 17, action 6), batch 256; prints the median milliseconds per
env step over 5 × 20 calls after 3 warm-up calls (the first includes compilation).
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import jax  # noqa: E402
import numpy as np  # noqa: E402

from dea_mjx.config import load_config  # noqa: E402
from dea_mjx.runner import seed_keys  # noqa: E402
from dea_mjx.train import make_host_train  # noqa: E402
from envs.mjx import EnvStep  # noqa: E402

OBS, ACT = 17, 6


def ms_per_step(seeds: int, buffer: int, ensemble: int, updates: int, algo: str = "dea",
                extra: tuple[str, ...] = ()) -> float:
    cfg = load_config(["env=cheetah-run", f"ensemble_size={ensemble}", f"updates_per_step={updates}",
                       f"seeds={seeds}", f"buffer_size={buffer}", f"algo={algo}", *extra])
    trainer = make_host_train(cfg, OBS, ACT, 1)
    state = jax.jit(jax.vmap(trainer.init))(seed_keys(cfg))
    step = jax.jit(jax.vmap(trainer.train_step), donate_argnums=0)
    obs = np.random.default_rng(0).normal(size=(seeds, 1, OBS)).astype(np.float32)
    action = np.zeros((seeds, 1, ACT), np.float32)
    env_step = EnvStep(obs, obs, np.ones((seeds, 1), np.float32), np.zeros((seeds, 1), bool),
                       np.zeros((seeds, 1), bool))
    for _ in range(3):
        state, act, _ = step(state, obs, action, env_step, obs)
        np.asarray(act)
    times = []
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(20):
            state, act, _ = step(state, obs, action, env_step, obs)
            np.asarray(act)  # the host needs the action every step, as in training
        times.append((time.perf_counter() - start) / 20)
    return statistics.median(times) * 1e3


def main(argv: list[str]) -> int:
    for spec in argv:
        seeds, buffer, ensemble, updates, *rest = spec.split(",")
        algo, extra = (rest[0], tuple(rest[1:])) if rest else ("dea", ())
        ms = ms_per_step(int(seeds), int(buffer), int(ensemble), int(updates), algo, extra)
        print(f"seeds={seeds} buffer={buffer} N={ensemble} U={updates} {algo} {' '.join(extra)}: "
              f"{ms:.2f} ms/step, {int(updates) * 1e3 / ms:.0f} updates/s per seed", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
