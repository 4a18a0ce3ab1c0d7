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
#      PHYSICS_ROWS picks among "integrator=rk4 substeps=20 euler";
#   5. the yardstick: Brax's plain MJX ant beside the three tasks at YARDSTICK_BATCH
#      envs (default 8,192), the "within 2x of plain ant" ratio (the ant first, so a cut
#      step still printed it), then the ant alone at the tasks' default solver, 10 / 10
#      (Brax runs it at 1 / 4): the ratio at one solver is the contacts' share.
#      ANT_SOLVERS picks among "brax" and I/L settings, e.g. "brax 10/10 4/8".
# All five steps' timeouts add up to more than a device call's 10 minutes. All five are
# measured (docs/benchmarks.md, "AntFall's epoch on the fixed physics", "Checkpoint
# writes and reads", "AntFall's physics at 1,280 envs", "The yardstick on the fixed
# physics": both of its solvers at 1,024, 8,192 and 16,384 envs on 2026-12-24), so a
# call reruns one step with the others' T at 1. Step 5's two passes take up to T5 each,
# so its call's timeout must be at least 2 x T5 + about 60 s (the install and steps
# 1-4's cut starts): on 2026-12-24 a call of T5=230 under a 300 s timeout was cut in its
# second pass, and one of T5=220 at two batch sizes took 231 s. Leave the command's
# output unpiped (no `| tail`): a pipe's buffer dies with a cut call, while each row
# printed here reaches the device tool's output and each measured row is in $OUT already.
#
#   T1=1 T2=1 T3=1 T4=1 T5=220 YARDSTICK_BATCH=1024,16384 \
#     bash experiments/gpu_planning_probe.sh   # on the device (carry [".whl"]; timeout 520)
#   MEMBERS=1 RK4_MEMBERS=1 NUM_ENVS=4 SEEDS="[0]" PHYSICS_BATCH=4 YARDSTICK_BATCH=4 \
#     bash experiments/gpu_planning_probe.sh    # CPU smoke run
#
# Each step has its own timeout (T1 ... T5 seconds; T4 for each of step 4's rows, by
# default 160 for RK4's and 80 for the others; T5 for each pass of step 5, by default 200
# beside the tasks and 100 for the ant alone); the tables go to $OUT.
set -u
out=${OUT:-/tmp}
members=${MEMBERS:-15}
rk4_members=${RK4_MEMBERS:-5}
num_envs=${NUM_ENVS:-256}
seeds=${SEEDS:-[0,1,2,3,4]}
for row in ${PHYSICS_ROWS:-}; do  # a typo fails here, not after minutes of compiles
  [[ $row == euler || $row == *=* ]] || { echo "PHYSICS_ROWS: '$row' is neither euler nor key=value" >&2; exit 2; }
done
for solver in ${ANT_SOLVERS:-}; do
  [[ $solver == brax || $solver =~ ^[1-9][0-9]*/[1-9][0-9]*$ ]] || { echo "ANT_SOLVERS: '$solver' is neither brax nor I/L, e.g. 10/10" >&2; exit 2; }
done
source "$(dirname "${BASH_SOURCE[0]}")/device_setup.sh"  # the wheels, py, unbuffered output
command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name --format=csv,noheader
date -u
reduced=(--envs antfall --num-envs "$num_envs" --worker-utd 0.1 --set worker_batch_size=640
         --set manager_updates_per_step=0.5 --set mdn_updates_per_step=0.5)
echo "== 1. AntFall epoch, $members members, line search 4"
timeout "${T1:-200}" $py experiments/bench_train.py "${reduced[@]}" --members "$members" \
  --set 'env_overrides={ls_iterations: 4}' --out "$out/antfall_ls4.md" 2>&1 | grep --line-buffered -E "^antfall|physics|Error"
echo "== 2. checkpoint writes and reads, AntMaze, seeds $seeds of each algorithm"
timeout "${T2:-150}" $py experiments/bench_checkpoint.py --env antmaze \
  --sweep experiments/sweeps/table1_fast_gpu.yaml --set "seeds=$seeds" \
  --set "config.num_envs=$num_envs" --repeats 2 --out "$out/checkpoint.md" 2>&1 | grep --line-buffered -E "^\||Error" | awk '!seen[$0]++ { print; fflush() }'
echo "== 3. AntFall epoch, $rk4_members members, RK4, line search 4"
timeout "${T3:-240}" $py experiments/bench_train.py "${reduced[@]}" --members "$rk4_members" \
  --set 'env_overrides={integrator: rk4, ls_iterations: 4}' --out "$out/antfall_rk4_ls4.md" \
  2>&1 | grep --line-buffered -E "^antfall|physics|Error"
physics_batch=${PHYSICS_BATCH:-1280}
for row in ${PHYSICS_ROWS:-integrator=rk4 substeps=20 euler}; do
  overrides=${row#euler}
  # RK4 compiled for 58 s at 3,840 envs; 80 s cut its row at 1,280 (2026-12-24)
  limit=${T4:-$([ "$row" = integrator=rk4 ] && echo 160 || echo 80)}
  echo "== 4. AntFall physics, $physics_batch envs, ${overrides:-euler as the envs step} (at most $limit s)"
  antfall_physics "$limit" "$physics_batch" ${overrides:+--override $overrides} \
    --out "$out/physics_$physics_batch.md" | grep --line-buffered -E "^\| antfall|Error"
done
yardstick_batch=${YARDSTICK_BATCH:-8192}
for solver in ${ANT_SOLVERS:-brax 10/10}; do
  # brax: the ant as Brax builds it (Newton 1 / line search 4), beside the three tasks at
  # their defaults (10 / 10); I/L: the ant alone at that solver, the contacts' share
  if [ "$solver" = brax ]; then
    limit=${T5:-200}; args=()
    echo "== 5. yardstick, $yardstick_batch envs, the ant's own solver beside the tasks (at most $limit s)"
  else
    limit=${T5:-100}; args=(--envs "" --ant-solver "$solver")
    echo "== 5. yardstick, $yardstick_batch envs, the ant alone at solver $solver (at most $limit s)"
  fi
  timeout "$limit" $py experiments/bench_envs.py --batch-sizes "$yardstick_batch" "${args[@]}" \
    --steps 20 --repeats 2 --out "$out/yardstick.md" 2>&1 | grep --line-buffered -E "physics steps/s$|^\| a|Error"
done
date -u
