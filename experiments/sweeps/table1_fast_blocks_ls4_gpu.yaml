# The block tasks' reduced-setting row (table1_fast_blocks_gpu.yaml: 15 members, 256 envs
# each, worker UTD 0.1 at batch 640, manager and MDN 0.5) with MJX's line search cut to
# 4 iterations (Newton stays at 10; the envs' default Euler integrator).
# Why: a row must finish inside one session's device time (a 15-member checkpoint,
# ~135 MB without buffers, cannot be carried to the next session), and at RK4 a
# 15-member block-task row needs about 40 device minutes (table1_fast_blocks_rk4_gpu.yaml).
# Line search 4 moves MJX's ants no further from 10/10 than a 1e-6 nudge of the start
# does (envs_mjx/README.md, "MJX's line search is a fixed cost") and ran AntFall's
# physics 1.53x as fast on an H200: AntPush's 5M row ran there in three back-to-back
# calls (2026-12-20: epoch 30.7 s, 1,541 s of run, 1,738 of the session's 1,800 device
# seconds with the machine's start; docs/results.md, "AntPush to 5M steps").
# Back-to-back calls (each resumes the last one's checkpoint on the warm machine):
#   SWEEP=experiments/sweeps/table1_fast_blocks_ls4_gpu.yaml NAME=fast-ls4 BUFFERS=1 \
#     RESUME=auto bash experiments/gpu_rows.sh antpush 545
algos: [hiro, hrac, s3]
seeds: [0, 1, 2, 3, 4]
config:
  num_envs: 256
  worker_updates_per_step: 0.1
  worker_batch_size: 640
  manager_updates_per_step: 0.5
  mdn_updates_per_step: 0.5
  eval_every: 2
  env_overrides: {ls_iterations: 4}
