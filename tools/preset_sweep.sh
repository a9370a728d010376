#!/usr/bin/env bash
# Measures candidate massive presets on one task: throughput and eval return at a fixed budget.
# Usage: bash tools/preset_sweep.sh OUT_DIR [ENV] [STEPS]    (one GPU; each run ~1-2 min on an H100)
set -euo pipefail
out=${1:?out dir}; env=${2:-ant}; steps=${3:-2000000}
common="env=$env regime=massive total_steps=$steps log_every=200000 eval_every=1000000 eval_episodes=16 progress=false"
for cand in "ensemble_size=10 updates_per_step=8 batch_size=512" \
            "ensemble_size=10 updates_per_step=4 batch_size=1024" \
            "ensemble_size=5 updates_per_step=8 batch_size=512" \
            "ensemble_size=10 updates_per_step=8 batch_size=512 normalize_obs=false critic_layer_norm=false"; do
  name=$(echo "$cand" | tr ' =' '_-')
  python3 -m dea_mjx.run $common $cand out_dir="$out/$name" 2>&1 | grep -E "^done|^error" || true
  rm -f "$out/$name/params.msgpack"; rm -rf "$out/$name/checkpoints" "$out/$name/tb"
done
