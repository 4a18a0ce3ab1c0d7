# The paper's Fig. 4: S3 on AntMaze with c in {5, 10, 20, 50, 100}, 5 seeds each.
# c is structural (it shapes the manager buffer), so each value is its own compiled
# program, run one after another into <run_dir>/c<value>.
algos: [s3]
seeds: [0, 1, 2, 3, 4]
config:
  manager_period: [5, 10, 20, 50, 100]
