# S3's intrinsic weight and dispersion choice, swept as traced coefficients (one program).
algos: [s3]
seeds: [0, 1, 2]
hyper:
  beta: [0.01, 0.1, 1.0]
  dispersion: [trace, logdet]
