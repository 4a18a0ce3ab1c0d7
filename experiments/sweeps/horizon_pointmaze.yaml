# A CPU stand-in for the paper's Fig. 4 (docs/results.md): S3 on a U-shaped PointMaze
# (the AntMaze shape in 2-unit cells; the shortest path from the start to the evaluation
# goal is 12 units = 24 steps), episodes of 100 steps, c in {5, 10, 20, 50, 100}, 3 seeds.
# It runs the horizon-study pipeline end to end on real runs in minutes on a CPU; it is
# not the paper's AntMaze experiment (experiments/sweeps/horizon_gpu.yaml needs a GPU).
#   make sweep ENV=pointmaze SWEEP=experiments/sweeps/horizon_pointmaze.yaml STEPS=192000
algos: [s3]
seeds: [0, 1, 2]
config:
  manager_period: [5, 10, 20, 50, 100]
  env_overrides:
    grid: [[1, 1, 1, 1, 1], [1, 0, 0, 0, 1], [1, 1, 1, 0, 1], [1, 0, 0, 0, 1], [1, 1, 1, 1, 1]]
    start: [3, 1]
    eval_goal: [0.0, -4.0]
    episode_length: 100
  num_envs: 16
  episodes_per_epoch: 2
  hidden: [64, 64]
  batch_size: 64
  worker_buffer_size: 8192
  manager_buffer_size: 2048
  learning_starts: 1000
  mdn_hidden: [16]
  mdn_components: 2
  cvar_samples: 8
  adjacency_every: 20000
  adjacency_train_steps: 20
  adjacency_batch: 32
  worker_updates_per_step: 0.25
  manager_updates_per_step: 1.0
  mdn_updates_per_step: 0.25
  num_eval_episodes: 32
  eval_every: 5
