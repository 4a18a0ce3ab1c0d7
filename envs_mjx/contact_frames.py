"""Plane-capsule contact frames as C MuJoCo sets them, for MJX.

Under the pyramidal friction cone the contact frame decides which way a foot grips: the
pyramid's edges lie along the frame's two tangents, so a contact holds mu * N of
friction along either tangent and mu * N / sqrt(2) at 45 degrees to them. C MuJoCo
4.0.1 (the reference the tests compare with; HIRO's 1.50 was closed source) aligns the
first tangent of a plane-capsule contact with the capsule's axis projected on the plane,
however steep the capsule. MJX 3.17's `plane_capsule` does so only while the projection
is at least half the axis (the capsule within 60 degrees of the plane) and otherwise
takes the world y axis. The ant's lower legs are often steeper than that on the floor
(in C: 73 % of the feet's contacts at the first touchdown after a reset, 34-38 % under
random torques, 6 % standing; experiments/mjx_vs_c.py --steep), and each such contact's
pyramid was turned to the world axes, for a leg along a diagonal 45 degrees from C's:
MJX and C parted at the first touchdown (qvel by 0.5 in one physics step; README:
"Contact frames"; upstream, google-deepmind/mujoco#2774 discusses the same fallback's
numerical safety). `capsule_frames("c")` swaps in a collider that keeps the
projected axis down to a degenerate (vertical) capsule, where both fall back to a
fixed tangent; the contact points and distances are MJX's own.

MJX picks its collision functions from a module-level table while a step is traced, so
the swap is a context the env traces its physics under (``ant_maze.physics_context``),
like its matmul precision: the compiled program holds whichever collider was current.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator

import jax
import jax.numpy as jnp
from mujoco.mjx._src import collision_driver, collision_primitive, math
from mujoco.mjx._src.types import GeomType

SETTINGS = ("c", "mjx")
_KEY = (GeomType.PLANE, GeomType.CAPSULE)
# Below this projected length the capsule stands on end and any tangent is as good.
_DEGENERATE = 1e-6


def _tangent(normal: jax.Array, axis: jax.Array) -> jax.Array:
    """The capsule axis projected on the plane and normalised (C's tangent), or for a
    capsule on end MJX's default tangent of the normal (`math.orthogonals`: world y for
    a floor), orthogonal to it whatever the plane's tilt."""
    tangent, length = math.normalize_with_norm(axis - normal * jnp.dot(normal, axis))
    fallback, _ = math.orthogonals(normal)
    return jnp.where(length < _DEGENERATE, fallback, tangent)


@collision_primitive.collider(ncon=2)
def plane_capsule(plane: collision_primitive.GeomInfo, cap: collision_primitive.GeomInfo):
    """Two contacts between a plane and a capsule's end spheres (MJX's), each framed by
    the plane normal and the capsule's projected axis (C's)."""
    normal, axis = plane.mat[:, 2], cap.mat[:, 2]
    tangent = _tangent(normal, axis)
    frame = jnp.array([[normal, tangent, jnp.cross(normal, tangent)]])
    segment = axis * cap.size[1]
    contacts = []
    for end in (segment, -segment):
        dist, pos = collision_primitive._plane_sphere(normal, plane.pos, cap.pos + end, cap.size[0])
        contacts.append((dist[None], pos[None], frame))
    return jax.tree_util.tree_map(lambda *x: jnp.concatenate(x), *contacts)


def _mjx_own():
    """MJX's plane-capsule collider, failing loudly if its collider table no longer has
    the shape the swap relies on."""
    table = getattr(collision_driver, "_COLLISION_FUNC", None)
    if not isinstance(table, dict) or _KEY not in table or getattr(table[_KEY], "ncon", None) != 2:
        raise RuntimeError(
            "envs_mjx.contact_frames: this MJX has no 2-contact plane-capsule entry in "
            "collision_driver._COLLISION_FUNC; check its plane_capsule frames against C "
            "MuJoCo and update contact_frames.py"
        )
    return table[_KEY]


_MJX_OWN = _mjx_own()
# Held while a trace runs under a swap: a trace in another thread waits rather than find
# the table switched under it (s3jax traces in one thread and compiles in others).
_SWAP = threading.RLock()


@contextlib.contextmanager
def capsule_frames(setting: str) -> Iterator[None]:
    """Trace MJX's collisions with plane-capsule frames from `setting`: 'c' (C MuJoCo's,
    this module's collider) or 'mjx' (MJX's own; every run before 2026-12-23)."""
    if setting not in SETTINGS:
        raise ValueError(f"capsule_frames must be one of {SETTINGS}, got {setting!r}")
    table = collision_driver._COLLISION_FUNC
    with _SWAP:
        previous = table[_KEY]
        table[_KEY] = plane_capsule if setting == "c" else _MJX_OWN
        try:
            yield
        finally:
            table[_KEY] = previous
