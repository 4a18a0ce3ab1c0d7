# A short GPU check that learning happens: HIRO, HRAC, S3 (seed 0) on AntMaze in one
# program, at a reduced update-to-data ratio (see docs/benchmarks.md for why).
algos: [hiro, hrac, s3]
seeds: [0]
config:
  num_envs: 256
  worker_updates_per_step: 0.1
  manager_updates_per_step: 0.25
  mdn_updates_per_step: 0.25
  eval_every: 2
