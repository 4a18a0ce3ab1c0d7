"""The CPU LAPACK workaround (envs_mjx/cpu_lapack.py): same numbers, no deadlock."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs_mjx  # noqa: F401  (installs the chunked lowerings)
from envs_mjx import cpu_lapack

pytestmark = pytest.mark.skipif(not cpu_lapack.needed(), reason="jaxlib >= 0.11 has no split")


def spd(key, shape, n):
    a = jax.random.normal(key, (*shape, n, n))
    return a @ jnp.swapaxes(a, -1, -2) + n * jnp.eye(n)


def test_chunked_cholesky_is_bitwise_the_unchunked_one():
    """A batch of 3 x 200 16 x 16 matrices, split into calls of at most 128, equals the
    same matrices factored in calls of 8 (below any split) to the last bit."""
    assert cpu_lapack.chunk_size(16**3, cpu_lapack.CHOLESKY_WORK) == 128
    a = spd(jax.random.PRNGKey(0), (3, 200), 16)
    chol = jax.jit(jnp.linalg.cholesky)
    assert chol.lower(a).as_text().count("lapack_spotrf_ffi") >= 5  # ceil(600 / 128)
    ref = np.concatenate([np.asarray(chol(a.reshape(600, 16, 16)[i:i + 8])) for i in range(0, 600, 8)])
    np.testing.assert_array_equal(np.asarray(chol(a)).reshape(600, 16, 16), ref)
    np.testing.assert_allclose(ref, np.linalg.cholesky(np.asarray(a, np.float64).reshape(600, 16, 16)),
                               rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("left_side,lower,transpose_a", [(True, True, False), (False, False, True)])
def test_chunked_triangular_solve_is_bitwise_the_unchunked_one(left_side, lower, transpose_a):
    """1,000 triangular solves (cho_solve's kernel), 3 right-hand sides each, both sides."""
    key_a, key_b = jax.random.split(jax.random.PRNGKey(1))
    t = jnp.linalg.cholesky(spd(key_a, (1000,), 16))
    t = t if lower else jnp.swapaxes(t, -1, -2)
    b = jax.random.normal(key_b, (1000, 16, 3) if left_side else (1000, 3, 16))
    solve = jax.jit(lambda a, b: jax.lax.linalg.triangular_solve(
        a, b, left_side=left_side, lower=lower, transpose_a=transpose_a))
    assert solve.lower(t, b).as_text().count("lapack_strsm_ffi") >= 2
    ref = np.concatenate([np.asarray(solve(t[i:i + 8], b[i:i + 8])) for i in range(0, 1000, 8)])
    np.testing.assert_array_equal(np.asarray(solve(t, b)), ref)


def test_two_large_batched_factorisations_do_not_deadlock():
    """The deadlock itself: two independent Cholesky ops of 512 16 x 16 matrices hang
    jaxlib 0.10.2 on a 2-core CPU without the workaround (measured); with it they run."""
    script = textwrap.dedent("""
        import jax, jax.numpy as jnp
        import envs_mjx
        a = jax.random.normal(jax.random.PRNGKey(0), (512, 16, 16))
        a = a @ jnp.swapaxes(a, -1, -2) + 16 * jnp.eye(16)
        f = jax.jit(lambda a, b: jnp.linalg.cholesky(a).sum() + jnp.linalg.cholesky(b).sum())
        for i in range(30):
            f(a, 2.0 * a + i).block_until_ready()
        print("done")
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().endswith("done")


def test_chunk_size_is_at_least_one():
    assert cpu_lapack.chunk_size(10**9, cpu_lapack.CHOLESKY_WORK) == 1
    assert cpu_lapack.chunk_size(4**3, cpu_lapack.CHOLESKY_WORK) == 8192
