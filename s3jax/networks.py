"""Flax MLPs shared by both TD3 levels: a generic MLP, the actor and the twin critic
(two networks, or the same two stacked on one axis).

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


class StackedTwinCritic(nn.Module):
    """:class:`TwinCritic` with the two Q networks' parameters stacked on a leading axis 2.

    The same function, initialised the same way; but each layer of both networks is one
    batched matmul and one bias-and-ReLU fusion instead of two, so a gradient step
    launches fewer, larger kernels (a small step on a GPU is bound by its launches).
    The parameters are ``{"q": MLP params, each leaf [2, ...]}``;
    :func:`stack_twin_params` converts a :class:`TwinCritic`'s.
    """

    hidden: tuple[int, ...] = (300, 300)

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> tuple[jax.Array, jax.Array]:
        x = jnp.concatenate([obs, action], axis=-1)
        twins = nn.vmap(
            MLP, variable_axes={"params": 0}, split_rngs={"params": True},
            in_axes=None, out_axes=0, axis_size=2,
        )(self.hidden, 1, name="q")
        q = twins(x)[..., 0]
        return q[0], q[1]


def stack_twin_params(params: dict) -> dict:
    """A :class:`TwinCritic`'s parameters as the equivalent :class:`StackedTwinCritic`'s."""
    inner = params["params"]
    return {"params": {"q": jax.tree.map(lambda a, b: jnp.stack([a, b]), inner["q1"], inner["q2"])}}
