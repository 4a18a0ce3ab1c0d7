#!/usr/bin/env bash
# Train Table 1 rows inside one GPU-device call and pack each run for the trip back.
#
#   bash experiments/gpu_rows.sh "antmaze" 500                          # one task
#   bash experiments/gpu_rows.sh "antmaze antpush antfall" 450 concurrent
#
# Run from the repository root on the device (the run tool, carry [".whl"]): it installs
# the wheels of ../shared/tools/gpu-wheels.sh from .whl/ when present. Each task is one
# 15-member program (SWEEP, default experiments/sweeps/table1_gpu.yaml) stopped by
# --time-budget-s. "sequential" (default) splits BUDGET seconds between the tasks;
# "concurrent" gives each task the whole BUDGET, as processes sharing the GPU. Every run
# directory, less checkpoints and TensorBoard, is packed into $OUT/<task>-table1.tgz.
# The device returns only a few files per call, hence one tarball per run.
set -u
tasks=${1:?tasks, e.g. "antmaze antpush"}
budget=${2:?seconds}
mode=${3:-sequential}
sweep=${SWEEP:-experiments/sweeps/table1_gpu.yaml}
out=${OUT:?set OUT to the folder that comes back}
wheels=${WHEELS:-.whl}  # WHEELS=none where the packages are installed already
py=${PY:-python3}
if ls "$wheels"/*.whl >/dev/null 2>&1; then
  $py -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
    --target /tmp/site "$wheels"/*.whl || exit 1
  export PYTHONPATH=/tmp/site:$PWD
fi
export PYTHONUNBUFFERED=1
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
pids=()
for task in $tasks; do
  cmd=($py experiments/sweep.py --env "$task" --sweep "$sweep" --name "$task-table1"
       --time-budget-s "$each" --checkpoint-every 1000 --no-buffers)
  if [ "$mode" = concurrent ]; then
    "${cmd[@]}" > "$out/$task.log" 2>&1 & pids+=($!)
  else
    "${cmd[@]}" > "$out/$task.log" 2>&1
  fi
done
[ ${#pids[@]} -gt 0 ] && wait "${pids[@]}"
kill "$monitor" 2>/dev/null
date -u
for task in $tasks; do
  run=runs/$task-table1
  echo "== $task: $(grep -c . "$out/$task.log") log lines"
  grep "^\[" "$out/$task.log" | tail -n 3
  [ -d "$run" ] && tar czf "$out/$task-table1.tgz" -C runs --exclude checkpoints --exclude tb "$task-table1"
  [ -f "$run/summary.json" ] && $py -c "
import json, sys; d = json.load(open('$run/summary.json')); d.pop('final_eval', None); print(d)"
done
