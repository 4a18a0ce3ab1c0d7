#!/usr/bin/env bash
# One device call: where the learning steps' time goes, and what unrolling their scans
# and Triton GEMMs buy (experiments/profile_updates.py on a sweep's population, buffers
# filled with random rows). Its run of 2026-12-17 (H100, docs/benchmarks.md "Where a
# learning step's time goes") also had stacked twin critics, since removed.
#
#   bash experiments/gpu_profile_updates.sh                 # on the device (carry [".whl"])
#   ENV=pointmaze SWEEP=experiments/sweeps/algos.yaml SET="--set seeds=[0] --set config.num_envs=4" \
#     bash experiments/gpu_profile_updates.sh               # a CPU smoke run
set -u
out=${OUT:-/tmp}
env=${ENV:-antpush}
sweep=${SWEEP:-experiments/sweeps/table1_fast_blocks_ls4_gpu.yaml}
variants=${VARIANTS:-"update_unroll=1;update_unroll=4;update_unroll=16"}
source "$(dirname "${BASH_SOURCE[0]}")/device_setup.sh"  # the wheels, py, unbuffered output
command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name --format=csv,noheader
date -u
echo "== updates, each variant"
# shellcheck disable=SC2086  # SET is a list of arguments
timeout 330 $py experiments/profile_updates.py --env "$env" --sweep "$sweep" ${SET:-} \
  --variants "$variants" --trace --out "$out/profile_updates.md" 2>&1 | grep -v "^[WI][0-9]"
echo "== XLA_FLAGS=--xla_gpu_triton_gemm_any=True"
# shellcheck disable=SC2086
XLA_FLAGS=--xla_gpu_triton_gemm_any=True timeout 120 $py experiments/profile_updates.py \
  --env "$env" --sweep "$sweep" ${SET:-} --variants "update_unroll=1" --parts worker,manager \
  --out "$out/profile_updates_triton.md" 2>&1 | grep "^|"
date -u
