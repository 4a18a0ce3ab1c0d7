"""PointMaze: a tiny pure-JAX goal-reaching task with the Ant tasks' interface.

Why it exists: the hierarchy, the off-policy correction, the adjacency constraint and
the S3 reward can be shown to *learn* on a CPU in seconds, which no MuJoCo Ant can.
A point in the plane moves by ``speed * action`` per step (action in [-1, 1]^2) inside
a rectangular room whose wall cells block motion (a move that would end in a wall
cell is cancelled). The observation mirrors the Ants' layout: position first (the
goal dimensions), then velocity, then the time feature ``t * 0.001``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from brax.envs.base import State

# 1 = wall, 0 = free; the point starts at the centre of cell START and the evaluation
# goal is the centre of cell GOAL. The default is an open room: learnable in seconds.
OPEN_ROOM = (
    (1, 1, 1, 1, 1, 1, 1),
    (1, 0, 0, 0, 0, 0, 1),
    (1, 0, 0, 0, 0, 0, 1),
    (1, 0, 0, 0, 0, 0, 1),
    (1, 0, 0, 0, 0, 0, 1),
    (1, 0, 0, 0, 0, 0, 1),
    (1, 1, 1, 1, 1, 1, 1),
)


@dataclasses.dataclass(frozen=True)
class PointMazeConfig:
    grid: tuple[tuple[int, ...], ...] = OPEN_ROOM
    cell: float = 2.0
    start: tuple[int, int] = (3, 3)
    eval_goal: tuple[float, float] = (3.0, 3.0)
    speed: float = 0.5
    episode_length: int = 50
    success_radius: float = 1.0
    noise: float = 0.1


def default_config() -> PointMazeConfig:
    return PointMazeConfig()


class PointMaze:
    """Brax-``Env``-shaped point-mass maze (reset/step are pure and jit/vmap-able)."""

    goal_dims = 2
    action_size = 2
    action_limit = 1.0
    observation_size = 5

    def __init__(self, config: PointMazeConfig | None = None):
        self.config = config or default_config()
        c = self.config
        grid = jnp.asarray(c.grid, jnp.int32)
        self._walls = grid == 1
        self._origin = jnp.asarray([c.start[1] * c.cell, c.start[0] * c.cell], jnp.float32)
        rows, cols = grid.shape
        self.world_bounds = (
            -self._origin,
            jnp.asarray([cols * c.cell, rows * c.cell], jnp.float32) - self._origin,
        )
        self.eval_goal = jnp.asarray(c.eval_goal, jnp.float32)
        self.episode_length = c.episode_length
        self.dt = 1.0
        self.success_radius = c.success_radius
        free = [(i, j) for i in range(rows) for j in range(cols) if c.grid[i][j] == 0]
        self._free_centres = (
            jnp.asarray([[j * c.cell, i * c.cell] for i, j in free], jnp.float32) - self._origin
        )

    def _in_wall(self, xy: jnp.ndarray) -> jnp.ndarray:
        ij = jnp.floor((xy + self._origin) / self.config.cell + 0.5).astype(jnp.int32)
        rows, cols = self._walls.shape
        inside = (ij[0] >= 0) & (ij[0] < cols) & (ij[1] >= 0) & (ij[1] < rows)
        return ~inside | self._walls[jnp.clip(ij[1], 0, rows - 1), jnp.clip(ij[0], 0, cols - 1)]

    def _obs(self, xy, vel, t):
        return jnp.concatenate([xy, vel, jnp.asarray([t * 0.001], jnp.float32)])

    def _reward_metrics(self, xy, goal):
        distance = jnp.linalg.norm(xy - goal)
        return -distance, {"distance": distance, "success": (distance < self.success_radius)
                           .astype(jnp.float32)}

    def reset(self, rng: jnp.ndarray) -> State:
        k_noise, k_goal = jax.random.split(rng)
        xy = jax.random.uniform(k_noise, (2,), minval=-self.config.noise, maxval=self.config.noise)
        goal = self._free_centres[jax.random.randint(k_goal, (), 0, len(self._free_centres))]
        t = jnp.zeros((), jnp.float32)
        reward, metrics = self._reward_metrics(xy, goal)
        return State(
            pipeline_state=xy, obs=self._obs(xy, jnp.zeros(2), t), reward=reward,
            done=jnp.zeros(()), metrics=metrics, info={"goal": goal, "t": t},
        )

    def step(self, state: State, action: jnp.ndarray) -> State:
        vel = self.config.speed * jnp.clip(action, -1.0, 1.0)
        proposed = state.pipeline_state + vel
        xy = jnp.where(self._in_wall(proposed), state.pipeline_state, proposed)
        t = state.info["t"] + 1.0
        reward, metrics = self._reward_metrics(xy, state.info["goal"])
        return state.replace(
            pipeline_state=xy, obs=self._obs(xy, xy - state.pipeline_state, t), reward=reward,
            metrics=metrics, info={**state.info, "t": t},
        )

    def with_goal(self, state: State, goal: jnp.ndarray) -> State:
        reward, metrics = self._reward_metrics(state.pipeline_state, goal)
        return state.replace(reward=reward, metrics=metrics, info={**state.info, "goal": goal})
