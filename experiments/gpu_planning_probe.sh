#!/usr/bin/env bash
# One short device call for what the next rows' planning lacks (docs/benchmarks.md,
# "Still to measure on a GPU"), the most needed first, so a call cut short still
# reports what it reached:
#   1. AntFall's 15-member epoch at line search 4, the reduced setting (its 5M row's
#      cost; AntPush's is 30.7 s on an H200);
#   2. checkpoint writes and reads on the device's disk, 15 members at the reduced
#      AntMaze setting, buffers full of noise (experiments/bench_checkpoint.py);
#   3. one algorithm's 5-member AntFall epoch at RK4 with line search 4 (the block rows
#      at RK4, split by algorithm); its compile and first epoch took more than 150 s;
#   4. AntFall's physics alone at PHYSICS_BATCH envs (default 1,280, the reduced
#      setting's 5 x 256): RK4, Euler at 20 substeps (which matches RK4's flips,
#      envs_mjx/README.md; its "physics steps/s" counts 20 a control step), Euler as the
#      envs step;
#   5. the yardstick: Brax's plain MJX ant beside the three tasks at YARDSTICK_BATCH
#      envs (default 8,192), the "within 2x of plain ant" ratio (the ant first, so a cut
#      step still printed it).
# All five steps' timeouts add up to more than a device call's 10 minutes. Steps 1 and 3
# are measured (docs/benchmarks.md, "AntFall's epoch on the fixed physics"), so the next
# call is `T1=1 T3=1` (at most about 10 minutes, the sum of the others' timeouts; with
# `T5=1` too, about 7).
#
#   T1=1 T3=1 bash experiments/gpu_planning_probe.sh   # on the device (carry [".whl"])
#   MEMBERS=1 RK4_MEMBERS=1 NUM_ENVS=4 SEEDS="[0]" PHYSICS_BATCH=4 YARDSTICK_BATCH=4 \
#     bash experiments/gpu_planning_probe.sh    # CPU smoke run
#
# Each step has its own timeout (T1 ... T5 seconds, T4 for each of its three rows); the
# tables go to $OUT.
set -u
out=${OUT:-/tmp}
members=${MEMBERS:-15}
rk4_members=${RK4_MEMBERS:-5}
num_envs=${NUM_ENVS:-256}
seeds=${SEEDS:-[0,1,2,3,4]}
source "$(dirname "${BASH_SOURCE[0]}")/device_setup.sh"  # the wheels, py, unbuffered output
command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name --format=csv,noheader
date -u
reduced=(--envs antfall --num-envs "$num_envs" --worker-utd 0.1 --set worker_batch_size=640
         --set manager_updates_per_step=0.5 --set mdn_updates_per_step=0.5)
echo "== 1. AntFall epoch, $members members, line search 4"
timeout "${T1:-200}" $py experiments/bench_train.py "${reduced[@]}" --members "$members" \
  --set 'env_overrides={ls_iterations: 4}' --out "$out/antfall_ls4.md" 2>&1 | grep -E "^antfall|physics|Error"
echo "== 2. checkpoint writes and reads, AntMaze, seeds $seeds of each algorithm"
timeout "${T2:-150}" $py experiments/bench_checkpoint.py --env antmaze \
  --sweep experiments/sweeps/table1_fast_gpu.yaml --set "seeds=$seeds" \
  --set "config.num_envs=$num_envs" --repeats 2 --out "$out/checkpoint.md" 2>&1 | grep -E "^\||Error" | awk '!seen[$0]++'
echo "== 3. AntFall epoch, $rk4_members members, RK4, line search 4"
timeout "${T3:-240}" $py experiments/bench_train.py "${reduced[@]}" --members "$rk4_members" \
  --set 'env_overrides={integrator: rk4, ls_iterations: 4}' --out "$out/antfall_rk4_ls4.md" \
  2>&1 | grep -E "^antfall|physics|Error"
physics_batch=${PHYSICS_BATCH:-1280}
for overrides in "integrator=rk4" "substeps=20" ""; do
  echo "== 4. AntFall physics, $physics_batch envs, ${overrides:-euler as the envs step}"
  antfall_physics "${T4:-80}" "$physics_batch" ${overrides:+--override $overrides} \
    --out "$out/physics_$physics_batch.md" | grep -E "^\| antfall|Error"
done
echo "== 5. yardstick, ${YARDSTICK_BATCH:-8192} envs"
timeout "${T5:-200}" $py experiments/bench_envs.py --batch-sizes "${YARDSTICK_BATCH:-8192}" \
  --steps 20 --repeats 2 --out "$out/yardstick.md" 2>&1 | grep -E "physics steps/s$|^\| a|Error"
date -u
