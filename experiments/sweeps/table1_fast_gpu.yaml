# Table 1 at a reduced, faster setting (docs/results.md, docs/benchmarks.md): the same
# 15 members in one program as table1_gpu.yaml, with each lever taken from the measured
# split of a 15-member AntMaze epoch on the H100 (physics 45 %, worker steps 37 %):
#   * 256 parallel envs per member, 3840 in all: MJX physics is latency-bound at 960
#     envs and several times faster per env step at a few thousand;
#   * worker 0.1 gradient steps per transition at batch 640 (64 samples replayed per
#     transition; SPEC: 1 step at batch 128, 128 samples);
#   * manager and MDN 0.5 steps per manager transition, batch 128;
#   * AntMaze solver at iterations 4, ls_iterations 8 (measured safe for AntMaze only,
#     envs_mjx/README.md; AntPush/AntFall keep 10/10 for their blocks);
#   * evaluation (50 deterministic episodes, both protocols) every 2 epochs = 256k steps.
algos: [hiro, hrac, s3]
seeds: [0, 1, 2, 3, 4]
config:
  num_envs: 256
  worker_updates_per_step: 0.1
  worker_batch_size: 640
  manager_updates_per_step: 0.5
  mdn_updates_per_step: 0.5
  eval_every: 2
  env_overrides: {iterations: 4, ls_iterations: 8}
