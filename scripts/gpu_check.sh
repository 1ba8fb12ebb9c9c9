#!/usr/bin/env bash
# The GPU check: ergn_rl's CUDA code paths on one GPU, in under 10 minutes once set up
# (docs/benchmarks.md, "GPU check"). Exits non-zero when any step fails.
#
#   bash scripts/gpu_check.sh             # on a machine with a CUDA GPU
#   bash scripts/gpu_check.sh --dry-run   # the same steps on the CPU at tiny sizes (a test)
#
# Steps (GPU_CHECK_STEPS=ab runs only some):
#   a  the device-capable tests (`pytest -m device`) with ERGN_TEST_DEVICE=cuda
#   b  a short ERGN-LSTM training on cuda: every loss in metrics.csv finite once learning
#      starts, then its checkpoint evaluated on the CPU (ergn_rl.evaluate ... device=cpu)
#   c  a paper-scale ERGN-LSTM segment on cuda, timed: world-steps/s after the buffer warm-up
#      (from metrics.csv) and what nvidia-smi saw meanwhile; a measured rate, no projection
# Python: $PYTHON_BIN if set; else .venv if it imports the dependencies; else `make setup` with
# a CUDA torch (TORCH_SPEC, default torch==2.13.0; TORCH_INDEX, default the cu128 wheel index).
# Without network: WHEELS=DIR installs DIR's wheels (torchrl, tensordict, hydra-core, ...; no
# dependencies resolved) beside ${PYTHON_BIN:-python3}'s own CUDA torch, on PYTHONPATH.
# Outputs: ${OUT:-gpu_check_out}/: summary.txt (also printed), a log per step, the runs.
# Knobs: GPU_CHECK_BUDGET_S (570, the steps' time after setup; c gets what a and b leave),
# GPU_CHECK_SHORT_FRAMES (16000), GPU_CHECK_TIMING_FRAMES (160000), GPU_CHECK_PYTEST_ARGS
# (step a's selection), GPU_CHECK_TRAIN_EXTRA (overrides added to b and c).
set -uo pipefail
cd "$(dirname "$0")/.."

DRY=0
case "${1:-}" in
    --dry-run) DRY=1 ;;
    "") ;;
    *) echo "usage: bash scripts/gpu_check.sh [--dry-run]" >&2; exit 2 ;;
esac
OUT=${OUT:-gpu_check_out}
mkdir -p "$OUT" && OUT=$(cd "$OUT" && pwd) || exit 2
STEPS=${GPU_CHECK_STEPS:-abc}
BUDGET=${GPU_CHECK_BUDGET_S:-570}
read -r -a EXTRA <<<"${GPU_CHECK_TRAIN_EXTRA:-}"
if [ "$DRY" = 1 ]; then  # the CPU, tiny sizes: the script's logic, cheaply
    DEVICE=cpu
    PYTEST_ARGS=${GPU_CHECK_PYTEST_ARGS:--m device -k rescue_mask tests/test_device.py}
    TINY=(env=small loop.frames_per_batch=400 loop.init_random_frames=400 replay.batch_size=32
          replay.buffer_size=4000 loop.updates_per_batch=4 explore.eps_frames=800 threads=1
          algo.hidden=32 "algo.q_hidden=[32]" algo.lstm_hidden=16)
    SHORT=("${TINY[@]}" loop.total_frames=1600 eval.episodes=2)
    TIMED=("${TINY[@]}" loop.total_frames=1600)
    EVAL_EPISODES=2
else
    DEVICE=cuda
    PYTEST_ARGS=${GPU_CHECK_PYTEST_ARGS:--m device tests}
    SHORT=("loop.total_frames=${GPU_CHECK_SHORT_FRAMES:-16000}" eval.episodes=4)
    TIMED=("loop.total_frames=${GPU_CHECK_TIMING_FRAMES:-160000}")
    EVAL_EPISODES=8
fi

