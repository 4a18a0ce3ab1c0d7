#!/usr/bin/env bash
# Train Table 1 rows inside one GPU-device call and pack each run for the trip back.
#
#   bash experiments/gpu_rows.sh "antmaze" 500                          # one task
#   bash experiments/gpu_rows.sh "antmaze antpush antfall" 450 concurrent
#   SWEEP=experiments/sweeps/horizon_gpu.yaml NAME=horizon \
#     bash experiments/gpu_rows.sh "antmaze@5 antmaze@10 antmaze@20 antmaze@50 antmaze@100" 450 concurrent
#
# A job is TASK or TASK@C (C sets config.manager_period); its run is runs/TASK-NAME[-cC].
# EXTRA holds more sweep.py arguments for every job, e.g.
#   EXTRA="--set config.worker_updates_per_step=0.1 --set config.worker_batch_size=640"
# (split on spaces: write a YAML value without them, e.g. {"iterations":4,"ls_iterations":8}).
# MANAGER_STEPS=N cuts each job's manager buffer to the ceil(N / c) transitions a run of
# N env steps stores (sweep.py --manager-buffer-steps): it trains as with the configured
# buffer, and at c = 100 a member's is 0.7 GiB instead of 2.9 (the horizon study's
# checkpoints with buffers, docs/results.md "Horizon study").
# RESUME=1 continues each run from its checkpoint in runs/ (e.g. towards more --steps):
# the device keeps ignored paths such as runs/ between calls while the machine stays
# warm, so a row longer than one 10-minute call runs as back-to-back calls. BUFFERS=1
# saves the replay buffers in the checkpoints (GBs, they stay on the device) so that a
# resumed run keeps them; without it resuming refills them. A run that reaches its
# --steps writes its final checkpoint without them (sweep.py --no-final-buffers: no
# later call needs them, and the checkpoints never travel back) unless FINAL_BUFFERS=1,
# for a run a later call of the same session will extend. RESUME=auto resumes each run
# that has a checkpoint here and starts the others afresh (a run directory without one,
# left by a call that died before saving, is moved aside to runs/<run>.unsaved-<time>),
# so one command can be issued call after call, and a call that lands on a fresh
# machine (the last one taken back) starts over instead of failing. A run stopped short
# prints the budget its next call needs to finish it (summary.json's to_finish).
#
# Run from the repository root on the device (the run tool, carry [".whl"]): it installs
# the wheels of ../shared/tools/gpu-wheels.sh from .whl/ when present. Each task is one
# 15-member program (SWEEP, default experiments/sweeps/table1_gpu.yaml) stopped by
# --time-budget-s. "sequential" (default) splits BUDGET seconds between the tasks;
# "concurrent" gives each task the whole BUDGET, as processes sharing the GPU. Every run
# directory, less checkpoints, TensorBoard and all but the last two evaluation records,
# is packed with its log (train.log) into $OUT/<run>.tgz: the device returns at most 8
# files of 16 MiB, hence one tarball per run.
set -u
tasks=${1:?tasks, e.g. "antmaze antpush"}
budget=${2:?seconds}
mode=${3:-sequential}
sweep=${SWEEP:-experiments/sweeps/table1_gpu.yaml}
name=${NAME:-table1}
out=${OUT:?set OUT to the folder that comes back}
source "$(dirname "${BASH_SOURCE[0]}")/device_setup.sh"  # the wheels (WHEELS=none: installed already), py
# XLA's persistent compilation cache, in an ignored folder the warm device keeps: a
# RESUME=1 call loads the epoch program its first call compiled instead of compiling it.
export JAX_COMPILATION_CACHE_DIR=${JAX_COMPILATION_CACHE_DIR:-$PWD/.jax_cache}
n=$(wc -w <<<"$tasks")
if [ "$mode" = concurrent ]; then
  export XLA_PYTHON_CLIENT_MEM_FRACTION=${XLA_PYTHON_CLIENT_MEM_FRACTION:-$($py -c "print(round(0.9 / $n, 2))")}
  each=$budget
else
  each=$((budget / n))
fi
command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
date -u
(while command -v nvidia-smi >/dev/null && sleep 20; do
   nvidia-smi --query-gpu=utilization.gpu,memory.used --format=csv,noheader >> "$out/smi.log"
 done) & monitor=$!
period() { [[ $1 == *@* ]] && echo "${1#*@}"; }  # TASK[@C] -> C or nothing
run_name() { local c; c=$(period "$1"); echo "${1%@*}-$name${c:+-c$c}"; }
pids=()
for job in $tasks; do
  task=${job%@*}; c=$(period "$job")
  run=$(run_name "$job")
  cmd=($py experiments/sweep.py --env "$task" --sweep "$sweep" --name "$run"
       --time-budget-s "$each" --checkpoint-every 1000
       ${c:+--set config.manager_period=$c}
       ${MANAGER_STEPS:+--manager-buffer-steps $MANAGER_STEPS} ${EXTRA:-})
  [ "${BUFFERS:-0}" = 1 ] || cmd+=(--no-buffers)
  [ "${FINAL_BUFFERS:-0}" = 1 ] || cmd+=(--no-final-buffers)
  case "${RESUME:-0}" in
    1) cmd+=(--resume) ;;
    auto)
      if ls "runs/$run"/checkpoints/latest/[0-9]* >/dev/null 2>&1; then
        cmd+=(--resume); echo "$run: resuming from its checkpoint"
      else
        if [ -e "runs/$run" ]; then
          aside="runs/$run.unsaved-$(date -u +%H%M%S)"; mv "runs/$run" "$aside"
          echo "$run: no checkpoint; moved its directory to $aside"
        fi
        echo "$run: starting afresh"
      fi ;;
  esac
  if [ "$mode" = concurrent ]; then
    "${cmd[@]}" > "$out/$run.log" 2>&1 & pids+=($!)
  else
    "${cmd[@]}" > "$out/$run.log" 2>&1
  fi
done
[ ${#pids[@]} -gt 0 ] && wait "${pids[@]}"
kill "$monitor" 2>/dev/null
date -u
status=0
for job in $tasks; do
  run=$(run_name "$job")
  echo "== $run: $(grep -c . "$out/$run.log") log lines"
  grep "^\[" "$out/$run.log" | tail -n 3
  grep -i "error" "$out/$run.log" | tail -n 3
  if [ -d "runs/$run" ]; then
    cat "$out/$run.log" >> "runs/$run/train.log" && rm "$out/$run.log"  # resumed: appended
    # the device returns 8 files of 16 MiB at most: no checkpoints, TensorBoard or older
    # evaluation records (each holds every member's episodes), the log inside the tarball
    (cd runs && { find "$run" \( -path "$run/checkpoints" -o -path "$run/tb" -o -path "$run/eval" \) \
        -prune -o -type f -print; ls "$run"/eval/*.npz 2>/dev/null | tail -n 2; } \
      | tar czf "$out/$run.tgz" -T -)
  fi
  if [ -f "runs/$run/summary.json" ]; then
    $py -c "
import json, sys; d = json.load(open('runs/$run/summary.json')); d.pop('final_eval', None); print(d)
f = d.get('to_finish')
if f: print(f\"$run: {f['epochs']} epochs left: resume with a budget of about {f['budget_s']} s (the call's timeout about 60 s more)\")"
  else
    echo "$run: no summary.json, the run did not finish a call"; status=1
  fi
done
exit $status
