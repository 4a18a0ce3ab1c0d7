# Is S3 at the default beta too weak to steer anything? docs/results.md ("S3's shaping:
# PBRS against a penalty"): at beta 0.1 the trace dispersion (0.10-0.12 goal units^2 over
# the whole AntMaze run) charges 0.011 per manager transition against an extrinsic
# manager reward of about -6.2, 0.2 % of it, and PBRS and the plain penalty trained
# alike. This sweep sizes beta to the extrinsic reward: beta 1 and 5 make the penalty
# about 2 % and 9 % of it (the paper: "a lower-order perturbation"), under both shapings,
# 3 seeds each, 12 members in one program, at the reduced AntMaze setting of
# table1_fast_gpu.yaml, to 2,304k steps, where the earlier runs' S3 and HRAC curves have
# levelled off. Ran 2026-12-22 on an H100 in two calls (docs/results.md, "S3's beta"):
# the plain penalty at beta 5 trained worst and PBRS at beta 5 best, the MDN's dispersion
# being 10x lower for an ant on its back (beta5_fast_gpu.yaml goes on from there):
#   SWEEP=experiments/sweeps/beta_scale_fast_gpu.yaml NAME=beta-scale BUFFERS=1 RESUME=auto \
#     EXTRA="--steps 2304000 --set config.eval_every=4" bash experiments/gpu_rows.sh antmaze 430
#   (the same with 115: the last 3 epochs)
algos: [s3]
seeds: [0, 1, 2]
hyper:
  beta: [1.0, 5.0]
  shaping: [pbrs, penalty]
config:
  num_envs: 256
  worker_updates_per_step: 0.1
  worker_batch_size: 640
  manager_updates_per_step: 0.5
  mdn_updates_per_step: 0.5
  eval_every: 2
  env_overrides: {iterations: 4, ls_iterations: 8}
