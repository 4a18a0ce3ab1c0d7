# The reduced setting of table1_fast_gpu.yaml for the tasks with a block, AntPush and
# AntFall: the same 15 members, envs, gradient steps and evaluation, with the envs'
# default solver, Newton iterations 10 / ls_iterations 10. At 4/8 the blocks' stiff
# contacts (SPEC solimp .995) no longer converge and ants flip 4x as often
# (envs_mjx/README.md, "Solver truncation").
algos: [hiro, hrac, s3]
seeds: [0, 1, 2, 3, 4]
config:
  num_envs: 256
  worker_updates_per_step: 0.1
  worker_batch_size: 640
  manager_updates_per_step: 0.5
  mdn_updates_per_step: 0.5
  eval_every: 2
