# The paper's Fig. 4 on one GPU (docs/results.md) at the reduced settings of
# table1_fast_gpu.yaml: S3 on AntMaze, c in {5, 10, 20, 50, 100}, 3 seeds per c. c is
# structural, so each value is its own program; on the device the five run as
# concurrent processes, one per c (experiments/gpu_rows.sh "antmaze@5 ... antmaze@100").
# At a few hundred envs a program is latency-bound, so 256 envs per member buys env
# steps at little extra physics time.
algos: [s3]
seeds: [0, 1, 2]
config:
  manager_period: [5, 10, 20, 50, 100]
  num_envs: 256
  worker_updates_per_step: 0.1
  worker_batch_size: 640
  manager_updates_per_step: 0.5
  mdn_updates_per_step: 0.5
  eval_every: 1
  env_overrides: {iterations: 4, ls_iterations: 8}
