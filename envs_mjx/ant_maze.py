"""AntMaze / AntPush / AntFall as a Brax `Env` written directly over `mjx.step`.

Written over `mjx.Model`/`mjx.Data` rather than `PipelineEnv` so that the model comes
straight from `mjcf.build_model` (no `brax.io.mjcf` round trip, whose `init_qpos` rules
trip over block joints) and `pipeline_state` is the plain `mjx.Data`.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import jax
import jax.numpy as jnp
import mujoco
from brax.envs.base import Env, State
from mujoco import mjx

from envs_mjx.contact_frames import capsule_frames
from envs_mjx.layouts import Layout
from envs_mjx.mjcf import PhysicsConfig, build_model, build_xml

EPISODE_LENGTH = 500
ACTION_LIMIT = 30.0
SUCCESS_DISTANCE = 5.0
ANT_NQ, ANT_NV = 15, 14  # the ant's qpos / qvel entries come first; blocks follow
TIME_SCALE = 0.001  # observation time feature t * 0.001
RESET_QPOS_NOISE = 0.1
RESET_QVEL_NOISE = 0.1
# C MuJoCo's mjMAXVAL: beyond it (or at inf/NaN) mj_checkPos / mj_checkVel warn and reset.
MAX_STATE_VALUE = 1e10


def torso_up_z(quat: jax.Array) -> jax.Array:
    """World-z component of the body z axis for a MuJoCo quaternion (w, x, y, z)."""
    x, y = quat[..., 1], quat[..., 2]
    return 1.0 - 2.0 * (x * x + y * y)


def contacts_within_margin(data: mjx.Data) -> jax.Array:
    """How many of the contact slots of `data` are within margin, i.e. can carry force.

    With `PhysicsConfig.max_contacts` a count at the cap means contacts may have been
    dropped; below it the cap changed nothing (README: "Contact cap").
    """
    c = data._impl.contact
    return jnp.sum(c.dist - c.includemargin < 0).astype(jnp.float32)


def physics_ok(data: mjx.Data) -> jax.Array:
    """Whether ``qpos`` and ``qvel`` are finite and within :data:`MAX_STATE_VALUE`."""
    bounded = lambda x: jnp.all(jnp.abs(x) < MAX_STATE_VALUE)  # noqa: E731 (False at NaN)
    return bounded(data.qpos) & bounded(data.qvel)


def hold_on_failure(ok: jax.Array, new: mjx.Data, before: mjx.Data) -> mjx.Data:
    """``new`` where the physics step succeeded, else ``before`` brought to rest.

    MJX has no C MuJoCo's reset on a diverged state: one NaN in one env of a training
    batch reaches the replay buffers and, through the shared networks, every update
    after it. A failed step instead leaves the bodies where they were with zero
    velocity (and a cold solver warm start), and the env reports it (``physics_failed``).
    On a state that stepped fine this is the identity, so no trajectory changes.
    """
    rest = before.replace(qvel=jnp.zeros_like(before.qvel),
                          qacc_warmstart=jnp.zeros_like(before.qacc_warmstart))
    return jax.tree.map(lambda a, b: jnp.where(ok, a, b), new, rest)


# Contact cap per task, about twice the most contacts ever within margin in one physics
# step of the pushed and the scripted-solution rollouts of experiments/contact_budget.py
# (README.md, "Contact cap"). The counts were measured on the pruned contact set.
CONTACT_CAPS = {"antmaze": 16, "antpush": 32, "antfall": 32}


def default_config(task: str | None = None) -> PhysicsConfig:
    """Physics settings used unless overridden (choices and their effects: README.md),
    with the task's contact cap."""
    return PhysicsConfig(max_contacts=CONTACT_CAPS.get(task))


@contextlib.contextmanager
def physics_context(config: PhysicsConfig) -> Iterator[None]:
    """The context MJX calls are traced under: ``config.matmul_precision`` for every dot
    of the physics, leaving the networks' matmuls at JAX's default, and the plane-capsule
    contact frames of ``config.capsule_frames`` (contact_frames.py)."""
    with contextlib.ExitStack() as stack:
        if config.matmul_precision != "default":
            stack.enter_context(jax.default_matmul_precision(config.matmul_precision))
        stack.enter_context(capsule_frames(config.capsule_frames))
        yield