say() { echo "gpu_check: $*" >&2; }

pick_python() {
    if [ -n "${WHEELS:-}" ]; then  # no network: python3's own (CUDA) torch plus these wheels
        PY=${PYTHON_BIN:-python3}
        local site=${TMPDIR:-/tmp}/ergn_gpu_check_site
        "$PY" -m pip install -q --no-index --no-deps --no-compile --upgrade --target "$site" \
            "$WHEELS"/*.whl || return 1
        export PYTHONPATH="$site${PYTHONPATH:+:$PYTHONPATH}"
        return
    fi
    if [ -n "${PYTHON_BIN:-}" ]; then PY=$PYTHON_BIN; return; fi
    PY=.venv/bin/python
    if [ -x "$PY" ] && "$PY" -c "import torch, torchrl, tensordict, hydra" 2>/dev/null; then
        return
    fi
    make setup TORCH_SPEC="${TORCH_SPEC:-torch==2.13.0}" \
        TORCH_INDEX="${TORCH_INDEX:---index-url https://download.pytorch.org/whl/cu128}"
}

# the device's line of the summary; fails when a CUDA check finds no CUDA
describe_device() {
    "$PY" - "$DEVICE" <<'EOF'
import sys

import torch

device = sys.argv[1]
if device.startswith("cuda") and not torch.cuda.is_available():
    sys.exit(f"torch {torch.__version__} sees no CUDA device (a CPU build? set PYTHON_BIN, or "
             "remove .venv and set TORCH_INDEX for a CUDA build)")
name = torch.cuda.get_device_name(0) if device.startswith("cuda") else "the CPU"
print(f"torch {torch.__version__} (CUDA {torch.version.cuda}), {name}")
EOF
}

# metrics.csv readings: `metrics finite FILE` (every loss after learning starts is finite) or
# `metrics rate FILE` (world-steps/s after the buffer warm-up); `metrics eval SUMMARY_JSON`
metrics() {
    "$PY" - "$@" <<'EOF'
import csv
import json
import math
import sys

mode, path = sys.argv[1], sys.argv[2]
if mode == "eval":
    s = json.load(open(path))
    print(f"{s['episodes']} episodes on the CPU, coverage {s['coverage_final_mean']:.1f}")
    sys.exit(0)
try:
    rows = list(csv.DictReader(open(path)))
except OSError as err:
    sys.exit(f"no metrics: {err}")
if not rows:
    sys.exit(f"no rows in {path}")


def num(row, key):
    return float(row[key]) if row.get(key) not in (None, "") else math.nan


learning = [r for r in rows if num(r, "updates") > 0]
end = rows[-1]
if mode == "finite":
    if not learning:
        sys.exit(f"no update in {len(rows)} rows")
    bad = [r["frames"] for r in learning if not math.isfinite(num(r, "loss"))]
    if bad:
        sys.exit(f"non-finite loss at frames {bad[:3]}")
    print(f"{int(num(end, 'frames')):,} frames, {int(num(end, 'updates')):,} updates, finite "
          f"losses (last {num(learning[-1], 'loss'):.4g})")
else:
    warm = [r for r in rows if num(r, "updates") == 0]
    start = warm[-1] if warm else rows[0]
    span = num(end, "elapsed_s") - num(start, "elapsed_s")
    if end is start or not span > 0:
        sys.exit(f"no segment after the warm-up ({len(rows)} rows)")
    frames = num(end, "frames") - num(start, "frames")
    collect, update = (100 * (num(end, k) - num(start, k)) / span for k in ("collect_s", "update_s"))
    print(f"{frames / span:,.0f} world-steps/s after the warm-up: {int(frames):,} world-steps in "
          f"{span:.1f} s (collection {collect:.0f} %, updates {update:.0f} %); the loop took "
          f"{num(end, 'elapsed_s'):.1f} s for {int(num(end, 'frames')):,}")
EOF
}

# `limited CAP CMD...`: CMD within min(CAP, what the budget has left) seconds
limited() {
    local cap=$1 left=$((DEADLINE - SECONDS))
    shift
    [ "$left" -lt "$cap" ] && cap=$left
    if [ "$cap" -lt 10 ]; then echo "no time left in GPU_CHECK_BUDGET_S=$BUDGET"; return 124; fi
    LIMIT=$cap
    timeout --kill-after=15 "$cap" "$@"
}

RESULTS=()
FAILED=0
record() {  # record STEP_NAME STATUS DETAIL
    RESULTS+=("$(printf '%-18s %-5s %s' "$1" "$2" "$3")")
    [ "$2" = PASS ] || FAILED=$((FAILED + 1))
}

record_exit() {  # record_exit STEP_NAME RC PASS_DETAIL TIMED_OUT_DETAIL FAILED_DETAIL
    case "$2" in
        0) record "$1" PASS "$3" ;;
        124 | 137) record "$1" FAIL "$4" ;;
        *) record "$1" FAIL "$5" ;;
    esac
}

last_line() { grep -v '^\s*$' "$1" | tail -n 1; }

step_a() {
    local log=$OUT/a_tests.log rc
    say "a: pytest $PYTEST_ARGS on $DEVICE (log: $log)"
    # shellcheck disable=SC2086  # PYTEST_ARGS is a word list
    ERGN_TEST_DEVICE=$DEVICE PYTHONUNBUFFERED=1 limited 240 "$PY" -m pytest -q \
        -p no:cacheprovider $PYTEST_ARGS >"$log" 2>&1
    rc=$?
    local tally
    tally=$(grep -E '[0-9]+ (passed|failed|errors?)|no tests ran' "$log" | tail -n 1)
    tally=$(echo "$tally" | sed 's/^=* *//; s/ *=*$//')
    record_exit "a device tests" "$rc" "$tally (ERGN_TEST_DEVICE=$DEVICE)" \
        "timed out after ${LIMIT:-0} s: ${tally:-no tally}" \
        "pytest exit $rc: ${tally:-$(last_line "$log")}"
}

