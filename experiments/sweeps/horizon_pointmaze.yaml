# A CPU stand-in for the paper's Fig. 4 (docs/results.md): S3 on the pure-JAX PointMaze
# (episodes of 50 steps, so c must divide 50), c in {5, 10, 25, 50}, 3 seeds each.
# It exercises the horizon-study pipeline end to end on real runs; it is not the
# paper's AntMaze experiment (experiments/sweeps/horizon.yaml, which needs a GPU).
#   make sweep ENV=pointmaze SWEEP=experiments/sweeps/horizon_pointmaze.yaml STEPS=128000
algos: [s3]
seeds: [0, 1, 2]
config:
  manager_period: [5, 10, 25, 50]
  num_envs: 16
  episodes_per_epoch: 4
  hidden: [64, 64]
  batch_size: 64
  worker_buffer_size: 4096
  manager_buffer_size: 1024
  learning_starts: 500
  mdn_hidden: [16]
  mdn_components: 2
  cvar_samples: 8
  adjacency_every: 20000
  adjacency_train_steps: 5
  adjacency_batch: 16
  worker_updates_per_step: 0.25
  manager_updates_per_step: 1.0
  mdn_updates_per_step: 0.25
  num_eval_episodes: 32
  eval_every: 5
