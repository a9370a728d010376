#!/usr/bin/env bash
# The massive-mode study on one GPU: DEA vs REDQ vs SAC (ours, vmapped seeds) and the Brax SAC
# peer, per task, at equal env steps; then `python tools/report.py OUT --out OUT/report`.
# Usage: bash tools/study.sh OUT STEPS SEEDS BUDGET_S TASK...   e.g.
#        bash tools/study.sh runs/study 3000000 5 3000 cheetah-run walker-run hopper-stand
# A run already finished under OUT (it has summary.json) is skipped, so the study can be
# continued call after call; a run is not started when less than 150 s of BUDGET_S is left.
# Heavy outputs (replay checkpoints, params, TensorBoard) are deleted: the record is
# config.yaml, metrics.jsonl and summary.json.
set -uo pipefail
out=${1:?out dir}; steps=${2:?env steps per seed}; seeds=${3:?seeds}; budget=${4:?budget s}; shift 4
deadline=$((SECONDS + budget))
common="regime=massive total_steps=$steps seeds=$seeds eval_every=$((steps / 6)) eval_episodes=10
        log_every=$((steps / 12)) progress=false keep=1"
left() { echo $((deadline - SECONDS)); }
for task in "$@"; do
  for algo in dea redq sac brax-sac; do
    dir="$out/$task/$algo"
    if [ -e "$dir/summary.json" ] || [ -e "$dir/done" ]; then continue; fi
    if [ "$(left)" -lt 150 ]; then echo "study: budget spent before $task/$algo"; continue; fi
    echo "study: $task/$algo ($(left) s left)"
    if [ "$algo" = brax-sac ]; then  # the peer at our envs per seed, its own preset otherwise
      timeout "$(left)" python3 tools/brax_peer.py --env "$task" --seeds 1 --steps "$steps" \
        --num-envs 1024 --num-evals 7 --out "$dir" 2>&1 | grep -E "^done|rror" && touch "$dir/done"
    else
      timeout "$(left)" python3 -m dea_mjx.run env="$task" algo="$algo" $common out_dir="$dir" \
        2>&1 | grep -E "^done|rror"
    fi
    rm -rf "$dir/checkpoints" "$dir/tb" "$dir/params.msgpack"
  done
done
