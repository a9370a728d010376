#!/usr/bin/env bash
# The README's test command: set up (idempotent), then run the CPU test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
# No arguments: the default set (the slow end-to-end tests left out); `-m slow` runs those.
if [ "$#" -eq 0 ]; then set -- -m "not slow"; fi
JAX_PLATFORMS=cpu .venv/bin/python -m pytest -q -p no:cacheprovider --durations=10 "$@"
