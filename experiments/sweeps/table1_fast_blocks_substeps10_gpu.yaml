# table1_fast_blocks_gpu.yaml with the 0.1 s control step as 10 Euler steps of 0.01 s
# (SPEC: 5 RK4 steps of 0.02). Under the SPEC's stiff block-maze contacts (solimp .995)
# the default 5 Euler steps keep randomly driven, pushed ants upside down 1.7-2.9x as
# long as RK4 does; 10 Euler steps bring that to 0.8-1.8x, at half RK4's cost
# (envs_mjx/README.md, "Integrator and contact stiffness"). For the test of whether the
# learned ants' flips (85-93 % of AntFall's evaluation episodes at 3M, docs/results.md)
# come from the physics; its physics costs about twice the default's (unmeasured on a GPU).
algos: [hiro, hrac, s3]
seeds: [0, 1, 2, 3, 4]
config:
  num_envs: 256
  worker_updates_per_step: 0.1
  worker_batch_size: 640
  manager_updates_per_step: 0.5
  mdn_updates_per_step: 0.5
  eval_every: 2
  env_overrides: {substeps: 10}
