# Does S3's dispersion signal steer the manager once it is not potential-based?
# docs/results.md ("Why S3 tracks HRAC"): under SPEC 4's PBRS indexing the subgoal's own
# dispersion cancels out of Q(s_k, g_k), so S3 can differ from HRAC only through learning
# transients. This sweep runs S3 (PBRS, the paper) and S3 with a plain penalty
# r~ = r_ext - beta Psi(s_k, g_k) (shaping: penalty) side by side in one program, at
# table1_fast_gpu.yaml's reduced AntMaze setting, whose HRAC row it compares with (HRAC
# is S3 at beta = 0, where both shapings are zero). Ran to 4,608k in two calls on an H200
# (2026-12-19; docs/results.md, "S3's shaping: PBRS against a penalty"): the two forms
# trained alike, the penalty being 0.2 % of the extrinsic reward at beta 0.1
# (beta_scale_fast_gpu.yaml goes on from there):
#   SWEEP=experiments/sweeps/shaping_fast_gpu.yaml NAME=shaping BUFFERS=1 RESUME=auto \
#     bash experiments/gpu_rows.sh antmaze 540
#   SWEEP=experiments/sweeps/shaping_fast_gpu.yaml NAME=shaping BUFFERS=1 RESUME=auto \
#     bash experiments/gpu_rows.sh antmaze 445
algos: [s3]
seeds: [0, 1, 2, 3, 4]
hyper:
  shaping: [pbrs, penalty]
config:
  num_envs: 256
  worker_updates_per_step: 0.1
  worker_batch_size: 640
  manager_updates_per_step: 0.5
  mdn_updates_per_step: 0.5
  eval_every: 2
  env_overrides: {iterations: 4, ls_iterations: 8}
