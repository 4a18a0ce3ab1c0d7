"""How far MJX's step parts from C MuJoCo's on the same model, start and torques.

From `--batch` noisy resets of each env (optionally upside down, so the torso's sphere
meets the floor too), the same uniform random torques for `--steps` control steps in
MJX (float32, the env's compiled step) and C MuJoCo (float64, `mj_step` on
`env.mj_model`); printed: the largest |qpos| difference of the ant (15 dims) after
each of `--report` control steps, for each `capsule_frames` setting (README: "Contact
frames"). Chaotic contact dynamics amplify any difference, float32 rounding included,
so what matters is how early and how fast the two part.

Usage: python experiments/mjx_vs_c.py --envs antmaze,antpush,antfall --steps 8
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import mujoco
import numpy as np

if __package__ in (None, ""):  # run as a file: import envs_mjx from this checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import envs_mjx
from envs_mjx.contact_frames import SETTINGS

ANT_NQ = 15
UPSIDE_DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # quaternion: pi about x


def parted(name: str, frames: str, batch: int, steps: int, upside_down: bool, seed: int,
           torque: float) -> np.ndarray:
    """(steps,) largest ant |qpos| difference, MJX against C, after each control step."""
    import jax
    import jax.numpy as jnp

    env = envs_mjx.make(name, capsule_frames=frames)
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(seed), batch))
    if upside_down:
        d = state.pipeline_state
        qpos = d.qpos.at[:, 3:7].set(jnp.asarray(UPSIDE_DOWN, jnp.float32)).at[:, 2].set(0.4)
        state = state.replace(pipeline_state=d.replace(qpos=qpos))
    start = jax.tree_util.tree_map(np.asarray, state.pipeline_state)
    actions = np.asarray(jax.random.uniform(jax.random.PRNGKey(seed + 1), (steps, batch, env.action_size),
                                            minval=-torque, maxval=torque))
    step = jax.jit(jax.vmap(env.step))
    mjx_q = []
    for a in actions:
        state = step(state, jnp.asarray(a))
        mjx_q.append(np.asarray(state.pipeline_state.qpos[:, :ANT_NQ]))
    m, d = env.mj_model, mujoco.MjData(env.mj_model)
    substeps = round(0.1 / m.opt.timestep)
    c_q = np.empty((steps, batch, ANT_NQ))
    for b in range(batch):
        mujoco.mj_resetData(m, d)
        d.qpos[:], d.qvel[:] = start.qpos[b], start.qvel[b]
        for t, a in enumerate(actions):
            d.ctrl[:] = np.clip(a[b], -env.action_limit, env.action_limit)
            mujoco.mj_step(m, d, nstep=substeps)
            c_q[t, b] = d.qpos[:ANT_NQ]
    return np.abs(np.stack(mjx_q) - c_q).max(axis=(1, 2))


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", default="antmaze,antpush,antfall")
    p.add_argument("--frames", default=",".join(SETTINGS), help="capsule_frames settings")
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--steps", type=int, default=8, help="control steps")
    p.add_argument("--report", default="1,2,4,8", help="control steps to print")
    p.add_argument("--torque", type=float, default=30.0, help="random torques in [-t, t]")
    p.add_argument("--upside-down", action="store_true", help="start on the torso")
    p.add_argument("--seed", type=int, default=6)
    a = p.parse_args(argv)
    envs, frames = a.envs.split(","), a.frames.split(",")
    report = [int(r) for r in a.report.split(",")]
    bad = [e for e in envs if e not in envs_mjx.REGISTRY or e == "pointmaze"]
    if bad or any(f not in SETTINGS for f in frames) or not all(1 <= r <= a.steps for r in report):
        p.error(f"envs among the ants (got {bad}), frames among {SETTINGS}, report within 1..steps")
    start = "upside down at z 0.4" if a.upside_down else "upright"
    print(f"ant |qpos| max difference, MJX vs C MuJoCo, {a.batch} starts ({start}), "
          f"torques U(-{a.torque:g}, {a.torque:g}) clipped to the env's limit, seed {a.seed}")
    print("| env | capsule_frames | " + " | ".join(f"after {r}" for r in report) + " |")
    print("|---|---|" + "---|" * len(report))
    for name in envs:
        for f in frames:
            diff = parted(name, f, a.batch, a.steps, a.upside_down, a.seed, a.torque)
            print(f"| {name} | {f} | " + " | ".join(f"{diff[r - 1]:.2g}" for r in report) + " |",
                  flush=True)


if __name__ == "__main__":
    main()
