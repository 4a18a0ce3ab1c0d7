"""Spread the population axis over all local devices with ``jax.sharding``.

Every array with a leading member axis is placed with ``NamedSharding(mesh,
P("member"))`` on a 1-D mesh of the local devices; jit then runs each device's share
of the population, and the same code runs unchanged on one device. Multi-host: call
``jax.distributed.initialize()`` first and build the mesh over ``jax.devices()``
(see README); each host then feeds its addressable shard.
"""

from __future__ import annotations

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec


def population_mesh(devices=None) -> Mesh:
    devices = jax.local_devices() if devices is None else devices
    return Mesh(np.asarray(devices), ("member",))


def population_sharding(members: int, mesh: Mesh | None = None) -> jax.sharding.Sharding:
    """Where a population of ``members`` lives: its member axis split over the mesh, or,
    with fewer members than devices or a count the devices do not divide, the first
    device whole (a clear, correct fallback)."""
    mesh = mesh or population_mesh()
    n = mesh.devices.size
    if n == 1 or members % n:
        return jax.sharding.SingleDeviceSharding(mesh.devices.flat[0])
    return NamedSharding(mesh, PartitionSpec("member"))


def _members(tree) -> int:
    leaves = jax.tree.leaves(tree)
    return leaves[0].shape[0] if leaves else 0


def shard_population(tree, mesh: Mesh | None = None):
    """Place every leaf of ``tree`` (leading member axis) by :func:`population_sharding`."""
    return jax.device_put(tree, population_sharding(_members(tree), mesh))


def abstract_population(tree, mesh: Mesh | None = None):
    """``tree``'s shapes and dtypes (e.g. from ``jax.eval_shape``) as
    ``jax.ShapeDtypeStruct`` leaves placed as :func:`shard_population` would place
    them: a target to restore a checkpoint into without first allocating the state."""
    sharding = population_sharding(_members(tree), mesh)
    return jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=sharding), tree)
