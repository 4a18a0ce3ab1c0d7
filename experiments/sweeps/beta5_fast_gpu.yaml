# Does S3 at beta 5 separate from HRAC? docs/results.md ("S3's beta"): with 3 seeds to
# 2,304k, S3 with the paper's PBRS at beta 5 (its term about 9 % of the manager's
# extrinsic reward under a plain penalty) was the best arm (0.667 +- 0.053) and the plain
# penalty at beta 5 the worst. This runs S3 (PBRS, beta 5) beside HRAC at its preset,
# 5 seeds each, 10 members in one program, at table1_fast_gpu.yaml's reduced AntMaze
# setting, to the paper's 5M steps. Run on 2026-12-23 (docs/results.md, "S3 at beta 5
# against HRAC"): 18.5 s an epoch on an H200, 860 s of run in two back-to-back calls,
#   SWEEP=experiments/sweeps/beta5_fast_gpu.yaml NAME=beta5 BUFFERS=1 RESUME=auto \
#     EXTRA="--set config.eval_every=4" bash experiments/gpu_rows.sh antmaze 540   # then 480
# (about 1,070 device seconds with the machine's start). S3 learned sooner and ended level
# with HRAC; another HRAC draw learned as soon. Five more seeds of each arm, the same two
# calls with NAME=beta5-s5 and EXTRA="--set seeds=[5,6,7,8,9] --set config.eval_every=4",
# then make table RUNS="runs/antmaze-beta5 runs/antmaze-beta5-s5" ARGS=--merge.
# Add hiro to algos for a whole Table 1 row with S3 at beta 5 (15 members, about 25
# device minutes).
algos: [hrac, s3]
seeds: [0, 1, 2, 3, 4]
algo_hyper:
  s3: {beta: 5.0}
config:
  num_envs: 256
  worker_updates_per_step: 0.1
  worker_batch_size: 640
  manager_updates_per_step: 0.5
  mdn_updates_per_step: 0.5
  eval_every: 4
  env_overrides: {iterations: 4, ls_iterations: 8}
