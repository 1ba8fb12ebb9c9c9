#!/usr/bin/env bash
# A resumable job queue for the studies: SLOTS workers (default 2) take the lines of JOBS in
# order, each "NAME OVERRIDE ...", and train `python -m ergn_rl.train OVERRIDE ... threads=1
# eval.episodes=0` into SWEEP/NAME (its log: SWEEP/NAME.log).
# - A run whose folder has checkpoints/final.pt is finished and is not trained again, so an
#   interrupted study goes on where it stopped when the same command runs again.
# - An unfinished run whose last.pt holds the loop's state (loop.exact_resume, the default),
#   with the replay dump it names beside it (checkpoints/replay_*; MAPPO and IPPO keep none), is
#   resumed, and continues as if never stopped.
# - Any other unfinished folder is moved aside (NAME.unfinished.*) and that run starts from
#   scratch: resumed without its replay buffer, it would follow a different recipe.
# Hydra's multirun launchers retrain every job of a sweep that is run again, hence this script.
#   bash scripts/queue.sh JOBS SWEEP [SLOTS]
set -euo pipefail
PY=${PY:-.venv/bin/python}
if [ $# -lt 2 ] || [ ! -f "$1" ]; then
  echo "usage: bash scripts/queue.sh JOBS SWEEP [SLOTS]  (JOBS: a file of 'NAME OVERRIDE ...' lines)" >&2
  exit 2
fi
jobs=$1; sweep=${2%/}; slots=${3:-2}
claims=$(mktemp -d)
trap 'rm -rf "$claims"' EXIT
mkdir -p "$sweep"

resumable() {  # RUN: its last.pt holds the loop's state, and the replay dump it names is there
  [ -f "$1/checkpoints/last.pt" ] || return 1   # (spares python's start)
  $PY -c "import sys; from ergn_rl.training.loop_state import resumable; sys.exit(not resumable(sys.argv[1]))" "$1"
}

worker() {
  local name args run start
  while read -r name args; do
    [ -n "$name" ] || continue
    mkdir "$claims/$name" 2>/dev/null || continue     # another worker has it
    run="$sweep/$name"
    [ -f "$run/checkpoints/final.pt" ] && continue     # finished before
    if resumable "$run" 2>/dev/null; then
      echo "$(date +%T) resume $name"
      # the saved config, with the job's fields on top (its group choices are in it already)
      # shellcheck disable=SC2086
      start=(resume="$run" $(printf '%s\n' $args | grep -Ev '^(algo|recipe|env|logger|collector)=' || true))
    else
      [ -e "$run" ] && mv "$run" "$run.unfinished.$(date +%s)"
      echo "$(date +%T) train $name"
      : > "$run.log"
      # shellcheck disable=SC2206
      start=($args)
    fi
    if $PY -m ergn_rl.train "${start[@]}" threads=1 eval.episodes=0 loop.progress=lines \
        hydra.run.dir="$run" >> "$run.log" 2>&1; then
      if [ -f "$run/checkpoints/final.pt" ]; then echo "$(date +%T) done $name"
      else echo "$(date +%T) stopped $name (interrupted, not finished)"; fi
    else
      echo "$(date +%T) FAILED $name (see $run.log)"; touch "$claims/$name/failed"
    fi
  done < "$jobs"
}

for _ in $(seq "$slots"); do worker & done
wait
failed=$(find "$claims" -name failed | wc -l)
[ "$failed" -eq 0 ] || { echo "$failed run(s) failed" >&2; exit 1; }
