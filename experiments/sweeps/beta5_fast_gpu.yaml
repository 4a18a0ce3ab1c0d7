# Does S3 at beta 5 separate from HRAC? docs/results.md ("S3's beta"): with 3 seeds to
# 2,304k, S3 with the paper's PBRS at beta 5 (its term about 9 % of the manager's
# extrinsic reward under a plain penalty) was the best arm (0.667 +- 0.053) and the plain
# penalty at beta 5 the worst; whether beta matters under PBRS, and whether S3 then beats
# HRAC, three seeds could not say. This runs S3 (PBRS, beta 5) beside HRAC at its preset,
# 5 seeds each, 10 members in one program, at table1_fast_gpu.yaml's reduced AntMaze
# setting, to the paper's 5M steps. Not yet run. From the beta-scale run (12 members:
# 21.9 s an epoch on an H100) about 19 s an epoch, and about 17 s on the fixed physics
# (the 15-member AntMaze row's epoch fell from 27.2 to 24.9 s with it, 2026-12-23),
# 39 epochs: two back-to-back calls,
#   SWEEP=experiments/sweeps/beta5_fast_gpu.yaml NAME=beta5 BUFFERS=1 RESUME=auto \
#     EXTRA="--set config.eval_every=4" bash experiments/gpu_rows.sh antmaze 540
# issued twice (about 1,100 device seconds with the machine's start). Add hiro to algos
# for a whole Table 1 row with S3 at beta 5 (15 members, about 25 device minutes).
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