class AntMazeEnv(Env):
    """HIRO ant in a SPEC maze; goal-conditioned, never terminates (done is always 0)."""

    def __init__(self, layout: Layout, config: PhysicsConfig | None = None):
        self.layout = layout
        self.config = config or default_config(layout.name)
        self.mj_model: mujoco.MjModel = build_model(layout, self.config)
        self.mjx_model = mjx.put_model(self.mj_model)
        self.goal_dims = layout.goal_dims
        self.eval_goal = jnp.asarray(layout.eval_goal, jnp.float32)
        self.goal_low = jnp.asarray(layout.train_goal_low, jnp.float32)
        self.goal_high = jnp.asarray(layout.train_goal_high, jnp.float32)
        self.world_bounds = (
            jnp.asarray(layout.world_low, jnp.float32),
            jnp.asarray(layout.world_high, jnp.float32),
        )
        self.episode_length = EPISODE_LENGTH
        self.action_limit = ACTION_LIMIT
        self.success_radius = SUCCESS_DISTANCE
        self.xml: str = build_xml(layout, self.config)  # saved beside checkpoints
        self.n_frames = self.config.substeps
        self.dt = self.n_frames * float(self.mj_model.opt.timestep)
        self._qpos0 = jnp.asarray(self.mj_model.qpos0, jnp.float32)

    @property
    def observation_size(self) -> int:
        return ANT_NQ + ANT_NV + 1

    @property
    def action_size(self) -> int:
        return self.mj_model.nu

    @property
    def backend(self) -> str:
        return "mjx"

    def reset(self, rng: jax.Array) -> State:
        """Fresh noisy ant start (blocks exactly at start) and a freshly drawn goal."""
        k_pos, k_vel, k_goal = jax.random.split(rng, 3)
        noise = jax.random.uniform(k_pos, (ANT_NQ,), minval=-RESET_QPOS_NOISE, maxval=RESET_QPOS_NOISE)
        qpos = self._qpos0.at[:ANT_NQ].add(noise)
        quat = qpos[3:7]  # noisy quaternion, normalised as mj_step would on the first step
        qpos = qpos.at[3:7].set(quat / jnp.linalg.norm(quat))
        qvel = jnp.zeros(self.mj_model.nv).at[:ANT_NV].set(
            RESET_QVEL_NOISE * jax.random.normal(k_vel, (ANT_NV,))
        )
        # Kinematics only (body/geom poses for rendering): `mjx.step` recomputes all
        # forces and contacts from qpos/qvel, and a full mjx.forward here would double
        # the compile time of every program that resets.
        data = mjx.make_data(self.mjx_model).replace(qpos=qpos, qvel=qvel)
        with physics_context(self.config):
            data = mjx.kinematics(self.mjx_model, data)
        goal = jax.random.uniform(
            k_goal, (self.goal_dims,), minval=self.goal_low, maxval=self.goal_high
        )
        t = jnp.zeros((), jnp.int32)
        obs = self._obs(data, t)
        reward, metrics = self._task(obs, goal)
        metrics["contacts"] = jnp.zeros((), jnp.float32)  # no collision has run yet
        metrics["physics_failed"] = jnp.zeros((), jnp.float32)
        return State(
            pipeline_state=data,
            obs=obs,
            reward=reward,
            done=jnp.zeros(()),
            metrics=metrics,
            info={"goal": goal, "t": t},
        )

    def step(self, state: State, action: jax.Array) -> State:
        """``n_frames`` physics steps under the clipped torques; t += 1.

        A step whose physics diverges (inf/NaN, or beyond :data:`MAX_STATE_VALUE`) is
        undone: the state before it, at rest, with ``metrics["physics_failed"]`` 1
        (:func:`hold_on_failure`).
        """
        ctrl = jnp.clip(action, -ACTION_LIMIT, ACTION_LIMIT)
        data = state.pipeline_state.replace(ctrl=ctrl)
        def substep(_, carry):
            d, most = carry
            with physics_context(self.config):
                d = mjx.step(self.mjx_model, d)
            return d, jnp.maximum(most, contacts_within_margin(d))

        new, contacts = jax.lax.fori_loop(0, self.n_frames, substep, (data, jnp.zeros((), jnp.float32)))
        ok = physics_ok(new)
        data = hold_on_failure(ok, new, state.pipeline_state)
        t = state.info["t"] + 1
        obs = self._obs(data, t)
        reward, metrics = self._task(obs, state.info["goal"])
        metrics["contacts"] = contacts
        metrics["physics_failed"] = 1.0 - ok.astype(jnp.float32)
        return state.replace(
            pipeline_state=data,
            obs=obs,
            reward=reward,
            metrics=metrics,
            info={**state.info, "t": t},
        )

    def with_goal(self, state: State, goal: jax.Array) -> State:
        """`state` with its task goal replaced and reward/metrics recomputed for it."""
        goal = jnp.asarray(goal, jnp.float32)
        reward, metrics = self._task(state.obs, goal)
        return state.replace(reward=reward, metrics={**state.metrics, **metrics},
                             info={**state.info, "goal": goal})

    def _obs(self, data: mjx.Data, t: jax.Array) -> jax.Array:
        """30 numbers: ant qpos (15), ant qvel (14), t * 0.001; blocks are not observed."""
        return jnp.concatenate(
            [data.qpos[:ANT_NQ], data.qvel[:ANT_NV], (t * TIME_SCALE)[None]]
        ).astype(jnp.float32)

    def _task(self, obs: jax.Array, goal: jax.Array) -> tuple[jax.Array, dict[str, jax.Array]]:
        """Reward -||obs[:goal_dims] - goal|| and metrics distance / success (< 5), plus
        ``upright``: the world-z component of the torso's up axis (1 upright, < 0 on its
        back, where an ant cannot walk)."""
        distance = jnp.linalg.norm(obs[: self.goal_dims] - goal)
        metrics = {"distance": distance, "success": (distance < SUCCESS_DISTANCE).astype(jnp.float32),
                   "upright": torso_up_z(obs[3:7])}
        return -distance, metrics
