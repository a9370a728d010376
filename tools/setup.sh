#!/usr/bin/env bash
# Creates .venv and installs dea_mjx with its pinned MuJoCo stack (editable, so configs/ resolve).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e ".[test]"
