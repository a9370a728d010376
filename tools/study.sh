#!/usr/bin/env bash
# A study: DEA vs REDQ vs SAC (ours, vmapped seeds) and, in massive mode, the Brax SAC peer,
# per task, at equal env steps; then `python tools/report.py OUT --out OUT/report`.
# Usage: [REGIME=massive] [ALGOS="dea redq sac brax-sac"] [EVALS=6] [EXTRA="key=value ..."] [MIN_LEFT=150]
#        bash tools/study.sh OUT STEPS SEEDS BUDGET_S TASK...   e.g.
#        bash tools/study.sh runs/study 3000000 5 3000 cheetah-run walker-run hopper-stand
#        REGIME=interactive ALGOS="dea sac redq" bash tools/study.sh runs/inter 50000 5 9000 cheetah-run
# EXTRA goes to our runs and, for `parallel_envs`, to the peer (equal envs per seed).
# A finished run (summary.json, or `done` for the peer) is skipped and one that was stopped
# (it has a checkpoint) is resumed, so the study can be continued call after call; a run is
# not started when less than MIN_LEFT seconds of BUDGET_S are left. Finished runs lose their heavy outputs
# (replay checkpoints, params, TensorBoard): the record is config.yaml, metrics.jsonl and
# summary.json.
set -uo pipefail
out=${1:?out dir}; steps=${2:?env steps per seed}; seeds=${3:?seeds}; budget=${4:?budget s}; shift 4
regime=${REGIME:-massive}; evals=${EVALS:-6}; extra=${EXTRA:-}; min_left=${MIN_LEFT:-150}
algos=${ALGOS:-dea redq sac $([ "$regime" = massive ] && echo brax-sac)}
deadline=$((SECONDS + budget))
common="regime=$regime total_steps=$steps seeds=$seeds eval_every=$((steps / evals))
        eval_episodes=10 log_every=$((steps / (2 * evals))) progress=false keep=1 $extra"
peer_envs=$(sed -n 's/.*parallel_envs=\([0-9]*\).*/\1/p' <<<"$extra")
left() { echo $((deadline - SECONDS)); }
for task in "$@"; do
  for algo in $algos; do
    dir="$out/$task/$algo"
    if [ -e "$dir/summary.json" ] || [ -e "$dir/done" ]; then continue; fi
    if [ "$(left)" -lt "$min_left" ]; then echo "study: budget spent before $task/$algo"; continue; fi
    echo "study: $task/$algo ($(left) s left)"
    if [ "$algo" = brax-sac ]; then  # the peer's own Playground preset, at our envs per seed
      timeout "$(left)" python3 tools/brax_peer.py --env "$task" --seeds "$seeds" --steps "$steps" \
        ${peer_envs:+--num-envs $peer_envs} --num-evals $((evals + 1)) --out "$dir" 2>&1 \
        | grep -E "^done|rror"
      [ "${PIPESTATUS[0]}" = 0 ] && touch "$dir/done"  # every seed finished
      continue
    fi
    resume=false; [ -d "$dir/checkpoints" ] && resume=true
    timeout "$(left)" python3 -m dea_mjx.run env="$task" algo="$algo" $common resume=$resume \
      out_dir="$dir" 2>&1 | grep -E "^done|^stopped|rror"
    [ -e "$dir/summary.json" ] && rm -rf "$dir/checkpoints" "$dir/tb" "$dir/params.msgpack"
  done
done
