"""TD3 (Fujimoto et al. 2018) for both hierarchy levels, as pure functions.

Structure (sizes, action scale) lives in the static :class:`TD3Networks`; every number a
sweep may vary lives in the traced :class:`TD3Hyper`, so ``jax.vmap(td3_update)`` trains a
population with per-member hyperparameters. Defaults follow SPEC section 3 (HRAC's
settings).

Conventions:
  * actions are in absolute units (torques for the worker, subgoal offsets for the
    manager); the actor's tanh output is multiplied by ``action_scale``;
  * ``terminal`` = 1 stops bootstrapping: ``y = r + discount * (1 - terminal) * min(Q1', Q2')``;
  * the critic loss is HRAC/HIRO-PyTorch's ``smooth_l1(Q1, y) + smooth_l1(Q2, y)`` (Huber,
    delta 1, each averaged over the batch, summed over the two critics);
  * critic weight decay is PyTorch-Adam style: ``wd * param`` is added to the gradient
    before the Adam moments (not AdamW's decoupled decay);
  * the actor is updated with the freshly updated critic, as in the reference TD3.
"""

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import struct

from s3jax.networks import Actor, TwinCritic

Params = Any
PenaltyFn = Callable[[jax.Array, jax.Array], jax.Array]

_ADAM = optax.scale_by_adam()  # PyTorch defaults: b1 0.9, b2 0.999, eps 1e-8 (outside sqrt)


class TD3Hyper(struct.PyTreeNode):
    """Traced TD3 hyperparameters (jnp float32 scalars, or ``[P]`` arrays under vmap).

    ``policy_noise``, ``noise_clip`` and ``exploration_noise`` are in absolute action units.
    ``exploration_noise`` is not used by the update; it is carried here so one pytree holds
    everything a population member may vary (the collector passes it to :func:`explore`).
    """

    actor_lr: jax.Array
    critic_lr: jax.Array
    critic_weight_decay: jax.Array
    tau: jax.Array
    discount: jax.Array
    policy_noise: jax.Array
    noise_clip: jax.Array
    exploration_noise: jax.Array

    @classmethod
    def default(cls, discount: float = 0.99, **overrides: float) -> "TD3Hyper":
        """SPEC section 3 values (discount 0.99 manager, 0.95 worker); ``overrides`` by name."""
        values = dict(
            actor_lr=1e-4,
            critic_lr=1e-3,
            critic_weight_decay=1e-4,
            tau=0.005,
            discount=discount,
            policy_noise=0.2,
            noise_clip=0.5,
            exploration_noise=1.0,
        )
        values.update(overrides)
        return cls(**{k: jnp.float32(v) for k, v in values.items()})


class TD3State(struct.PyTreeNode):
    """Online and target parameters, Adam states and the update counter."""

    actor_params: Params
    critic_params: Params
    target_actor_params: Params
    target_critic_params: Params
    actor_opt_state: optax.OptState
    critic_opt_state: optax.OptState
    step: jax.Array


class TD3Batch(NamedTuple):
    """Transitions with a leading batch axis; ``terminal`` is 1.0 where bootstrapping stops."""

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    next_obs: jax.Array
    terminal: jax.Array


