"""HRAC's adjacency constraint (Zhang et al. 2020; SPEC section 3).

Pipeline: positions are binned into 1-unit grid cells; cells visited within ``k`` steps of
each other in one trajectory are marked adjacent (a dense boolean matrix over the grid);
an embedding ``psi`` is trained contrastively so that adjacent cells lie within 1.0 and
non-adjacent ones beyond 1.2; the manager actor then pays
``coef * mean(max(||psi(s) - psi(s + g)|| - margin, 0))`` for subgoals judged non-adjacent.

Decision: the adjacency space is the x, y plane (the first two goal dims) for every task,
AntFall included (its z is a function of where the ant stands, so the xy grid captures
reachability; a third axis would multiply the grid without new information).

Everything is pure and vmap-able; the grid is static (closed over at trace time).
"""

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct

from s3jax.networks import MLP

Params = Any
ApplyFn = Callable[[Params, jax.Array], jax.Array]

_ADAM = optax.scale_by_adam()


@dataclasses.dataclass(frozen=True)
class AdjacencyGrid:
    """A dense grid of ``cell``-sized squares over the box ``[low, high)`` in the x, y plane.

    Cell ``(ix, iy)`` covers ``low + [ix, ix + 1) * cell`` by ``low + [iy, iy + 1) * cell``
    and has flat index ``ix * ny + iy``. Positions outside the box go to the nearest border
    cell, so every position has a cell.
    """

    low: tuple[float, float]
    high: tuple[float, float]
    cell: float = 1.0

    @property
    def shape(self) -> tuple[int, int]:
        """``(nx, ny)``: cells along x and y (at least one each)."""
        return tuple(
            max(1, math.ceil(round((h - lo) / self.cell, 6)))
            for lo, h in zip(self.low, self.high, strict=True)
        )

    @property
    def num_cells(self) -> int:
        """Total number of cells ``nx * ny``."""
        nx, ny = self.shape
        return nx * ny

    def cell_index(self, positions: jax.Array) -> jax.Array:
        """Flat int32 cell index of ``positions[..., :2]`` (floor onto the grid, clipped into it)."""
        nx, ny = self.shape
        ij = jnp.floor((positions[..., :2] - jnp.asarray(self.low)) / self.cell).astype(jnp.int32)
        ix = jnp.clip(ij[..., 0], 0, nx - 1)
        iy = jnp.clip(ij[..., 1], 0, ny - 1)
        return ix * ny + iy

    def cell_center(self, index: jax.Array) -> jax.Array:
        """Centre ``[..., 2]`` of the cells with flat ``index``."""
        _, ny = self.shape
        ij = jnp.stack([index // ny, index % ny], axis=-1).astype(jnp.float32)
        return jnp.asarray(self.low, jnp.float32) + (ij + 0.5) * self.cell


class Embedding(nn.Module):
    """HRAC's adjacency network ``psi``: ``xy -> 128 -> 128 -> 128 -> 32``, ReLU, linear output."""

    hidden: tuple[int, ...] = (128, 128, 128)
    out_dim: int = 32

    @nn.compact
    def __call__(self, xy: jax.Array) -> jax.Array:
        return MLP(self.hidden, self.out_dim)(xy)


class AdjacencyState(struct.PyTreeNode):
    """Adjacency knowledge of one agent.

    Attributes:
      matrix: ``[n, n]`` bool, symmetric; ``matrix[i, j]`` iff cells i and j were seen within
        ``k`` steps of each other (``matrix[i, i]`` for every visited cell).
      visited: ``[n]`` bool, cells seen at least once.
      params: :class:`Embedding` parameters.
      opt_state: Adam state of the embedding.

    When to retrain (SPEC: every 50k collected states) is decided by the training loop
    from its step counters, so it stays a real branch inside a vmapped population.
    """

    matrix: jax.Array
    visited: jax.Array
    params: Params
    opt_state: optax.OptState


def init_adjacency(key: jax.Array, grid: AdjacencyGrid) -> AdjacencyState:
    """Empty matrix, nothing visited, fresh embedding (PyTorch-default init) and Adam state."""
    n = grid.num_cells
    params = Embedding().init(key, jnp.zeros((2,)))
    return AdjacencyState(
        matrix=jnp.zeros((n, n), bool),
        visited=jnp.zeros((n,), bool),
        params=params,
        opt_state=_ADAM.init(params),
    )


def update_adjacency(
    matrix: jax.Array, visited: jax.Array, trajectory_cells: jax.Array, k: int = 10
) -> tuple[jax.Array, jax.Array]:
    """Mark ``(c_t, c_{t+d})`` and ``(c_{t+d}, c_t)`` for ``0 <= d <= k`` within each trajectory.

    ``trajectory_cells`` is ``[E, T]`` int32 (E trajectories of T consecutive states); pairs
    never span two rows. One scatter over all ``(k + 1)`` offsets; the loop over ``d`` is
    static.
    """
    horizon = trajectory_cells.shape[1]
    firsts, seconds = [], []
    for d in range(min(k, horizon - 1) + 1):
        firsts.append(trajectory_cells[:, : horizon - d].ravel())
        seconds.append(trajectory_cells[:, d:].ravel())
    a = jnp.concatenate(firsts + seconds)
    b = jnp.concatenate(seconds + firsts)
    matrix = matrix.at[a, b].set(True)
    visited = visited.at[trajectory_cells.ravel()].set(True)
    return matrix, visited


def _distance(a: jax.Array, b: jax.Array) -> jax.Array:
    """Euclidean distance over the last axis with a finite (zero) gradient at ``a == b``.

    A NaN stays NaN (``0 * sq``, not ``0``), so a diverged embedding shows in the
    contrastive loss instead of reading as every pair at distance 0.
    """
    sq = jnp.sum((a - b) ** 2, axis=-1)
    positive = sq > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, sq, 1.0)), 0.0 * sq)


