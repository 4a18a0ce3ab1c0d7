# The test of whether AntFall's learned ants flip because of the physics: S3's 5 members
# of table1_fast_blocks_gpu.yaml with the SPEC's integrator, RK4 (the envs' default is
# Euler, for MJX's ~4x). Under saturated (bang-bang) random torques the default Euler
# step keeps ants upside down 6x as long as RK4 in AntFall (0.450 against 0.075 of the
# time), 4x in AntPush and AntMaze; Euler needs 20 substeps of 0.005 s, RK4's cost, to
# match (envs_mjx/README.md, "Integrator and contact stiffness"). Compare
# eval/flipped_final and train/flipped_final with S3's in the AntFall run to 3,072k
# (docs/results.md: 0.74 at 512k, 0.87 at 1,280k, 0.90-0.91 from 2.3M on). Physics
# costs about 4x the default's per step (unmeasured here on a GPU); 5 members instead
# of 15 buy some of the steps back.
#   SWEEP=experiments/sweeps/flip_test_rk4_gpu.yaml NAME=rk4 BUFFERS=1 \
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
  env_overrides: {integrator: rk4}
