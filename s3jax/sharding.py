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


def shard_population(tree, mesh: Mesh | None = None):
    """Shard the leading (member) axis of every leaf over the mesh.

    With fewer members than devices, or a member count the device count does not
    divide, the population is kept on the first device (a clear, correct fallback).
    """
    mesh = mesh or population_mesh()
    leaves = jax.tree.leaves(tree)
    members = leaves[0].shape[0] if leaves else 0
    n = mesh.devices.size
    if n == 1 or members % n:
        return jax.device_put(tree, mesh.devices.flat[0])
    return jax.device_put(tree, NamedSharding(mesh, PartitionSpec("member")))
