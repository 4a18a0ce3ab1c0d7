# S3 vs HRAC vs HIRO, 5 seeds each: 15 members in one compiled program (paper Table 1).
algos: [hiro, hrac, s3]
seeds: [0, 1, 2, 3, 4]
