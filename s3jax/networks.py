"""Flax MLPs shared by both TD3 levels: a generic MLP, the actor and the twin critic.

Initialisation follows PyTorch's default ``nn.Linear`` (used by the HRAC and HIRO reference
code): kernel and bias are both drawn from ``uniform(-1/sqrt(fan_in), 1/sqrt(fan_in))``.
Flax's default (lecun-normal kernel, zero bias) gives different early learning dynamics,
so every ``Dense`` here uses :func:`torch_kernel_init` / :func:`torch_bias_init`.
"""

from collections.abc import Callable

import flax.linen as nn
import jax
import jax.numpy as jnp


def torch_kernel_init(key: jax.Array, shape: tuple[int, ...], dtype=jnp.float32) -> jax.Array:
    """PyTorch ``nn.Linear`` default kernel init: U(-1/sqrt(fan_in), 1/sqrt(fan_in)).

    ``shape`` is flax's ``(fan_in, fan_out)``. (PyTorch's kaiming_uniform(a=sqrt(5)) reduces
    to exactly this bound.)
    """
    bound = 1.0 / jnp.sqrt(shape[0])
    return jax.random.uniform(key, shape, dtype, -bound, bound)


def torch_bias_init(fan_in: int) -> Callable[..., jax.Array]:
    """PyTorch ``nn.Linear`` default bias init: U(-1/sqrt(fan_in), 1/sqrt(fan_in)).

    Flax's bias initialiser never sees the layer input size, so it is bound here.
    """
    bound = 1.0 / jnp.sqrt(fan_in)

    def init(key: jax.Array, shape: tuple[int, ...], dtype=jnp.float32) -> jax.Array:
        return jax.random.uniform(key, shape, dtype, -bound, bound)

    return init


class MLP(nn.Module):
    """ReLU multilayer perceptron with PyTorch-default init and an optional output activation.

    Attributes:
      hidden: sizes of the hidden layers.
      out: size of the output layer.
      final_activation: applied to the output (e.g. ``jnp.tanh``); ``None`` means linear.
    """

    hidden: tuple[int, ...]
    out: int
    final_activation: Callable[[jax.Array], jax.Array] | None = None

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        sizes = (*self.hidden, self.out)
        for layer, size in enumerate(sizes):
            dense = nn.Dense(
                size, kernel_init=torch_kernel_init, bias_init=torch_bias_init(x.shape[-1])
            )
            x = dense(x)
            if layer < len(sizes) - 1:
                x = nn.relu(x)
        return x if self.final_activation is None else self.final_activation(x)


class Actor(nn.Module):
    """Deterministic policy ``obs -> tanh(MLP(obs))`` in ``[-1, 1]^action_dim``.

    The caller multiplies by the per-dimension action scale (torques for the worker,
    subgoal half-ranges for the manager), so one module serves both levels.
    """

    action_dim: int
    hidden: tuple[int, ...] = (300, 300)

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        return MLP(self.hidden, self.action_dim, final_activation=jnp.tanh)(obs)


class TwinCritic(nn.Module):
    """Two independent Q networks ``(obs, action) -> (q1, q2)``, each of shape ``obs.shape[:-1]``.

    TD3 takes the minimum of the two for its target (clipped double Q) and trains the
    actor on ``q1`` only. The submodules are named ``q1`` and ``q2``.
    """

    hidden: tuple[int, ...] = (300, 300)

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> tuple[jax.Array, jax.Array]:
        x = jnp.concatenate([obs, action], axis=-1)
        q1 = MLP(self.hidden, 1, name="q1")(x)[..., 0]
        q2 = MLP(self.hidden, 1, name="q2")(x)[..., 0]
        return q1, q2
