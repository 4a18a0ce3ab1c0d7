"""Tests for s3jax.coarse_dynamics: mixture moments, dispersions, PBRS, MDN training."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import OPTIMISED  # tests/ is on sys.path (pytest's default import mode)

from s3jax import coarse_dynamics as cd


@functools.partial(jax.jit, static_argnums=(1, 2, 3))
def _random_mixture(key: jax.Array, batch: tuple[int, ...], k: int, d: int) -> cd.MixtureParams:
    """Random well-conditioned mixture parameters with batch shape ``batch``."""
    k1, k2, k3 = jax.random.split(key, 3)
    logits = jax.random.normal(k1, batch + (k,))
    means = 3.0 * jax.random.normal(k2, batch + (k, d))
    raw = jax.random.normal(k3, batch + (k, d, d))
    tril = jnp.tril(raw, -1) + jnp.eye(d) * (0.3 + jnp.abs(raw))
    return cd.MixtureParams(logits, means, tril)


def _np_moments(p: cd.MixtureParams) -> tuple[np.ndarray, np.ndarray]:
    """Reference mixture mean/covariance from E[XX^T] - mu mu^T (a different formula)."""
    w = np.asarray(jax.nn.softmax(p.logits, -1), np.float64)
    mu_k = np.asarray(p.means, np.float64)
    l_k = np.asarray(p.scale_tril, np.float64)
    sig_k = l_k @ np.swapaxes(l_k, -1, -2)
    mu = np.einsum("...k,...kd->...d", w, mu_k)
    second = np.einsum("...k,...kij->...ij", w, sig_k + mu_k[..., :, None] * mu_k[..., None, :])
    return mu, second - mu[..., :, None] * mu[..., None, :]


# ---------------------------------------------------------------------------- moments


def _check_sample_moments(x: np.ndarray, mean: jax.Array, cov: jax.Array) -> None:
    """Sample mean/covariance of ``x [n, D]`` agree with (mean, cov) within 5 standard errors.

    The standard error of each sample-covariance entry is estimated from the samples
    themselves, sqrt(Var[(x_i - m_i)(x_j - m_j)] / n), so the tolerance adapts to the
    mixture's (non-Gaussian) fourth moments; 5 SE ~ a 1-in-10^6 false alarm per entry.
    """
    n = x.shape[0]
    mc_mean = x.mean(0)
    c = x - mc_mean
    prods = c[:, :, None] * c[:, None, :]
    se_cov = prods.std(0) / np.sqrt(n)
    se_mean = x.std(0) / np.sqrt(n)
    assert np.all(np.abs(np.asarray(mean) - mc_mean) < 5 * se_mean + 1e-4)
    assert np.all(np.abs(np.asarray(cov) - prods.mean(0)) < 5 * se_cov + 1e-4)


def test_mixture_covariance_matches_monte_carlo():
    p = _random_mixture(jax.random.PRNGKey(0), (), k=3, d=3)
    mean, cov = cd.predictive_moments(p)
    n = 200_000
    # samples of the distrax mixture
    x = cd.mixture_distribution(p).sample(seed=jax.random.PRNGKey(1), sample_shape=(n,))
    _check_sample_moments(np.asarray(x, np.float64), mean, cov)
    # and of the direct sampler used for CVaR (same law)
    x2 = cd.mixture_sample(jax.random.PRNGKey(2), p, n)
    assert x2.shape == (n, 3)
    _check_sample_moments(np.asarray(x2, np.float64), mean, cov)
    # the direct sampler keeps batch shapes: [n, ...batch, D]
    pb = _random_mixture(jax.random.PRNGKey(3), (2, 4), k=3, d=3)
    assert cd.mixture_sample(jax.random.PRNGKey(4), pb, 5).shape == (5, 2, 4, 3)
    # and the between-mode term matters here (means 3 apart, component stds ~ 1)
    within = np.einsum(
        "k,kij->ij",
        np.asarray(jax.nn.softmax(p.logits)),
        np.asarray(cd.component_covariances(p.scale_tril)),
    )
    assert np.trace(np.asarray(cov)) > 1.5 * np.trace(within)


def test_mixture_moments_batch_shapes_and_reference():
    p = _random_mixture(jax.random.PRNGKey(2), (4, 5), k=3, d=2)
    w = jax.nn.softmax(p.logits, -1)
    covs = cd.component_covariances(p.scale_tril)
    mean, cov = cd.mixture_moments(w, p.means, covs)
    assert mean.shape == (4, 5, 2) and cov.shape == (4, 5, 2, 2)
    ref_mean, ref_cov = _np_moments(p)
    np.testing.assert_allclose(mean, ref_mean, rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(cov, ref_cov, rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(cov, np.swapaxes(np.asarray(cov), -1, -2), atol=1e-5)
    # jit + vmap give the same answer
    vm = jax.jit(jax.vmap(cd.mixture_moments))(w, p.means, covs)
    np.testing.assert_allclose(vm[1], cov, rtol=1e-5, atol=1e-5)


def test_single_component_reduces_to_component():
    p = _random_mixture(jax.random.PRNGKey(3), (6,), k=1, d=3)
    mean, cov = cd.predictive_moments(p)
    np.testing.assert_allclose(mean, p.means[:, 0], rtol=1e-6)
    np.testing.assert_allclose(cov, cd.component_covariances(p.scale_tril)[:, 0], rtol=1e-6)


def test_mdn_outputs_spd_covariances():
    mdn = cd.MDN(num_components=4, out_dim=3, hidden=(16,))
    x = 3.0 * jax.random.normal(jax.random.PRNGKey(4), (64, 7))
    params = jax.jit(mdn.init)(jax.random.PRNGKey(5), x)
    out = jax.jit(mdn.apply)(params, x)
    assert out.logits.shape == (64, 4)
    assert out.means.shape == (64, 4, 3)
    assert out.scale_tril.shape == (64, 4, 3, 3)
    tril = np.asarray(out.scale_tril)
    assert np.all(np.triu(tril, 1) == 0.0)
    assert np.all(np.diagonal(tril, axis1=-2, axis2=-1) >= cd.SCALE_FLOOR)
    # positive Cholesky diagonal <=> SPD; check the product too (float64 to avoid round-off)
    l64 = tril.astype(np.float64)
    eig = np.linalg.eigvalsh(l64 @ np.swapaxes(l64, -1, -2))
    assert np.all(eig > 0)


def test_mdn_input_and_target():
    obs_t = jnp.arange(5.0)
    obs_tc = obs_t + jnp.array([1.0, -2.0, 3.0, 4.0, 5.0])
    g = jnp.array([7.0, 8.0])
    np.testing.assert_array_equal(cd.mdn_input(obs_t, g), [0, 1, 2, 3, 4, 7, 8])
    np.testing.assert_array_equal(cd.mdn_target(obs_t, obs_tc, 2), [1.0, -2.0])
    np.testing.assert_array_equal(cd.mdn_target(obs_t, obs_tc, 3), [1.0, -2.0, 3.0])


# ------------------------------------------------------------------------- dispersions


def test_dispersion_index():
    assert [cd.dispersion_index(n) for n in cd.DISPERSIONS] == [0, 1, 2, 3, 4]
    with pytest.raises(ValueError, match="trace"):
        cd.dispersion_index("variance")


def test_dispersions_against_direct_computation():
    p = _random_mixture(jax.random.PRNGKey(6), (8,), k=3, d=3)
    g = jax.random.normal(jax.random.PRNGKey(7), (8, 3))
    vals = np.asarray(jax.jit(cd.dispersion_all)(p, g, jax.random.PRNGKey(8)))
    assert vals.shape == (8, 5)
    ref_mean, ref_cov = _np_moments(p)
    np.testing.assert_allclose(vals[:, 0], np.trace(ref_cov, axis1=-2, axis2=-1), rtol=1e-4)
    np.testing.assert_allclose(vals[:, 1], np.linalg.slogdet(ref_cov)[1], rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(vals[:, 2], np.linalg.eigvalsh(ref_cov)[:, -1], rtol=1e-4)
    miss = np.trace(ref_cov, axis1=-2, axis2=-1) + np.sum((ref_mean - np.asarray(g)) ** 2, -1)
    np.testing.assert_allclose(vals[:, 3], miss, rtol=1e-4)
    # convenience form and traced selection agree with the stacked values
    each = jax.jit(
        lambda p, g, k: jnp.stack([cd.dispersion(n, p, g, k) for n in cd.DISPERSIONS], -1)
    )(p, g, jax.random.PRNGKey(8))
    np.testing.assert_allclose(each, vals, rtol=1e-5, atol=1e-6)
    # from the moments alone (an evaluation record's), every Psi but the CVaR
    moments = cd.predictive_moments(p)
    for i, name in enumerate(cd.DISPERSIONS[:4]):
        np.testing.assert_allclose(cd.dispersion_of_moments(name, *moments, g), vals[:, i],
                                   rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="components"):
        cd.dispersion_of_moments("cvar", *moments, g)
    with pytest.raises(ValueError, match="needs the subgoal"):
        cd.dispersion_of_moments("miss_sq", *moments)
    sel = jax.jit(cd.select_dispersion)
    for i in range(len(cd.DISPERSIONS)):
        np.testing.assert_allclose(sel(jnp.asarray(vals), jnp.int32(i)), vals[:, i])
    # per-member traced index inside vmap
    idx = jnp.arange(8) % 5
    picked = jax.vmap(cd.select_dispersion)(jnp.asarray(vals), idx)
    np.testing.assert_allclose(picked, vals[np.arange(8), np.asarray(idx)])


def test_miss_sq_matches_monte_carlo():
    p = _random_mixture(jax.random.PRNGKey(9), (), k=2, d=2)
    g = jnp.array([1.0, -2.0])
    n = 200_000
    x = np.asarray(
        cd.mixture_distribution(p).sample(seed=jax.random.PRNGKey(10), sample_shape=(n,)),
        np.float64,
    )
    d2 = np.sum((x - np.asarray(g)) ** 2, -1)
    exact = float(cd.dispersion("miss_sq", p, g))
    assert abs(exact - d2.mean()) < 5 * d2.std() / np.sqrt(n)


def test_cvar_upper_is_empirical_expected_shortfall():
    v = np.random.default_rng(0).normal(size=(3, 50)).astype(np.float32)
    got = np.asarray(cd.cvar_upper(jnp.asarray(v), 0.1))
    ref = np.sort(v, -1)[:, ::-1][:, :5].mean(-1)
    np.testing.assert_allclose(got, ref, rtol=1e-5)
    # fractional tail: alpha*N = 2.5 -> top two fully, third with weight 1/2
    got = float(cd.cvar_upper(jnp.asarray(v[0]), 0.05))
    s = np.sort(v[0])[::-1]
    np.testing.assert_allclose(got, (s[0] + s[1] + 0.5 * s[2]) / 2.5, rtol=1e-5)


def test_cvar_against_large_sample_numpy():
    p = _random_mixture(jax.random.PRNGKey(11), (), k=2, d=2)
    g = jnp.array([0.5, 0.5])
    alpha = 0.1
    # independent numpy sampler of the same mixture
    rng = np.random.default_rng(1)
    n = 400_000
    w = np.asarray(jax.nn.softmax(p.logits), np.float64)
    w = w / w.sum()
    comp = rng.choice(len(w), size=n, p=w)
    eps = rng.normal(size=(n, 2))
    x = np.asarray(p.means, np.float64)[comp] + np.einsum(
        "nij,nj->ni", np.asarray(p.scale_tril, np.float64)[comp], eps
    )
    dist = np.linalg.norm(x - np.asarray(g), axis=-1)
    ref = np.sort(dist)[-int(alpha * n) :].mean()
    # large static sample count: the JAX estimator converges to the same value
    # (sd of a 20k-sample CVaR_0.1 estimate ~ sd(tail)/sqrt(2000) < 1% of the value here)
    cvar = jax.jit(functools.partial(cd.dispersion, "cvar"), static_argnums=4)
    big = float(cvar(p, g, jax.random.PRNGKey(12), alpha, 20_000))
    assert abs(big - ref) < 0.03 * ref
    # default 64 samples: finite, positive, batched over keys, same order as the truth
    keys = jax.random.split(jax.random.PRNGKey(13), 256)
    small = jax.jit(jax.vmap(lambda k: cvar(p, g, k, alpha, 64)))(keys)
    assert np.all(np.isfinite(small)) and np.all(small > 0)
    assert abs(float(small.mean()) - ref) < 0.2 * ref
    # CVaR exceeds the mean miss-distance
    assert ref > dist.mean()


# -------------------------------------------------------------------------------- PBRS


def test_pbrs_telescopes():
    rng = np.random.default_rng(2)
    k_steps = 37
    gamma = 0.99
    beta = 0.3
    psi = rng.uniform(0.0, 5.0, size=k_steps)
    phi = np.concatenate([[0.0], np.asarray(cd.potential(beta, jnp.asarray(psi)))])  # Phi_0=0
    phi = jnp.asarray(phi, jnp.float32)
    ext = jnp.asarray(rng.normal(size=k_steps), jnp.float32)
    disc = gamma ** np.arange(k_steps)

    shaped = cd.shaped_reward(ext, phi[1:], phi[:-1], gamma, True)
    shaping = np.asarray(shaped - ext, np.float64)
    np.testing.assert_allclose(
        np.sum(disc * shaping), gamma**k_steps * float(phi[-1]) - float(phi[0]), atol=1e-4
    )
    # Algorithm 1's undiscounted form: the plain sum telescopes
    shaped1 = cd.shaped_reward(ext, phi[1:], phi[:-1], gamma, jnp.float32(0.0))
    np.testing.assert_allclose(
        np.sum(np.asarray(shaped1 - ext, np.float64)), float(phi[-1] - phi[0]), atol=1e-4
    )
    # with a nonzero start potential the boundary term is still exactly -Phi_0
    phi2 = phi.at[0].set(1.7)
    shaping2 = np.asarray(cd.shaped_reward(0.0 * ext, phi2[1:], phi2[:-1], gamma, True))
    np.testing.assert_allclose(
        np.sum(disc * shaping2), gamma**k_steps * float(phi2[-1]) - 1.7, atol=1e-4
    )
    # traced use_gamma under vmap
    both = jax.vmap(lambda u: cd.shaped_reward(ext, phi[1:], phi[:-1], gamma, u))(
        jnp.array([True, False])
    )
    np.testing.assert_allclose(both[0], shaped)
    np.testing.assert_allclose(both[1], shaped1)
    assert float(cd.potential(2.0, jnp.float32(3.0))) == -6.0


def test_potential_is_exactly_zero_without_beta_whatever_the_dispersion():
    """HIRO and HRAC (beta = 0) never see an inf or NaN dispersion of an untrained MDN."""
    psi = jnp.array([jnp.nan, jnp.inf, -jnp.inf, 2.0])
    np.testing.assert_array_equal(cd.potential(0.0, psi), np.zeros(4))
    betas = jnp.array([0.0, 0.5])
    phi = jax.vmap(cd.potential, in_axes=(0, None))(betas, psi)
    np.testing.assert_array_equal(phi[0], np.zeros(4))
    assert np.isnan(phi[1, 0]) and phi[1, 1] == -np.inf and phi[1, 3] == -1.0  # S3 surfaces it


def _discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """G_k = sum_j gamma^j r_{k+j} over one episode of manager steps (no bootstrap)."""
    out, g = np.zeros_like(rewards), 0.0
    for k in range(len(rewards) - 1, -1, -1):
        g = rewards[k] + gamma * g
        out[k] = g
    return out


def test_pbrs_return_is_blind_to_the_subgoals_own_dispersion_and_penalty_is_not():
    """Why S3 (PBRS, SPEC indexing) cannot steer the manager through its critic: with
    Phi_k the potential of period k's own (s_k, g_k), the return from period k is
    -Phi_{k-1} + gamma^(K-k) Phi_{K-1}; Phi_k itself cancels (exactly with gamma, up to a
    factor 1 - gamma without it). The ``penalty`` shaping keeps it with weight 1."""
    rng = np.random.default_rng(5)
    steps, gamma, k = 12, 0.99, 4
    ext = rng.normal(size=steps).astype(np.float32)
    phi = rng.uniform(-3.0, 0.0, size=steps).astype(np.float32)
    bumped = phi.copy()
    bumped[k] -= 1.0  # a more dispersed subgoal at period k

    def prev(p):  # Phi_{k-1}, with Phi_0 = 0 at the episode start
        return np.concatenate([[0.0], p[:-1]]).astype(np.float32)

    def returns(p, use_gamma, shaping):
        r = cd.shaped_reward(jnp.asarray(ext), jnp.asarray(p), jnp.asarray(prev(p)), gamma,
                             use_gamma, cd.shaping_index(shaping))
        return _discounted_returns(np.asarray(r, np.float64), gamma)

    change = returns(bumped, True, "pbrs") - returns(phi, True, "pbrs")
    np.testing.assert_allclose(change[k], 0.0, atol=1e-5)  # Q(s_k, g_k) does not see it
    np.testing.assert_allclose(change[k + 1], 1.0, atol=1e-5)  # the next period's -Phi_k
    no_gamma = returns(bumped, False, "pbrs") - returns(phi, False, "pbrs")
    np.testing.assert_allclose(no_gamma[k], -(1 - gamma), atol=1e-5)
    penalty = returns(bumped, True, "penalty") - returns(phi, True, "penalty")
    np.testing.assert_allclose(penalty[k], -1.0, atol=1e-5)
    np.testing.assert_allclose(penalty[k + 1], 0.0, atol=1e-5)
    # the penalty form is r_ext + Phi_t, whatever use_gamma and Phi_{t-c}
    r = cd.shaped_reward(jnp.asarray(ext), jnp.asarray(phi), jnp.asarray(prev(phi)), gamma,
                         False, 1)
    np.testing.assert_allclose(r, ext + phi, rtol=1e-6)
    # a traced shaping index under vmap
    both = jax.vmap(lambda i: cd.shaped_reward(jnp.asarray(ext), jnp.asarray(phi),
                                               jnp.asarray(prev(phi)), gamma, True, i))(
        jnp.array([0, 1]))
    np.testing.assert_allclose(both[1], ext + phi, rtol=1e-6)
    np.testing.assert_allclose(both[0], ext + gamma * phi - prev(phi), rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="unknown shaping"):
        cd.shaping_index("lookahead")


def test_marginal_is_the_leading_block_of_the_mixture_moments():
    """A full-state MDN's goal-space moments are its marginal's (mdn_target='state')."""
    rng = np.random.default_rng(6)
    k, d, gd = 3, 7, 2
    tril = np.tril(rng.normal(size=(5, k, d, d))).astype(np.float32)
    tril[..., np.arange(d), np.arange(d)] = np.abs(tril[..., np.arange(d), np.arange(d)]) + 0.1
    params = cd.MixtureParams(jnp.asarray(rng.normal(size=(5, k)), jnp.float32),
                              jnp.asarray(rng.normal(size=(5, k, d)), jnp.float32),
                              jnp.asarray(tril))
    mean, cov = cd.predictive_moments(params)
    m_mean, m_cov = cd.predictive_moments(cd.marginal(params, gd))
    np.testing.assert_allclose(m_mean, mean[..., :gd], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(m_cov, cov[..., :gd, :gd], rtol=1e-5, atol=1e-5)
    # draws of the full mixture, cut to the leading dims, have the marginal's covariance
    draws = np.asarray(cd.mixture_sample(jax.random.PRNGKey(0), params, 40000)[..., :gd])
    sample_cov = np.einsum("nbi,nbj->bij", draws - draws.mean(0), draws - draws.mean(0)) / 40000
    np.testing.assert_allclose(sample_cov, m_cov, rtol=0.06, atol=0.06)


def test_beta_schedule():
    steps = jnp.array([0, 50, 100, 200])
    const = cd.beta_schedule(steps, 0.5, 100)
    np.testing.assert_allclose(const, [0.5] * 4)
    lin = cd.beta_schedule(steps, 0.5, 100, "linear")
    np.testing.assert_allclose(lin, [0.0, 0.25, 0.5, 0.5])
    np.testing.assert_allclose(cd.beta_schedule(steps, 0.5, 0, "linear"), [0.5] * 4)
    # everything traced, kind as an index, under jit+vmap
    f = jax.jit(jax.vmap(cd.beta_schedule, in_axes=(None, 0, 0, 0)))
    out = f(jnp.int32(25), jnp.array([1.0, 1.0]), jnp.array([100, 100]), jnp.array([0, 1]))
    np.testing.assert_allclose(out, [1.0, 0.25])
    with pytest.raises(ValueError, match="linear"):
        cd.beta_schedule(0, 1.0, 10, "cosine")


# ------------------------------------------------------------------------ MDN training


def _bimodal_data(key: jax.Array, n: int) -> tuple[jax.Array, jax.Array]:
    """Displacement = +v(x) or -v(x) w.p. 1/2, plus N(0, 0.25^2 I) noise; v depends on x."""
    kx, ks, kn = jax.random.split(key, 3)
    x = jax.random.uniform(kx, (n, 3), minval=-1.0, maxval=1.0)
    v = jnp.stack([1.5 + x[:, 0], 0.5 * x[:, 1] + 0.5], -1)
    sign = jnp.where(jax.random.bernoulli(ks, 0.5, (n, 1)), 1.0, -1.0)
    y = sign * v + 0.25 * jax.random.normal(kn, (n, 2))
    return x, y


def _true_cov(x: jax.Array) -> np.ndarray:
    v = np.stack([1.5 + x[:, 0], 0.5 * x[:, 1] + 0.5], -1)
    return v[:, :, None] * v[:, None, :] + 0.0625 * np.eye(2)


def test_mdn_fit_bimodal():
    mdn = cd.MDN(num_components=2, out_dim=2, hidden=(64, 64))
    x, y = _bimodal_data(jax.random.PRNGKey(20), 2048)
    xt = jnp.array([[0.5, 0.5, 0.0], [-0.5, -0.5, 0.3], [0.0, 0.8, -0.7]])

    @functools.partial(jax.jit, compiler_options=OPTIMISED)  # 600 steps: optimise them
    def train(state):
        def body(s, _):
            return cd.mdn_update(mdn, s, x, y, jnp.float32(3e-3))

        state, nlls = jax.lax.scan(body, state, None, length=600)
        return state, nlls, cd.predictive_moments(mdn.apply(state.params, xt))

    state, nlls, (mean, cov) = train(cd.init_mdn(jax.random.PRNGKey(21), mdn, 3))
    nll0, nll1 = float(nlls[0]), float(nlls[-1])  # losses before the first / last step
    assert int(state.step) == 600
    # The truth's conditional entropy is at most log(2) + log(2 pi e 0.25^2) ~ 0.76 nats
    # (less where the modes overlap); the initial NLL is ~5.
    assert nll1 < nll0 - 2.5, (nll0, nll1)
    true = _true_cov(np.asarray(xt))
    rel = np.linalg.norm(np.asarray(cov) - true, axis=(1, 2)) / np.linalg.norm(true, axis=(1, 2))
    assert np.all(rel < 0.2), rel  # ~0.03-0.11 at this seed; untrained ~1
    # a unimodal fit would still be centred, but only a two-mode one gets both the
    # centre (~0) and the between-mode covariance v v^T right
    assert np.all(np.abs(np.asarray(mean)) < 0.3)


def test_mdn_update_vmaps_over_learning_rates():
    mdn = cd.MDN(num_components=2, out_dim=2, hidden=(16,))
    x, y = _bimodal_data(jax.random.PRNGKey(30), 128)
    state = cd.init_mdn(jax.random.PRNGKey(31), mdn, 3)
    lrs = jnp.array([0.0, 1e-3, 1e-2])

    @jax.jit
    def two_steps(state, lrs):
        # step 1: one shared state, a population of learning rates
        new, nll = jax.vmap(lambda lr: cd.mdn_update(mdn, state, x, y, lr))(lrs)
        # step 2: a population of states and learning rates
        new2, _ = jax.vmap(lambda s, lr: cd.mdn_update(mdn, s, x, y, lr))(new, lrs)
        return new, nll, new2

    new, nll, new2 = two_steps(state, lrs)
    assert nll.shape == (3,)
    np.testing.assert_allclose(nll, nll[0])  # same loss before the step
    leaves0 = jax.tree_util.tree_leaves(state.params)
    leaves = jax.tree_util.tree_leaves(new.params)
    for p0, p in zip(leaves0, leaves, strict=True):
        assert p.shape == (3,) + p0.shape
        # lr = 0 leaves params unchanged; the step is -lr * (a direction independent of lr)
        np.testing.assert_array_equal(p[0], p0)
        np.testing.assert_allclose(p[2] - p0, 10.0 * (p[1] - p0), rtol=1e-2, atol=1e-6)
        # Adam's first step moves each entry by ~lr (|m_hat / sqrt(v_hat)| ~ 1)
        assert float(jnp.abs(p[2] - p0).max()) == pytest.approx(1e-2, rel=1e-2)
    np.testing.assert_array_equal(new2.step, [2, 2, 2])
    for p0, p in zip(leaves0, jax.tree_util.tree_leaves(new2.params), strict=True):
        np.testing.assert_array_equal(p[0], p0)
        assert float(jnp.abs(p[2] - p0).max()) > 1.5e-2
