# The test of whether AntFall's learned ants flip because of the physics: S3's 5 members
# of table1_fast_blocks_gpu.yaml with the 0.1 s control step as 10 Euler steps of 0.01 s
# (SPEC: 5 RK4 steps of 0.02). Under the SPEC's stiff block-maze contacts (solimp .995)
# the default 5 Euler steps keep randomly driven, pushed ants upside down 1.7-2.9x as
# long as RK4 does; 10 Euler steps bring that to 0.8-1.8x, at half RK4's cost
# (envs_mjx/README.md, "Integrator and contact stiffness"). Compare eval/flipped_final
# and train/flipped_final with S3's in the AntFall run to 3,072k (docs/results.md:
# 0.74 at 512k, 0.87 at 1,280k, 0.90-0.91 from 2.3M on). Physics costs about twice the
# default's per step (unmeasured on a GPU); 5 members instead of 15 buy the steps back.
#   SWEEP=experiments/sweeps/flip_test_substeps10_gpu.yaml NAME=sub10 BUFFERS=1 \
#     RESUME=auto bash experiments/gpu_rows.sh antfall 540
algos: [s3]
seeds: [0, 1, 2, 3, 4]
config:
  num_envs: 256
  worker_updates_per_step: 0.1
  worker_batch_size: 640
  manager_updates_per_step: 0.5
  mdn_updates_per_step: 0.5
  eval_every: 2
  env_overrides: {substeps: 10}