def contrastive_loss(
    params: Params,
    apply: ApplyFn,
    xi: jax.Array,
    xj: jax.Array,
    label: jax.Array,
    margin_pos: float = 1.0,
    margin_neg: float = 1.2,
) -> jax.Array:
    """``mean(label * max(d - margin_pos, 0) + (1 - label) * max(margin_neg - d, 0))``.

    ``d = ||psi(xi) - psi(xj)||`` with ``psi = apply(params, .)``; ``label`` is 1.0 for
    adjacent pairs. The gap between the margins leaves slack between the two classes.
    """
    d = _distance(apply(params, xi), apply(params, xj))
    per_pair = label * jnp.maximum(d - margin_pos, 0.0) + (1.0 - label) * jnp.maximum(
        margin_neg - d, 0.0
    )
    return per_pair.mean()


def sample_pairs(
    key: jax.Array, grid: AdjacencyGrid, matrix: jax.Array, visited: jax.Array, batch: int
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Training pairs ``(xi, xj, label)``: cell centres ``[batch, 2]`` twice, labels ``[batch]``.

    ``i`` is uniform over visited cells; ``j`` is, with probability 1/2, uniform among the
    cells adjacent to ``i`` (positives, which keeps the classes balanced although the
    matrix is sparse), else uniform over visited cells; ``label = matrix[i, j]``.
    """
    k_i, k_pos, k_any, k_mix = jax.random.split(key, 4)
    visited_logits = jnp.where(visited, 0.0, -jnp.inf)
    i = jax.random.categorical(k_i, visited_logits, shape=(batch,))
    j_pos = jax.random.categorical(k_pos, jnp.where(matrix[i], 0.0, -jnp.inf), axis=-1)
    j_any = jax.random.categorical(k_any, visited_logits, shape=(batch,))
    j = jnp.where(jax.random.bernoulli(k_mix, 0.5, (batch,)), j_pos, j_any)
    label = matrix[i, j].astype(jnp.float32)
    return grid.cell_center(i), grid.cell_center(j), label


def train_embedding(
    state: AdjacencyState,
    grid: AdjacencyGrid,
    key: jax.Array,
    num_steps: int,
    batch: int = 64,
    lr: float | jax.Array = 2e-4,
) -> tuple[AdjacencyState, jax.Array]:
    """``num_steps`` Adam steps (traced ``lr``) on :func:`contrastive_loss`, in one ``lax.scan``.

    Pairs are drawn from the current matrix by :func:`sample_pairs`. Returns the new state
    and the mean loss over the steps.
    """
    apply = Embedding().apply

    def step(carry: tuple[Params, optax.OptState], k: jax.Array):
        params, opt_state = carry
        xi, xj, label = sample_pairs(k, grid, state.matrix, state.visited, batch)
        loss, grads = jax.value_and_grad(contrastive_loss)(params, apply, xi, xj, label)
        direction, opt_state = _ADAM.update(grads, opt_state)
        params = optax.apply_updates(params, jax.tree.map(lambda u: -lr * u, direction))
        return (params, opt_state), loss

    (params, opt_state), losses = jax.lax.scan(
        step, (state.params, state.opt_state), jax.random.split(key, num_steps)
    )
    return state.replace(params=params, opt_state=opt_state), losses.mean()


def adjacency_penalty(
    params: Params,
    apply: ApplyFn,
    state_xy: jax.Array,
    subgoal_xy: jax.Array,
    coef: float | jax.Array = 20.0,
    margin: float | jax.Array = 1.1,
) -> jax.Array:
    """``coef * mean(max(||psi(s) - psi(s + g)|| - margin, 0))`` over the batch.

    ``subgoal_xy`` is the relative subgoal (absolute units); differentiable in it, which is
    how the manager actor is pushed towards adjacent subgoals (TD3's ``penalty_fn``).

    Exactly 0, with an exactly 0 gradient, where ``coef == 0`` (HIRO), whatever the
    embedding is: HIRO trains an embedding it never uses, and an inf or NaN there must not
    reach its manager actor (as :func:`s3jax.coarse_dynamics.potential` for beta = 0).
    The value is selected out, and the subgoal enters the embedding behind a select as
    well, since a zero cotangent times a NaN Jacobian is NaN.
    """
    on = jnp.asarray(coef) > 0
    subgoal_in = jnp.where(on, subgoal_xy, jax.lax.stop_gradient(subgoal_xy))
    d = _distance(apply(params, state_xy), apply(params, state_xy + subgoal_in))
    return jnp.where(on, coef * jnp.maximum(d - margin, 0.0).mean(), 0.0)
