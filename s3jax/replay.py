"""Device-resident FIFO ring buffer for off-policy transitions.

Brax's ``UniformSamplingQueue`` ``jnp.roll``s the whole buffer on every insert once full
(an O(capacity) copy). Here an insert is a scatter of ``B`` rows at the write index, so with
the buffer donated into the jitted step XLA updates it in place at O(B) cost.

All functions are pure and vmap-able (e.g. one buffer per population member).
"""

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct


class ReplayBuffer(struct.PyTreeNode):
    """Ring buffer state.

    Attributes:
      data: pytree of arrays, each with leading axis ``capacity``.
      insert_index: next row to write, in ``[0, capacity)``.
      size: number of filled rows, saturating at ``capacity``.
    """

    data: Any
    insert_index: jax.Array
    size: jax.Array

    @property
    def capacity(self) -> int:
        """Number of rows (static: the leading axis of every leaf of ``data``)."""
        return jax.tree.leaves(self.data)[0].shape[0]


def replay_init(example_item: Any, capacity: int) -> ReplayBuffer:
    """Empty buffer of ``capacity`` rows shaped like ``example_item`` (a pytree without batch axis)."""
    data = jax.tree.map(
        lambda x: jnp.zeros((capacity, *jnp.shape(x)), jnp.asarray(x).dtype), example_item
    )
    return ReplayBuffer(data=data, insert_index=jnp.int32(0), size=jnp.int32(0))


def replay_add(buffer: ReplayBuffer, items: Any) -> ReplayBuffer:
    """Write ``items`` (pytree with a static leading batch axis ``B``) at the write index.

    Rows ``(insert_index + arange(B)) % capacity`` are overwritten, so once full the oldest
    rows go first (FIFO). Raises ``ValueError`` at trace time if ``B > capacity`` (the
    scatter indices would collide) or if the leaves disagree on ``B``.
    """
    capacity = buffer.capacity
    batch_sizes = {x.shape[0] for x in jax.tree.leaves(items)}
    if len(batch_sizes) != 1:
        raise ValueError(f"items have inconsistent leading axes {sorted(batch_sizes)}")
    (batch,) = batch_sizes
    if batch > capacity:
        raise ValueError(f"cannot insert {batch} items into a buffer of capacity {capacity}")
    idx = (buffer.insert_index + jnp.arange(batch, dtype=jnp.int32)) % capacity
    data = jax.tree.map(
        lambda d, x: d.at[idx].set(x.astype(d.dtype), unique_indices=True), buffer.data, items
    )
    return buffer.replace(
        data=data,
        insert_index=(buffer.insert_index + batch) % capacity,
        size=jnp.minimum(buffer.size + batch, capacity).astype(jnp.int32),
    )


def replay_sample(buffer: ReplayBuffer, key: jax.Array, batch_size: int) -> Any:
    """``batch_size`` rows drawn uniformly with replacement from the filled part.

    While the buffer is empty every index is 0 (a zero row): callers mask updates until
    ``size`` reaches their warm-up threshold.
    """
    idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(buffer.size, 1))
    return jax.tree.map(lambda d: d[idx], buffer.data)
