"""A workaround for a deadlock of jaxlib 0.10's batched LAPACK kernels on the CPU.

MJX's smooth dynamics and Newton solver factor and solve small dense systems
(`cho_factor` / `cho_solve` of nv x nv matrices, nv = 14-16 for the Ant tasks) once
per env per physics step. On the CPU, jaxlib 0.10.2 lowers a batched Cholesky
(`potrf`) or triangular solve (`trsm`) to one LAPACK custom call that, above a batch
size, splits the batch across XLA's intra-op thread pool and blocks until its chunks
are done. When every pool thread is inside such a wait (two independent batched
factorisations on a 2-core machine suffice: the pool has two threads), no thread is
left to run the chunks: the program hangs with all threads idle. Measured on a 2-core
CPU, jaxlib 0.10.2, 2026-12-15: two independent Cholesky ops of 16 x 16 hang from a
batch of 384 (fine at 256), 32 x 32 from 64, two triangular solves from 1,024; a
population evaluation of 3 AntFall members x 50 episodes hung after its first epoch.
jaxlib 0.11 runs these kernels inline in open-source builds (the GPU image's 0.11.2
has no such wait), and on GPUs these ops go to cuSOLVER anyway.

`install()` re-registers the CPU lowering of both primitives so that a large batch
becomes several independent LAPACK calls, each below the size at which the kernel
splits. Every matrix is still factored by the same LAPACK routine, so results are
bitwise those of the unchunked call, and XLA may still run the chunks in parallel.
It is applied on import of `envs_mjx` for jaxlib < 0.11; set S3JAX_LAPACK_CHUNKS=0 to
leave JAX's lowering alone.
"""

from __future__ import annotations

import math
import os

import jax.numpy as jnp
import jaxlib
from jax._src.interpreters import mlir
from jax._src.lax import linalg as _linalg

# Largest work per LAPACK call, in multiply-adds, below the measured thresholds at
# which a call splits (Cholesky: n^3 per matrix, split between 1.0M and 1.4M; triangular
# solve: n^2 m per matrix, split between 131k and 262k) with a factor of 2 to spare.
CHOLESKY_WORK = 1 << 19
TRSM_WORK = 1 << 16

_installed = False


def chunk_size(work_per_matrix: int, budget: int) -> int:
    """How many matrices one LAPACK call may take: budget // work, at least 1."""
    return max(1, budget // max(1, work_per_matrix))


def _split_batch(fn, operands, chunk: int):
    """fn over the leading batch of `operands` (all (B, ...)) in independent pieces of
    at most `chunk`, concatenated: a static split, so XLA sees separate calls."""
    batch = operands[0].shape[0]
    outs = [fn(*(x[i:i + chunk] for x in operands)) for i in range(0, batch, chunk)]
    return jnp.concatenate(outs, axis=0)


def _cholesky_cpu(ctx, operand, *, original):
    (aval,) = ctx.avals_in
    n, batch_shape = aval.shape[-1], aval.shape[:-2]
    batch = math.prod(batch_shape)
    chunk = chunk_size(n**3, CHOLESKY_WORK)
    if batch <= chunk:
        return original(ctx, operand)

    def chunked(x):
        flat = x.reshape((batch, n, n))
        out = _split_batch(_linalg.cholesky_p.bind, (flat,), chunk)
        return out.reshape(x.shape)

    return mlir.lower_fun(chunked, multiple_results=False)(ctx, operand)


def _triangular_solve_cpu(ctx, a, b, *, original, **params):
    a_aval, b_aval = ctx.avals_in
    batch_shape = a_aval.shape[:-2]
    batch = math.prod(batch_shape)
    n = a_aval.shape[-1]
    rhs = math.prod(b_aval.shape[-2:]) // n
    chunk = chunk_size(n * n * rhs, TRSM_WORK)
    if batch <= chunk:
        return original(ctx, a, b, **params)

    def chunked(a, b):
        fa = a.reshape((batch, *a.shape[-2:]))
        fb = b.reshape((batch, *b.shape[-2:]))
        out = _split_batch(lambda x, y: _linalg.triangular_solve_p.bind(x, y, **params),
                           (fa, fb), chunk)
        return out.reshape(b.shape)

    return mlir.lower_fun(chunked, multiple_results=False)(ctx, a, b)


def needed() -> bool:
    """Whether this jaxlib has the splitting kernels (0.10.x) and it was not disabled."""
    if os.environ.get("S3JAX_LAPACK_CHUNKS", "1") == "0":
        return False
    major, minor = (int(p) for p in jaxlib.__version__.split(".")[:2])
    return (major, minor) < (0, 11)


def install() -> bool:
    """Register the chunked CPU lowerings once; returns whether they are in place."""
    global _installed
    if _installed or not needed():
        return _installed
    chol, trsm = _linalg._cholesky_cpu_lowering, _linalg._triangular_solve_cpu_lower
    mlir.register_lowering(
        _linalg.cholesky_p, lambda ctx, x: _cholesky_cpu(ctx, x, original=chol), platform="cpu")
    mlir.register_lowering(
        _linalg.triangular_solve_p,
        lambda ctx, a, b, **p: _triangular_solve_cpu(ctx, a, b, original=trsm, **p),
        platform="cpu")
    _installed = True
    return True
