"""The HIRO/HRAC two-level plumbing shared by HIRO, HRAC and S3 (SPEC 3).

Every c environment steps the manager emits a *relative* subgoal g_t (a desired
displacement of the first ``goal_dims`` state entries, bounded by ``subgoal_scale``
through tanh scaling). Between manager steps the subgoal is re-expressed relative to the
current state by HIRO's goal transition h, so the absolute target s_t + g_t stays fixed.
The worker sees the state with x, y zeroed plus the subgoal and is rewarded with the
negative distance to the target. Manager transitions stored in replay are relabelled
with HIRO's off-policy correction so they stay consistent with the current worker.

All functions are pure JAX and jit/vmap-able; leading batch axes are free unless stated.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

Array = jax.Array

HIRO_SUBGOAL_SCALE: tuple[float, ...] = (10.0, 10.0, 0.5) + (1.0,) * 4 + (0.5, 0.3) * 4
"""HIRO's 15-d subgoal bounds (x, y, z, quaternion, 8 joints; SPEC 3 option)."""


def subgoal_scale(goal_dims: int) -> Array:
    """Default relative subgoal half-ranges: (10, 10), (10, 10, 0.5), or HIRO's 15-d bounds.

    Raises:
        ValueError: for any other ``goal_dims``.
    """
    if goal_dims not in (2, 3, 15):
        raise ValueError(f"no default subgoal bounds for goal_dims={goal_dims}; use 2, 3 or 15")
    return jnp.asarray(HIRO_SUBGOAL_SCALE[:goal_dims], jnp.float32)


def subgoal_transition(state: Array, subgoal: Array, next_state: Array) -> Array:
    """HIRO's goal transition h(s, g, s') = s + g - s' over the goal dims.

    Keeps the absolute target fixed: s + g == s' + h(s, g, s').

    Args:
        state, subgoal, next_state: ``[..., goal_dims]``.
    Returns:
        ``[..., goal_dims]``, the subgoal relative to ``next_state``.
    """
    return state + subgoal - next_state


def worker_observation(obs: Array, subgoal: Array) -> Array:
    """Worker input: the state with x, y (``obs[..., 0:2]``) zeroed, then the relative subgoal.

    Zeroing the absolute position makes the worker translation-invariant (HRAC/HIRO).

    Args:
        obs: ``[..., obs_dim]``; subgoal: ``[..., goal_dims]``.
    Returns:
        ``[..., obs_dim + goal_dims]``.
    """
    return jnp.concatenate([obs.at[..., 0:2].set(0.0), subgoal], axis=-1)


def worker_reward(state: Array, subgoal: Array, next_state: Array) -> Array:
    """Worker reward -||s + g - s'||_2 (goal-dim arrays ``[..., goal_dims]`` -> ``[...]``)."""
    miss = subgoal_transition(state, subgoal, next_state)
    return -jnp.sqrt(jnp.sum(miss**2, axis=-1))


def manager_observation(obs: Array, goal: Array) -> Array:
    """Manager input: the full state concatenated with the task goal, ``[..., obs_dim+gd]``."""
    return jnp.concatenate([obs, goal], axis=-1)


def correction_candidates(
    key: Array,
    obs_seq: Array,
    final_obs: Array,
    subgoal: Array,
    subgoal_scale: Array,
    goal_dims: int,
    num_samples: int = 10,
) -> Array:
    """HIRO's relabelling candidates ``[B, num_samples + 2, goal_dims]`` (SPEC 3).

    Candidate 0 is the stored subgoal, candidate 1 the achieved displacement
    s_{t+c} - s_t, the rest draws from N(s_{t+c} - s_t, (0.5 * scale)^2); all are clipped
    to [-scale, scale].
    """
    start = obs_seq[:, 0, :goal_dims]
    achieved = final_obs[..., :goal_dims] - start  # [B, gd]
    noise = jax.random.normal(key, (subgoal.shape[0], num_samples, goal_dims), subgoal.dtype)
    sampled = achieved[:, None, :] + 0.5 * subgoal_scale * noise
    cands = jnp.concatenate([subgoal[:, None, :], achieved[:, None, :], sampled], axis=1)
    return jnp.clip(cands, -subgoal_scale, subgoal_scale)


