#!/usr/bin/env bash
# One short device call: does XLA's Triton GEMM emitter speed up MJX's physics?
# (docs/benchmarks.md, "Still to measure on a GPU"; MJX's docs suggest about 30 % on
# NVIDIA.) AntFall at BATCH envs (default 3,840, the reduced setting's 15 x 256), 20
# control steps per timed call, each row with and without --xla_gpu_triton_gemm_any,
# the most needed first (Euler at line search 4, the setting the block rows train at),
# then RK4 at Newton 10 with line search 10 (docs/benchmarks.md, "Triton GEMMs and RK4
# at line search 10").
#
#   bash experiments/gpu_triton_probe.sh                  # on the device (carry [".whl"]), ~6 min
#   BATCH=4 PY=.venv/bin/python WHEELS=none bash experiments/gpu_triton_probe.sh   # CPU smoke run
#
# Each row has a 150 s timeout; every row's whole output is appended to $OUT/probe.log.
set -u
source "$(dirname "${BASH_SOURCE[0]}")/device_setup.sh"  # the wheels, py, unbuffered output
command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name --format=csv,noheader
date -u
batch=${BATCH:-3840}
log=${OUT:-/tmp}/probe.log
triton=--xla_gpu_triton_gemm_any=True
physics() {  # the row's XLA flags ("" for none; the caller's come first), label, overrides
  local flags label=$2; flags=$(xla_flags "$1"); shift 2
  echo "== $label${flags:+, XLA_FLAGS=$flags}"
  XLA_FLAGS=$flags antfall_physics 150 "$batch" "$@" | tee -a "$log" | grep -E "^\| antfall|Error" | tail -2
}
physics "" "euler 10/4" --override ls_iterations=4
physics "$triton" "euler 10/4" --override ls_iterations=4
physics "" "rk4 10/10" --override integrator=rk4
physics "$triton" "rk4 10/4" --override integrator=rk4 --override ls_iterations=4
physics "$triton" "euler 10/10"
echo "(columns: env | batch | control steps/s | physics steps/s | s per call | compile s | vs ant)"
date -u
