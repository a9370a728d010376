#!/usr/bin/env bash
# The README's first command: set up (idempotent), the embedded default DEA run on CPU, its
# report, then its policy played back: returns beside the run's own, and a video where
# MuJoCo can render headless here.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
rm -rf runs/demo  # the demo starts afresh each time (a run refuses an out_dir that holds one)
JAX_PLATFORMS=cpu .venv/bin/python -m dea_mjx.run out_dir=runs/demo eval_every=2500 "$@"
JAX_PLATFORMS=cpu .venv/bin/python -m dea_mjx.play runs/demo
.venv/bin/python -m dea_mjx.report runs/demo --out runs/demo/report