step_b() {
    local run=$OUT/b_train log=$OUT/b_train.log rc detail eval_line
    say "b: a short training on $DEVICE (log: $log)"
    PYTHONUNBUFFERED=1 limited 180 "$PY" -m ergn_rl.train algo=ergn_lstm "device=$DEVICE" \
        loop.checkpoint_every=0 loop.progress=lines "${SHORT[@]}" "${EXTRA[@]}" \
        "hydra.run.dir=$run" >"$log" 2>&1
    rc=$?
    if [ "$rc" != 0 ]; then
        record "b short training" FAIL "training exit $rc: $(last_line "$log")"
        return
    fi
    if ! detail=$(metrics finite "$run/metrics.csv" 2>&1); then
        record "b short training" FAIL "$detail"
        return
    fi
    cp "$run/metrics.csv" "$OUT/b_metrics.csv"
    say "b: its checkpoint evaluated on the CPU (log: $OUT/b_eval_cpu.log)"
    PYTHONUNBUFFERED=1 limited 120 "$PY" -m ergn_rl.evaluate "checkpoint=$run" device=cpu \
        "episodes=$EVAL_EPISODES" gif=false "hydra.run.dir=$OUT/b_eval_cpu" \
        >"$OUT/b_eval_cpu.log" 2>&1
    rc=$?
    if [ "$rc" != 0 ]; then
        eval_line="the CPU evaluation failed (exit $rc): $(last_line "$OUT/b_eval_cpu.log")"
        record "b short training" FAIL "$detail; $eval_line"
    elif ! eval_line=$(metrics eval "$OUT/b_eval_cpu/summary.json" 2>&1); then
        record "b short training" FAIL "$detail; $eval_line"
    else
        record "b short training" PASS "$detail; its checkpoint: $eval_line"
    fi
}