def correction_scores(
    worker_policy: Callable[[Array], Array],
    obs_seq: Array,
    action_seq: Array,
    candidates: Array,
    goal_dims: int,
) -> Array:
    """Log-likelihood proxy of each candidate: -0.5 sum_i ||pi_lo(s_i, g~_i) - a_i||^2.

    The candidate is rolled by h along the stored states: g~_0 = candidate and
    g~_{i+1} = h(s_i, g~_i, s_{i+1}), which telescopes to g~_i = candidate + s_0 - s_i
    (goal dims), so all c relabelled subgoals come out in closed form.

    Args:
        worker_policy: deterministic worker actor, ``[..., obs_dim + gd] -> [..., act_dim]``.
        obs_seq: ``[B, c, obs_dim]`` states s_0..s_{c-1} of the macro step.
        action_seq: ``[B, c, act_dim]`` the actions a_0..a_{c-1} actually taken.
        candidates: ``[B, M, gd]``.
    Returns:
        ``[B, M]``.
    """
    pos = obs_seq[..., :goal_dims]  # [B, c, gd]
    rolled = candidates[:, :, None, :] + (pos[:, None, :1, :] - pos[:, None, :, :])  # [B,M,c,gd]
    obs = jnp.broadcast_to(
        obs_seq[:, None], (obs_seq.shape[0], candidates.shape[1]) + obs_seq.shape[1:]
    )
    actions = worker_policy(worker_observation(obs, rolled))  # [B, M, c, act_dim]
    diff = actions - action_seq[:, None]
    return -0.5 * jnp.sum(diff**2, axis=(-2, -1))


def off_policy_correction(
    key: Array,
    worker_policy: Callable[[Array], Array],
    obs_seq: Array,
    action_seq: Array,
    final_obs: Array,
    subgoal: Array,
    subgoal_scale: Array,
    goal_dims: int,
    num_samples: int = 10,
) -> Array:
    """HIRO's off-policy correction: relabel stored subgoals for the *current* worker.

    Among :func:`correction_candidates` (the original subgoal, s_{t+c} - s_t and
    ``num_samples`` Gaussian draws around it, clipped to bounds: 12 by default) keep the
    one under which the current deterministic worker best reproduces the stored actions
    (:func:`correction_scores`). Ties go to the earlier candidate, i.e. the original.

    Args:
        key: PRNG key for the Gaussian candidates.
        worker_policy: deterministic worker actor on worker observations, absolute units.
        obs_seq: ``[B, c, obs_dim]`` states s_t..s_{t+c-1}.
        action_seq: ``[B, c, act_dim]`` actions a_t..a_{t+c-1}.
        final_obs: ``[B, obs_dim]`` s_{t+c}.
        subgoal: ``[B, gd]`` the stored (original) subgoal g_t.
        subgoal_scale: ``[gd]`` half-ranges of the subgoal box.
        goal_dims: gd.
        num_samples: number of Gaussian candidates.
    Returns:
        ``[B, gd]`` the relabelled subgoal.
    """
    cands = correction_candidates(
        key, obs_seq, final_obs, subgoal, subgoal_scale, goal_dims, num_samples
    )
    scores = correction_scores(worker_policy, obs_seq, action_seq, cands, goal_dims)
    best = jnp.argmax(scores, axis=1)
    return jnp.take_along_axis(cands, best[:, None, None], axis=1)[:, 0]


__all__ = [
    "HIRO_SUBGOAL_SCALE",
    "correction_candidates",
    "correction_scores",
    "manager_observation",
    "off_policy_correction",
    "subgoal_scale",
    "subgoal_transition",
    "worker_observation",
    "worker_reward",
]
