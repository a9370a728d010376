"""Times the host path's jitted per-env-step call (store, U updates, next action).

``python tools/profile_step.py SEEDS,BUFFER,N,U[,ALGO[,key=value...]] ...``, e.g.
``python tools/profile_step.py 1,1000,2,1 1,1000000,2,1 1,100000,10,20,sac``.
Shapes are cheetah-run's (obs 17, action 6), batch 256; prints the median milliseconds per
env step over 5 chunks of 20 calls, after one chunk that includes compilation
(``tools/benchmark.py``'s faithful measurement with the replay size and rule exposed).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from benchmark import bench_faithful  # noqa: E402

OBS, ACT, STEPS = 17, 6, 20


def main(argv: list[str]) -> int:
    for spec in argv:
        seeds, buffer, ensemble, updates, *rest = spec.split(",")
        algo, extra = (rest[0], tuple(rest[1:])) if rest else ("dea", ())
        result = bench_faithful(OBS, ACT, int(ensemble), int(updates), int(seeds), STEPS, repeats=5,
                                buffer=int(buffer), overrides=(f"algo={algo}", *extra))
        ms = result["chunk_s"] / STEPS * 1e3
        print(f"seeds={seeds} buffer={buffer} N={ensemble} U={updates} {algo} {' '.join(extra)}: "
              f"{ms:.2f} ms/step, {result['updates_per_s_per_seed']:.0f} updates/s per seed", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
