#!/usr/bin/env bash
# One device call: does the GPU's default float32 matmul (TF32 on H100/H200) change the
# ants' physics, and what does full float32 for the physics cost?
#
#   bash experiments/gpu_precision_probe.sh                      # on the device (carry [".whl"])
#   BATCH=8 ROLLOUTS=2 STEPS=3 bash experiments/gpu_precision_probe.sh   # a CPU smoke run
#
# Behaviour: envs_physics_check.py --backend mjx on AntFall and AntPush (ROLLOUTS pushed
# rollouts of STEPS control steps, seed 1, Euler 10/10), the envs' full float32 physics
# (matmul_precision="highest") as the reference, against JAX's default precision (TF32
# allowed), the chaos floor (the start nudged by 1e-6) and every dot rounded to TF32 (the
# emulation's upper bound). If "jax-default matmuls" reads 0.000, XLA runs the physics in
# float32 anyway. Cost: bench_envs.py at BATCH envs (default 3,840, the reduced setting's
# 15 x 256) for Euler and RK4 at line search 4, JAX's default against highest.
set -u
out=${OUT:-/tmp}
batch=${BATCH:-3840}
rollouts=${ROLLOUTS:-32}
steps=${STEPS:-300}
source "$(dirname "${BASH_SOURCE[0]}")/device_setup.sh"  # the wheels, py, unbuffered output
command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name --format=csv,noheader
date -u
variants="euler, iterations 10 ls 10;euler, iterations 10 ls 10, jax-default matmuls"
variants+=";euler, iterations 10 ls 10, perturbed 1e-6 (chaos floor);euler, iterations 10 ls 10, tf32 matmuls"
for env in antfall antpush; do
  echo "== behaviour, $env"
  timeout 200 $py experiments/envs_physics_check.py --backend mjx --env "$env" --steps "$steps" \
    --batch "$rollouts" --push 2 --seed 1 --variants "$variants" 2>&1 | grep -E "^\||backend|Error"
done
physics() {  # label, then bench_envs.py arguments
  local label=$1; shift
  echo "== physics, $label"
  antfall_physics 150 "$batch" --out "$out/physics.md" "$@" | grep -E "^\| antfall|Error" | tail -1
}
physics "euler 10/4, default precision" --override ls_iterations=4 --override matmul_precision=default
physics "euler 10/4, highest" --override ls_iterations=4 --override matmul_precision=highest
physics "rk4 10/4, default precision" --override integrator=rk4 --override ls_iterations=4 --override matmul_precision=default
physics "rk4 10/4, highest" --override integrator=rk4 --override ls_iterations=4 --override matmul_precision=highest
echo "(columns: env | batch | control steps/s | physics steps/s | s per call | compile s | vs ant)"
date -u
