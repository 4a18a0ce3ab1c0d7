# Table 1 on one GPU within the device's 10-minute command limit (docs/results.md):
# S3, HRAC, HIRO x 5 seeds = 15 members in one compiled program, at the SPEC settings
# except these, each a documented reduction:
#   * 64 parallel envs per member (the paper: 1), 960 in all;
#   * worker 0.5 gradient steps per transition (SPEC: 1); manager and MDN at the SPEC's
#     1 per manager transition; batch 128 (SPEC);
#   * evaluation (50 deterministic episodes, both protocols) every 4 epochs = 128k steps;
#   * the run targets 5M steps but is stopped by --time-budget-s; summary.json says
#     where (it resumes towards 5M from its last checkpoint).
algos: [hiro, hrac, s3]
seeds: [0, 1, 2, 3, 4]
config:
  num_envs: 64
  worker_updates_per_step: 0.5
  manager_updates_per_step: 1.0
  mdn_updates_per_step: 1.0
  eval_every: 4
