#!/usr/bin/env bash
# The README's test command: set up (idempotent), then run the CPU test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
JAX_PLATFORMS=cpu .venv/bin/python -m pytest -q -p no:cacheprovider "$@"
