"""Scripted solutions: a PD pull on the torso along waypoints that solves each task.

They show that a task is solvable at this physics (issue 5: a task no algorithm learns
is first checked by hand), and they drive the worst-case contact rollouts of
`experiments/contact_budget.py`: the block shoved along walls, the ant on the fallen
block. A pull of DRAG_N newtons is about the ant's floor friction, so the ant is
dragged, not thrown.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from envs_mjx.mjcf import substeps_of

DRAG_N = 12.0

# (target xy, control steps) per leg of the route, from the start (0, 0).
SOLUTION_PATHS: dict[str, tuple[tuple[tuple[float, float], int], ...]] = {
    # Around the U: east, north up the right-hand corridor, west to the goal (0, 16).
    "antmaze": (((16.0, 0.0), 200), ((16.0, 16.0), 200), ((0.0, 16.0), 200)),
    # West, north beside the block, east pushing the block into the dead-end cell on the
    # right, then north up the corridor to the goal (0, 19).
    "antpush": (((-8.0, 0.0), 200), ((-8.0, 8.0), 200), ((4.0, 8.0), 500), ((0.0, 19.0), 300)),
    # To the block's south face, north pushing it into the chasm (it drops flush at about
    # step 300 of that leg), across on it, then west to the goal on the far platform.
    "antfall": (((8.0, 2.0), 200), ((8.0, 11.0), 300), ((8.0, 16.0), 200),
                ((8.0, 22.0), 200), ((0.0, 27.0), 300)),
}


def drag_force(xy, vel, target, fmax: float = DRAG_N):
    """A PD pull of the torso towards `target`, capped at `fmax` newtons (numpy or JAX)."""
    xp = jnp if isinstance(xy, jax.Array) else np
    f = 20.0 * (xp.asarray(target) - xy) - 8.0 * vel
    n = xp.linalg.norm(f)
    return f * xp.minimum(1.0, fmax / xp.maximum(n, 1e-9))


def waypoint_targets(path) -> np.ndarray:
    """The (T, 2) per-control-step targets of a path of (target, steps) legs."""
    return np.concatenate([np.tile(np.asarray(t, np.float64), (n, 1)) for t, n in path])


def drag_c(m: mujoco.MjModel, d: mujoco.MjData, path) -> np.ndarray:
    """Drag the ant along ``path`` in C MuJoCo (``d`` in place, the model's physics steps per
    control step, as the envs); returns the (T, nq) qpos after every control step."""
    torso, qpos = m.body("torso").id, []
    for target, steps in path:
        for _ in range(steps):
            d.xfrc_applied[torso, :2] = drag_force(d.qpos[:2], d.qvel[:2], target)
            mujoco.mj_step(m, d, nstep=substeps_of(m))
            qpos.append(d.qpos.copy())
    return np.asarray(qpos)