@dataclasses.dataclass(frozen=True)
class TD3Networks:
    """Static structure of one TD3 agent (hashable: safe to close over or mark static).

    Attributes:
      obs_size: observation length.
      action_size: action length.
      action_scale: per-dimension bound, actions live in ``[-scale, scale]`` (worker
        ``(30.0,) * 8``; manager ``(10.0, 10.0)`` or ``(10.0, 10.0, 0.5)``).
      hidden: hidden layer sizes of actor and both critics.
    """

    obs_size: int
    action_size: int
    action_scale: tuple[float, ...]
    hidden: tuple[int, ...] = (300, 300)

    def __post_init__(self) -> None:
        if len(self.action_scale) != self.action_size:
            raise ValueError(
                f"action_scale has {len(self.action_scale)} entries, expected {self.action_size}"
            )

    @property
    def actor(self) -> Actor:
        """The flax actor module (output in ``[-1, 1]``)."""
        return Actor(self.action_size, self.hidden)

    @property
    def critic(self) -> TwinCritic:
        """The flax twin-critic module."""
        return TwinCritic(self.hidden)

    @property
    def scale(self) -> jax.Array:
        """``action_scale`` as a float32 array ``[action_size]``."""
        return jnp.asarray(self.action_scale, jnp.float32)

    def init(self, key: jax.Array) -> TD3State:
        """Fresh online parameters, targets equal to them, zeroed Adam states, step 0."""
        actor_key, critic_key = jax.random.split(key)
        obs = jnp.zeros((self.obs_size,))
        actor_params = self.actor.init(actor_key, obs)
        critic_params = self.critic.init(critic_key, obs, jnp.zeros((self.action_size,)))
        return TD3State(
            actor_params=actor_params,
            critic_params=critic_params,
            target_actor_params=actor_params,
            target_critic_params=critic_params,
            actor_opt_state=_ADAM.init(actor_params),
            critic_opt_state=_ADAM.init(critic_params),
            step=jnp.int32(0),
        )

    def act(self, actor_params: Params, obs: jax.Array) -> jax.Array:
        """Deterministic action in absolute units, ``tanh(actor(obs)) * action_scale``."""
        return self.actor.apply(actor_params, obs) * self.scale

    def q(
        self, critic_params: Params, obs: jax.Array, action: jax.Array
    ) -> tuple[jax.Array, jax.Array]:
        """``(q1, q2)`` for absolute-unit ``action``."""
        return self.critic.apply(critic_params, obs, action)


def explore(
    key: jax.Array, action: jax.Array, sigma: jax.Array, action_scale: tuple[float, ...] | jax.Array
) -> jax.Array:
    """Gaussian exploration in absolute units: ``clip(action + sigma * N(0, 1), -scale, scale)``."""
    scale = jnp.asarray(action_scale, jnp.float32)
    noisy = action + sigma * jax.random.normal(key, action.shape, action.dtype)
    return jnp.clip(noisy, -scale, scale)


def target_action(
    nets: TD3Networks,
    target_actor_params: Params,
    next_obs: jax.Array,
    key: jax.Array,
    hp: TD3Hyper,
) -> jax.Array:
    """Smoothed target action: target policy plus clipped Gaussian noise, clipped to bounds."""
    action = nets.act(target_actor_params, next_obs)
    noise = hp.policy_noise * jax.random.normal(key, action.shape, action.dtype)
    noise = jnp.clip(noise, -hp.noise_clip, hp.noise_clip)
    return jnp.clip(action + noise, -nets.scale, nets.scale)


def td3_target(
    nets: TD3Networks, state: TD3State, batch: TD3Batch, key: jax.Array, hp: TD3Hyper
) -> jax.Array:
    """Clipped double-Q target ``r + discount * (1 - terminal) * min(Q1', Q2')`` (no gradient)."""
    next_action = target_action(nets, state.target_actor_params, batch.next_obs, key, hp)
    q1, q2 = nets.q(state.target_critic_params, batch.next_obs, next_action)
    y = batch.reward + hp.discount * (1.0 - batch.terminal) * jnp.minimum(q1, q2)
    return jax.lax.stop_gradient(y)


