#!/usr/bin/env bash
# The README's first command: set up (idempotent), then the embedded default DEA run on CPU.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
rm -rf runs/demo  # the demo starts afresh each time (a run refuses an out_dir that holds one)
JAX_PLATFORMS=cpu .venv/bin/python -m dea_mjx.run out_dir=runs/demo eval_every=2500 "$@"
.venv/bin/python tools/report.py runs/demo --out runs/demo/report
