"""s3jax: S3, HRAC and HIRO on MJX Ant mazes in one compiled JAX training loop.

Public entry points:

* :func:`s3jax.train.make_train` — the compiled pieces of a run (PureJaxRL style).
* :func:`s3jax.run.run_population` — the host loop: logging, evaluation, checkpoints.
* :func:`s3jax.load` — a saved run's policies and MDN, for notebooks.
* :func:`s3jax.coarse_dynamics.mixture_moments`, :func:`s3jax.hierarchy.subgoal_transition`.
"""

from s3jax.loading import LoadedRun, load

__all__ = ["LoadedRun", "load"]