smi_start() {
    SMI_PID=
    command -v nvidia-smi >/dev/null || return 0
    nvidia-smi --query-gpu=utilization.gpu,memory.used --format=csv,noheader,nounits \
        -lms 1000 >"$OUT/c_smi.csv" 2>/dev/null &
    SMI_PID=$!
}

smi_stop() {  # prints what the sampler saw
    [ -n "${SMI_PID:-}" ] || return 0
    kill "$SMI_PID" 2>/dev/null
    wait "$SMI_PID" 2>/dev/null
    awk -F', *' 'NF >= 2 { n++; u += $1; if ($2 > m) m = $2 }
        END { if (n) printf "; during c: %.0f %% utilisation (mean of %d samples), %d MiB used (max)", u / n, n, m }' \
        "$OUT/c_smi.csv"
}

step_c() {
    local run=$OUT/c_timing log=$OUT/c_timing.log rc t0 wall rate
    say "c: a timed segment on $DEVICE (log: $log)"
    smi_start
    t0=$(date +%s.%N)
    PYTHONUNBUFFERED=1 limited 600 "$PY" -m ergn_rl.train algo=ergn_lstm "device=$DEVICE" \
        eval.episodes=0 loop.checkpoint_every=0 logger=none loop.progress=lines "${TIMED[@]}" \
        "${EXTRA[@]}" "hydra.run.dir=$run" >"$log" 2>&1
    rc=$?
    wall=$(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')
    SMI_SEEN=$(smi_stop)
    [ -f "$run/metrics.csv" ] && cp "$run/metrics.csv" "$OUT/c_metrics.csv"
    rate=$(metrics rate "$run/metrics.csv" 2>&1)
    record_exit "c timed segment" "$rc" "$rate; $wall s with start-up" \
        "unfinished, stopped after ${LIMIT:-0} s: $rate" \
        "training exit $rc: $(last_line "$log")"
}

gpu_line() {
    if command -v nvidia-smi >/dev/null; then
        nvidia-smi >"$OUT/nvidia_smi.txt" 2>&1
        nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader 2>&1 |
            head -n 1
    else
        echo "nvidia-smi: not available"
    fi
}

START=$SECONDS
say "python: ${PYTHON_BIN:-.venv/bin/python}"
if ! pick_python >"$OUT/setup.log" 2>&1; then
    echo "gpu_check: FAIL: setting up python failed: $(last_line "$OUT/setup.log")" |
        tee "$OUT/summary.txt"
    exit 1
fi
if ! DESCRIBED=$(describe_device 2>&1); then
    echo "gpu_check: FAIL: $DESCRIBED" | tee "$OUT/summary.txt"
    exit 1
fi
SETUP_S=$((SECONDS - START))
DEADLINE=$((SECONDS + BUDGET))
GPU=$(gpu_line)
SMI_SEEN=
[[ $STEPS == *a* ]] && step_a
[[ $STEPS == *b* ]] && step_b
[[ $STEPS == *c* ]] && step_c

MODE=$([ "$DRY" = 1 ] && echo ", dry run: the CPU at tiny sizes" || true)
{
    echo "gpu_check: on $DEVICE$MODE; $DESCRIBED"
    printf '%s\n' "${RESULTS[@]}"
    printf '%-18s %s%s\n' "gpu" "$GPU" "$SMI_SEEN"
    if [ "$FAILED" = 0 ]; then
        printf '%-18s PASS  %d of %d steps in %d s (setup %d s); outputs in %s\n' result \
            "${#RESULTS[@]}" "${#RESULTS[@]}" $((SECONDS - START - SETUP_S)) "$SETUP_S" "$OUT"
    else
        printf '%-18s FAIL  %d of %d steps failed (%d s); logs in %s\n' result "$FAILED" \
            "${#RESULTS[@]}" $((SECONDS - START)) "$OUT"
    fi
} | tee "$OUT/summary.txt"
[ "$FAILED" = 0 ]
