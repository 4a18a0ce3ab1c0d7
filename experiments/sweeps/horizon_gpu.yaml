# The paper's Fig. 4 on one GPU (docs/results.md): S3 on AntMaze, c in {5, 10, 20, 50, 100},
# at the reduced settings of table1_gpu.yaml. c is structural, so each value is its own
# program; on the device the five run as concurrent processes, one per c:
#   python3 experiments/sweep.py --env antmaze --sweep experiments/sweeps/horizon_gpu.yaml \
#       --set config.manager_period=20 --name antmaze-horizon-c20 --time-budget-s 400
algos: [s3]
seeds: [0, 1, 2]
config:
  manager_period: [5, 10, 20, 50, 100]
  num_envs: 64
  worker_updates_per_step: 0.5
  manager_updates_per_step: 1.0
  mdn_updates_per_step: 1.0
  eval_every: 2