def critic_loss(
    critic_params: Params, nets: TD3Networks, batch: TD3Batch, y: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """``mean Huber(Q1 - y) + mean Huber(Q2 - y)`` (delta 1); also returns ``mean Q1``."""
    q1, q2 = nets.q(critic_params, batch.obs, batch.action)
    loss = optax.huber_loss(q1, y, delta=1.0).mean() + optax.huber_loss(q2, y, delta=1.0).mean()
    return loss, q1.mean()


def actor_loss(
    actor_params: Params,
    nets: TD3Networks,
    critic_params: Params,
    obs: jax.Array,
    penalty_fn: PenaltyFn | None = None,
) -> jax.Array:
    """``-mean Q1(s, pi(s)) + penalty_fn(s, pi(s))``.

    ``penalty_fn(obs, action)`` returns a scalar and must be differentiable in ``action``
    (absolute units); HRAC's adjacency constraint enters the manager actor this way.
    """
    action = nets.act(actor_params, obs)
    q1, _ = nets.q(critic_params, obs, action)
    loss = -q1.mean()
    if penalty_fn is not None:
        loss = loss + penalty_fn(obs, action)
    return loss


def _adam_step(
    params: Params, grads: Params, opt_state: optax.OptState, lr: jax.Array
) -> tuple[Params, optax.OptState]:
    """One Adam step with a traced learning rate: ``params - lr * adam_direction(grads)``."""
    direction, opt_state = _ADAM.update(grads, opt_state)
    return optax.apply_updates(params, jax.tree.map(lambda u: -lr * u, direction)), opt_state


def _soft_update(target: Params, online: Params, tau: jax.Array) -> Params:
    """Polyak average ``tau * online + (1 - tau) * target``."""
    return jax.tree.map(lambda t, o: tau * o + (1.0 - tau) * t, target, online)


def td3_update(
    nets: TD3Networks,
    state: TD3State,
    batch: TD3Batch,
    key: jax.Array,
    hp: TD3Hyper,
    update_actor: jax.Array | bool,
    penalty_fn: PenaltyFn | None = None,
) -> tuple[TD3State, dict[str, jax.Array]]:
    """One TD3 iteration: a critic step, then (if ``update_actor``) an actor step and soft targets.

    ``update_actor`` may be traced (e.g. ``state.step % 2 == 0`` for HIRO's delay); it
    then selects through ``lax.cond`` so the update vmaps. A Python bool (HRAC's ``True``)
    traces only its branch: XLA does not fold a predicate like ``i % 1 == 0``, and on a GPU
    each conditional left in a scan step waits for its predicate on the host. ``key`` drives the
    target policy noise. Metrics (scalars): ``critic_loss``, ``actor_loss`` (before the step;
    reported whether or not the actor moved), ``q_mean`` (mean online Q1 on the batch) and
    ``target_mean`` (mean y).
    """
    y = td3_target(nets, state, batch, key, hp)
    (c_loss, q_mean), c_grads = jax.value_and_grad(critic_loss, has_aux=True)(
        state.critic_params, nets, batch, y
    )
    c_grads = jax.tree.map(
        lambda g, p: g + hp.critic_weight_decay * p, c_grads, state.critic_params
    )
    critic_params, critic_opt_state = _adam_step(
        state.critic_params, c_grads, state.critic_opt_state, hp.critic_lr
    )

    def loss_fn(actor_params: Params) -> jax.Array:
        return actor_loss(actor_params, nets, critic_params, batch.obs, penalty_fn)

    def with_actor(_: None) -> tuple[Params, optax.OptState, Params, Params, jax.Array]:
        a_loss, a_grads = jax.value_and_grad(loss_fn)(state.actor_params)
        actor_params, actor_opt_state = _adam_step(
            state.actor_params, a_grads, state.actor_opt_state, hp.actor_lr
        )
        return (
            actor_params,
            actor_opt_state,
            _soft_update(state.target_actor_params, actor_params, hp.tau),
            _soft_update(state.target_critic_params, critic_params, hp.tau),
            a_loss,
        )

    def without_actor(_: None) -> tuple[Params, optax.OptState, Params, Params, jax.Array]:
        return (
            state.actor_params,
            state.actor_opt_state,
            state.target_actor_params,
            state.target_critic_params,
            loss_fn(state.actor_params),
        )

    if isinstance(update_actor, bool):  # static: trace one branch, no conditional at all
        actor_step = with_actor(None) if update_actor else without_actor(None)
    else:
        actor_step = jax.lax.cond(jnp.asarray(update_actor, bool), with_actor, without_actor, None)
    actor_params, actor_opt_state, target_actor, target_critic, a_loss = actor_step
    new_state = TD3State(
        actor_params=actor_params,
        critic_params=critic_params,
        target_actor_params=target_actor,
        target_critic_params=target_critic,
        actor_opt_state=actor_opt_state,
        critic_opt_state=critic_opt_state,
        step=state.step + 1,
    )
    metrics = {
        "critic_loss": c_loss,
        "actor_loss": a_loss,
        "q_mean": q_mean,
        "target_mean": y.mean(),
    }
    return new_state, metrics
