"""Tests for s3jax.hierarchy: goal transition, worker/manager I/O, HIRO correction."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from s3jax import hierarchy as hi
from s3jax.td3 import TD3Networks

OBS, GD, ACT, C, B = 6, 2, 3, 10, 16


def test_subgoal_transition_keeps_absolute_target():
    k1, k2, k3 = jax.random.split(jax.random.PRNGKey(0), 3)
    s = jax.random.normal(k1, (5, 3)) * 5
    g = jax.random.normal(k2, (5, 3)) * 5
    s2 = jax.random.normal(k3, (5, 3)) * 5
    h = hi.subgoal_transition(s, g, s2)
    np.testing.assert_allclose(s + g, s2 + h, atol=1e-5)
    # staying put keeps the subgoal; reaching the target makes it zero
    np.testing.assert_allclose(hi.subgoal_transition(s, g, s), g, atol=1e-5)
    np.testing.assert_allclose(hi.subgoal_transition(s, g, s + g), 0.0, atol=1e-5)


def test_worker_reward():
    s = jnp.array([[1.0, 2.0], [0.0, 0.0]])
    g = jnp.array([[3.0, -1.0], [3.0, 4.0]])
    np.testing.assert_allclose(hi.worker_reward(s, g, s + g), [0.0, 0.0])
    np.testing.assert_allclose(hi.worker_reward(s, g, s), [-np.sqrt(10.0), -5.0], rtol=1e-6)
    s2 = jnp.array([[4.0, 1.0], [1.0, 1.0]])
    # s + g - s2 = (0, 0) and (2, 3)
    np.testing.assert_allclose(hi.worker_reward(s, g, s2), [0.0, -np.sqrt(13.0)], rtol=1e-6)


def test_worker_and_manager_observation():
    obs = jnp.arange(1.0, 8.0).reshape(1, 7)
    g = jnp.array([[10.0, 20.0, 30.0]])
    w = hi.worker_observation(obs, g)
    np.testing.assert_array_equal(w, [[0, 0, 3, 4, 5, 6, 7, 10, 20, 30]])
    np.testing.assert_array_equal(obs, [[1, 2, 3, 4, 5, 6, 7]])  # input untouched
    m = hi.manager_observation(obs, g[:, :2])
    np.testing.assert_array_equal(m, [[1, 2, 3, 4, 5, 6, 7, 10, 20]])


def test_subgoal_scale_and_from_action():
    np.testing.assert_array_equal(hi.subgoal_scale(2), [10.0, 10.0])
    np.testing.assert_array_equal(hi.subgoal_scale(3), [10.0, 10.0, 0.5])
    assert hi.subgoal_scale(15).shape == (15,)
    with pytest.raises(ValueError):
        hi.subgoal_scale(4)
    # the manager's actor output in [-1, 1] is scaled to these bounds (TD3Networks.act)
    manager = TD3Networks(obs_size=1, action_size=3,
                          action_scale=tuple(float(x) for x in hi.subgoal_scale(3)))
    out = jnp.array([1.0, -0.5, 0.2]) * manager.scale
    np.testing.assert_allclose(out, [10.0, -5.0, 0.1], rtol=1e-6)


# ------------------------------------------------------------------ off-policy correction


def _linear_worker(key):
    w = jax.random.normal(key, (ACT, OBS + GD))

    def policy(x):
        return x @ w.T

    policy.weight = np.asarray(w, np.float64)
    return policy


@functools.partial(jax.jit, static_argnums=1)
def _rollout(key, policy, true_subgoal):
    """States s_0..s_{c-1}: a random walk; actions from the worker chasing ``true_subgoal``."""
    k1, k2 = jax.random.split(key)
    s0 = jax.random.normal(k1, (B, 1, OBS)) * 3
    steps = jax.random.normal(k2, (B, C, OBS)) * 0.5
    obs_seq = s0 + jnp.cumsum(steps.at[:, 0].set(0.0), axis=1)
    # the worker's subgoal at step i, rolled by h: g_i = g* + s_0 - s_i
    g_roll = true_subgoal[:, None] + obs_seq[:, :1, :GD] - obs_seq[..., :GD]
    actions = policy(hi.worker_observation(obs_seq, g_roll))
    return obs_seq, actions


def test_correction_scores_match_explicit_h_roll():
    kp, kr, kg, kc = jax.random.split(jax.random.PRNGKey(1), 4)
    policy = _linear_worker(kp)
    g_true = jax.random.uniform(kg, (B, GD), minval=-8, maxval=8)
    obs_seq, actions = _rollout(kr, policy, g_true)
    cands = jax.random.uniform(kc, (B, 4, GD), minval=-10, maxval=10)
    scores_fn = jax.jit(hi.correction_scores, static_argnums=(0, 4))
    got = np.asarray(scores_fn(policy, obs_seq, actions, cands, GD))
    # reference in numpy: the literal recursion g_{i+1} = s_i + g_i - s_{i+1}, one
    # candidate at a time, worker input = (state with x, y zeroed, g_i)
    w = policy.weight
    obs_np, act_np, cand_np = (np.asarray(a, np.float64) for a in (obs_seq, actions, cands))
    ref = np.zeros((B, 4))
    for b in range(B):
        for m in range(4):
            g = cand_np[b, m]
            for i in range(C):
                s = obs_np[b, i].copy()
                s[:2] = 0.0
                a = w @ np.concatenate([s, g])
                ref[b, m] += -0.5 * np.sum((a - act_np[b, i]) ** 2)
                if i + 1 < C:
                    g = obs_np[b, i, :GD] + g - obs_np[b, i + 1, :GD]
    np.testing.assert_allclose(got, ref, rtol=1e-4, atol=1e-3)


def test_correction_recovers_true_subgoal_via_achieved_displacement():
    kp, kr, kg, ko, kc = jax.random.split(jax.random.PRNGKey(2), 5)
    policy = _linear_worker(kp)
    scale = hi.subgoal_scale(GD)
    g_true = jax.random.uniform(kg, (B, GD), minval=-8, maxval=8)
    obs_seq, actions = _rollout(kr, policy, g_true)
    # the macro step ended exactly at the worker's target, so s_{t+c} - s_t = g*
    final_obs = obs_seq[:, -1].at[:, :GD].set(obs_seq[:, 0, :GD] + g_true)
    original = jax.random.uniform(ko, (B, GD), minval=-8, maxval=8)  # a stale subgoal
    fn = jax.jit(hi.off_policy_correction, static_argnums=(1, 7, 8))
    got = fn(kc, policy, obs_seq, actions, final_obs, original, scale, GD, 10)
    np.testing.assert_allclose(got, g_true, atol=1e-5)
    # with the original subgoal being the true one, it is kept (ties favour it, and it
    # scores 0, the maximum)
    kept = fn(kc, policy, obs_seq, actions, obs_seq[:, -1] * 0 + 100.0, g_true, scale, GD, 10)
    np.testing.assert_allclose(kept, g_true, atol=1e-6)


def test_correction_candidates_in_bounds_and_argmax():
    kp, kr, kg, ko, kc, kf = jax.random.split(jax.random.PRNGKey(3), 6)
    policy = _linear_worker(kp)
    scale = jnp.array([10.0, 0.5])
    g_true = jax.random.uniform(kg, (B, GD), minval=-1, maxval=1) * scale
    obs_seq, actions = _rollout(kr, policy, g_true)
    # final state far away: s_{t+c} - s_t is out of bounds and g* is not a candidate
    final_obs = obs_seq[:, -1] + 15.0 * jax.random.normal(kf, (B, OBS))
    original = jax.random.uniform(ko, (B, GD), minval=-1, maxval=1) * scale
    cands = hi.correction_candidates(kc, obs_seq, final_obs, original, scale, GD, 10)
    assert cands.shape == (B, 12, GD)
    assert np.all(np.abs(np.asarray(cands)) <= np.asarray(scale) + 1e-6)
    np.testing.assert_allclose(cands[:, 0], original)
    achieved = np.clip(final_obs[:, :GD] - obs_seq[:, 0, :GD], -scale, scale)
    np.testing.assert_allclose(cands[:, 1], achieved, rtol=1e-6)
    assert np.any(np.abs(np.asarray(cands[:, 2:])) == np.asarray(scale))  # clipping was active
    got = hi.off_policy_correction(kc, policy, obs_seq, actions, final_obs, original, scale, GD)
    scores = hi.correction_scores(policy, obs_seq, actions, cands, GD)
    chosen = hi.correction_scores(policy, obs_seq, actions, got[:, None], GD)[:, 0]
    np.testing.assert_allclose(chosen, scores.max(1), rtol=1e-6)
    assert np.all(np.asarray(chosen) >= np.asarray(scores[:, 0]) * (1 + 1e-5) - 1e-5)
    assert np.mean(np.asarray(chosen) > np.asarray(scores[:, 0])) > 0.5  # usually relabelled
    # vmap over a population axis works
    pop = jax.vmap(
        lambda k: hi.off_policy_correction(
            k, policy, obs_seq, actions, final_obs, original, scale, GD
        )
    )(jax.random.split(kc, 3))
    assert pop.shape == (3, B, GD)
    assert np.all(np.abs(np.asarray(pop)) <= np.asarray(scale) + 1e-6)
