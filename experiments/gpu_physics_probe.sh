#!/usr/bin/env bash
# One device call that answers what the next block-task rows need to know: what a
# physics step costs under each solver setting, and what bounds a worker gradient step.
#
#   bash experiments/gpu_physics_probe.sh            # on the device (carry [".whl"])
#   BATCH=8 ACTOR_STEPS=4 bash experiments/gpu_physics_probe.sh   # a CPU smoke run
#
# Physics: AntFall at BATCH envs (default 3,840, the reduced setting's 15 x 256), 20
# control steps per timed call, for Euler and RK4 at Newton 10 with line search 10 and 4
# (MJX pays every line-search iteration under vmap: envs_mjx/README.md), RK4 at 4/8, and
# Euler 10/10 with XLA's device-side while loops (CUDA-graph conditional nodes).
# Updates: bench_actor_turn.py's scan of worker TD3 steps at 15 members x batch 640
# (the reduced setting), batch 128, one member, bfloat16 matmuls, command buffers: if
# the time per step hardly moves with members or batch, the step is bound by latency.
# Each row prints as soon as it is measured, the most needed first (the line search, RK4),
# so a call cut short still reports them; a failed variant prints its error line.
set -u
out=${OUT:-/tmp}
batch=${BATCH:-3840}
actor_steps=${ACTOR_STEPS:-256}
source "$(dirname "${BASH_SOURCE[0]}")/device_setup.sh"  # the wheels, py, unbuffered output
command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name --format=csv,noheader
date -u
cmdbuf=--xla_gpu_enable_command_buffer=+WHILE,+CONDITIONAL
keep() {  # the table rows of a variant's output, or its last line when it printed none
  local log rows; log=$(cat)
  if rows=$(grep -E "^\| (antfall|static)|Error" <<<"$log"); then tail -2 <<<"$rows"
  else echo "failed: $(tail -1 <<<"$log")"; fi
}
physics() {  # label, then bench_envs.py arguments (an XLA_FLAGS=... word first is set)
  local label=$1 flags=""; shift
  [[ ${1:-} == XLA_FLAGS=* ]] && { flags=${1#XLA_FLAGS=}; shift; }
  echo "== physics, $label"
  XLA_FLAGS=$(xla_flags "$flags") antfall_physics 150 "$batch" --out "$out/physics.md" "$@" | keep
}
physics "euler 10/10 (default)"
physics "euler 10/4" --override ls_iterations=4
physics "rk4 10/10 (the flip test's)" --override integrator=rk4
physics "rk4 10/4" --override integrator=rk4 --override ls_iterations=4
physics "euler 10/10, device-side while loops" "XLA_FLAGS=$cmdbuf"
physics "rk4 4/8" --override integrator=rk4 --override iterations=4 --override ls_iterations=8
echo "(columns: env | batch | control steps/s | physics steps/s | s per call | compile s | vs ant)"
worker() {  # label, members, batch, then env assignments
  local label=$1 members=$2 b=$3; shift 3
  echo "== worker steps, $label"
  env "$@" timeout 120 $py experiments/bench_actor_turn.py --env antfall --members "$members" \
    --batch "$b" --steps "$actor_steps" 2>&1 | keep
}
worker "15 members x 640" 15 640
worker "15 members x 128" 15 128
worker "1 member x 640" 1 640
worker "15 x 640, bfloat16 matmuls" 15 640 JAX_DEFAULT_MATMUL_PRECISION=bfloat16
worker "15 x 640, device-side while loops" 15 640 "XLA_FLAGS=$(xla_flags "$cmdbuf")"
echo "(columns: update_actor | compile + first call s | s per call | us per gradient step)"
date -u
