#!/usr/bin/env bash
# Runs project commands on a GPU machine that has Python 3.12 with the JAX/CUDA stack but no
# package index. The MuJoCo stack travels as wheel folders made by `bash tools/wheels.sh`:
#   .whl   MJX, Brax, Playground, and what the project imports (omegaconf, rich, tensorboardX)
#   .whld  dm_control, its suite assets only (for the host-backend DM Control tasks)
#   .whlg  Gymnasium (for the host-backend Gymnasium tasks)
# Usage, from the project root:  bash tools/offline_run.sh BUDGET_S "CMD" ["CMD" ...]
# Each CMD runs in turn with what is left of BUDGET_S; "{left}" in a CMD becomes those seconds
# (less a margin to write results), and a CMD still running at the end of the budget gets
# SIGTERM, so that a run checkpoints and writes what it has. Each CMD's log goes to
# $OUT/log_<i>.txt ($OUT: runs/offline unless set), and the compilation cache, when small, to
# $OUT/jax_cache.tgz (unpack it as .jax_cache/ to start the next machine warm).
set -uo pipefail
cd "$(dirname "$0")/.."
budget=${1:?usage: bash tools/offline_run.sh BUDGET_S "CMD" ["CMD" ...]}
shift
start=$(date +%s)
out=${OUT:-runs/offline}
mkdir -p "$out"

site=/tmp/dea_mjx_site
for folder in .whl .whld .whlg; do
  if ls "$folder"/*.whl > /dev/null 2>&1; then
    python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
      --target "$site" "$folder"/*.whl || { echo "offline_run: installing $folder failed"; exit 1; }
  fi
done
export PYTHONPATH="$site:$PWD" PYTHONUNBUFFERED=1 MUJOCO_GL=${MUJOCO_GL:-disable}
export JAX_COMPILATION_CACHE_DIR="$PWD/.jax_cache"
mkdir -p "$JAX_COMPILATION_CACHE_DIR"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader > "$out/device.txt" 2>&1 || true
echo "offline_run: installed in $(( $(date +%s) - start )) s; device: $(cat "$out/device.txt")"

i=0
for cmd in "$@"; do
  i=$((i + 1))
  left=$(( budget - ($(date +%s) - start) ))
  if (( left < 30 )); then
    echo "offline_run: command $i not started: ${left} s left"
    continue
  fi
  run=${cmd//\{left\}/$(( left - 20 ))}
  echo "offline_run: command $i (${left} s left): $run"
  timeout -s TERM -k 15 "$left" bash -c "$run" > "$out/log_$i.txt" 2>&1
  status=$?
  echo "offline_run: command $i exit status $status, $(( $(date +%s) - start )) s into the budget"
  tail -n 5 "$out/log_$i.txt"
done

if (( $(du -sm "$JAX_COMPILATION_CACHE_DIR" | cut -f1) < 40 )); then
  tar -czf "$out/jax_cache.tgz" -C "$JAX_COMPILATION_CACHE_DIR" .
fi
