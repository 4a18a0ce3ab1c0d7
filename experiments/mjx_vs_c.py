"""How far MJX's step parts from C MuJoCo's on the same model, start and torques.

From `--batch` noisy resets of each env (optionally upside down, so the torso's sphere
meets the floor too), the same uniform random torques for `--steps` control steps in
MJX (float32, the env's compiled step) and C MuJoCo (float64, `mj_step` on
`env.mj_model`); printed: the largest |qpos| difference of the ant (15 dims) after
each of `--report` control steps, for each `capsule_frames` setting (README: "Contact
frames"). Chaotic contact dynamics amplify any difference, float32 rounding included,
so what matters is how early and how fast the two part.

With ``--incline``: a deterministic, non-chaotic comparison of the feet's friction. The
AntMaze ant at zero torque settles for 2 s, then gravity tilts by each of
``--tilts`` degrees towards +x (the floor as an incline) for 2 s; printed: how far the
torso slid down it and its final height, in C and in MJX under each setting, with the
ant at yaw 0 (its legs along the diagonals, as it starts) and yaw 45 (legs along x and
y, where C's frames and MJX's own coincide).

With ``--steep``: how often MJX's own frames differ from C's at all, in C MuJoCo: the
share of the feet's floor contacts whose capsule is steeper than 60 degrees (its axis's
horizontal part under half), over `--batch` AntMaze rollouts of `--steps` control steps
at zero, uniform and bang-bang torques, and at the first touchdown after a reset.

With ``--drag``: the scripted solution of each env (`envs_mjx.scripted`, a 12 N PD pull
on the torso from the model's start, zero torques), in C and in MJX under each setting:
where each leg of the route ended and the control steps the torso took to come within 1
of its target, a sliding ant's friction summed over a route.

Usage: python experiments/mjx_vs_c.py --envs antmaze,antpush,antfall --steps 8
       python experiments/mjx_vs_c.py --incline
       python experiments/mjx_vs_c.py --drag --envs antmaze
       python experiments/mjx_vs_c.py --steep --batch 8 --steps 200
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
from envs_mjx.ant_maze import ANT_NQ
from envs_mjx.contact_frames import SETTINGS
from envs_mjx.mjcf import substeps_of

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
    substeps = substeps_of(m)
    c_q = np.empty((steps, batch, ANT_NQ))
    for b in range(batch):
        mujoco.mj_resetData(m, d)
        d.qpos[:], d.qvel[:] = start.qpos[b], start.qvel[b]
        for t, a in enumerate(actions):
            d.ctrl[:] = np.clip(a[b], -env.action_limit, env.action_limit)
            mujoco.mj_step(m, d, nstep=substeps)
            c_q[t, b] = d.qpos[:ANT_NQ]
    return np.abs(np.stack(mjx_q) - c_q).max(axis=(1, 2))


def incline(tilts: list[float], yaws: list[float], frames: list[str], settle: int = 100,
            slide: int = 100) -> dict[tuple[str, float, float], tuple[float, float]]:
    """(engine, tilt, yaw) -> (x slid, final torso z): the AntMaze ant at zero torque,
    `settle` physics steps upright, then `slide` under gravity tilted by `tilt` degrees
    towards +x. Engines: 'C' and each MJX `capsule_frames` setting."""
    import jax
    import jax.numpy as jnp
    from mujoco import mjx

    from envs_mjx.ant_maze import physics_context

    qpos0 = envs_mjx.make("antmaze").mj_model.qpos0

    def start(yaw: float) -> np.ndarray:
        qpos = qpos0.copy()
        mujoco.mju_axisAngle2Quat(qpos[3:7], np.array([0.0, 0.0, 1.0]), np.radians(yaw))
        return qpos

    def gravity(tilt: float) -> np.ndarray:
        a = np.radians(tilt)
        return np.array([9.81 * np.sin(a), 0.0, -9.81 * np.cos(a)])

    out = {}
    for tilt in tilts:
        for yaw in yaws:
            m = envs_mjx.make("antmaze").mj_model
            d = mujoco.MjData(m)
            d.qpos[:] = start(yaw)
            mujoco.mj_step(m, d, nstep=settle)
            x0 = d.qpos[0]
            m.opt.gravity[:] = gravity(tilt)
            mujoco.mj_step(m, d, nstep=slide)
            out[("C", tilt, yaw)] = (d.qpos[0] - x0, d.qpos[2])
    for f in frames:
        env = envs_mjx.make("antmaze", capsule_frames=f)

        def run(upright, tilted, qpos, env=env):
            d = mjx.make_data(env.mjx_model).replace(qpos=qpos)
            with physics_context(env.config):
                d = jax.lax.fori_loop(0, settle, lambda _, d: mjx.step(upright, d), d)
                x0 = d.qpos[0]
                d = jax.lax.fori_loop(0, slide, lambda _, d: mjx.step(tilted, d), d)
            return d.qpos[0] - x0, d.qpos[2]

        run = jax.jit(run)
        upright = mjx.put_model(env.mj_model)
        for tilt in tilts:
            m = envs_mjx.make("antmaze", capsule_frames=f).mj_model
            m.opt.gravity[:] = gravity(tilt)
            tilted = mjx.put_model(m)
            for yaw in yaws:
                x, z = run(upright, tilted, jnp.asarray(start(yaw), jnp.float32))
                out[(f, tilt, yaw)] = (float(x), float(z))
    return out


def steep_share(batch: int, steps: int, torques: str, seed: int) -> tuple[float, int, float]:
    """(share of feet's floor contacts steeper than 60 degrees, contacts counted, median
    horizontal part of their axes) over `batch` AntMaze rollouts from the model's start
    in C MuJoCo; torques 'zero', 'uniform' (in +-30) or 'bangbang' (+-30), or
    'touchdown': the physics step of each rollout's first foot contact only."""
    env = envs_mjx.make("antmaze")
    m, d = env.mj_model, mujoco.MjData(env.mj_model)
    floor = m.geom("floor").id
    rng = np.random.default_rng(seed)
    horizontal = []
    for _ in range(batch):
        mujoco.mj_resetData(m, d)
        d.qpos[:ANT_NQ] += rng.uniform(-0.1, 0.1, ANT_NQ)
        touched = False
        for _ in range(steps):
            limit = env.action_limit
            d.ctrl[:] = {"zero": np.zeros(m.nu), "touchdown": np.zeros(m.nu),
                         "uniform": rng.uniform(-limit, limit, m.nu),
                         "bangbang": limit * rng.choice([-1.0, 1.0], m.nu)}[torques]
            for _ in range(substeps_of(m)):
                mujoco.mj_step(m, d)
                feet = [c.geom2 if c.geom1 == floor else c.geom1 for c in (d.contact[i] for i in range(d.ncon))
                        if c.dist < c.includemargin and floor in (c.geom1, c.geom2)]
                feet = [g for g in feet if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE]
                horizontal += [float(np.hypot(*d.geom_xmat[g].reshape(3, 3)[:2, 2])) for g in feet]
                touched |= bool(feet)
                if torques == "touchdown" and touched:
                    break
            if torques == "touchdown" and touched:
                break
    h = np.asarray(horizontal)
    return float((h < 0.5).mean()), len(h), float(np.median(h))


def drag(name: str, frames: list[str]) -> dict[str, np.ndarray]:
    """engine -> (T, 2) torso xy after every control step of env `name`'s scripted drag,
    from the model's start: 'C' (`scripted.drag_c`) and each MJX setting."""
    import jax
    import jax.numpy as jnp
    from mujoco import mjx

    from envs_mjx.ant_maze import physics_context
    from envs_mjx.scripted import SOLUTION_PATHS, drag_c, drag_force, waypoint_targets

    path = SOLUTION_PATHS[name]
    m = envs_mjx.make(name).mj_model
    out = {"C": drag_c(m, mujoco.MjData(m), path)[:, :2]}
    for f in frames:
        env = envs_mjx.make(name, capsule_frames=f)
        mx, torso = env.mjx_model, env.mj_model.body("torso").id

        def run(targets, env=env, mx=mx, torso=torso):
            def control_step(d, target):
                force = drag_force(d.qpos[:2], d.qvel[:2], target)
                d = d.replace(xfrc_applied=d.xfrc_applied.at[torso, :2].set(force))
                with physics_context(env.config):
                    d = jax.lax.fori_loop(0, env.n_frames, lambda _, d: mjx.step(mx, d), d)
                return d, d.qpos[:2]

            return jax.lax.scan(control_step, mjx.make_data(mx), targets)[1]

        out[f] = np.asarray(jax.jit(run)(jnp.asarray(waypoint_targets(path), jnp.float32)))
    return out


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
    p.add_argument("--incline", action="store_true", help="the incline slide instead")
    p.add_argument("--steep", action="store_true", help="the share of steep feet instead")
    p.add_argument("--drag", action="store_true", help="the scripted drags instead")
    p.add_argument("--tilts", default="30,34,38,42,46", help="incline angles, degrees")
    a = p.parse_args(argv)
    envs, frames = a.envs.split(","), a.frames.split(",")
    report = [int(r) for r in a.report.split(",")]
    bad = [e for e in envs if e not in envs_mjx.REGISTRY or e == "pointmaze"]
    if bad or any(f not in SETTINGS for f in frames) or not all(1 <= r <= a.steps for r in report):
        p.error(f"envs among the ants (got {bad}), frames among {SETTINGS}, report within 1..steps")
    if a.drag:
        from envs_mjx.scripted import SOLUTION_PATHS

        print("scripted drag from the model's start: control steps to within 1 of each leg's "
              "target (-: never), and where each leg ended")
        print("| env | engine | steps to each target | end of each leg |")
        print("|---|---|---|---|")
        for name in envs:
            path = SOLUTION_PATHS[name]
            ends = np.cumsum([n for _, n in path])
            for engine, xy in drag(name, frames).items():
                reach, where = [], []
                for (target, n), end in zip(path, ends, strict=True):
                    near = np.flatnonzero(np.linalg.norm(xy[end - n:end] - np.asarray(target), axis=1) < 1.0)
                    reach.append(str(near[0] + 1) if len(near) else "-")
                    where.append(f"({xy[end - 1, 0]:.1f}, {xy[end - 1, 1]:.1f})")
                label = "C MuJoCo" if engine == "C" else f"MJX, {engine!r}"
                print(f"| {name} | {label} | {' / '.join(reach)} | {' '.join(where)} |", flush=True)
        return
    if a.steep:
        print(f"AntMaze in C MuJoCo, {a.batch} noisy starts x {a.steps} control steps: the feet's floor "
              "contacts steeper than 60 degrees (where MJX's own frames differ from C's)")
        print("| torques | contacts | steeper than 60 degrees | median horizontal part of the axis |")
        print("|---|---|---|---|")
        for torques in ("touchdown", "zero", "uniform", "bangbang"):
            share, n, median = steep_share(a.batch, a.steps, torques, a.seed)
            print(f"| {torques} | {n} | {share:.3f} | {median:.3f} |", flush=True)
        return
    if a.incline:
        tilts, yaws = [float(t) for t in a.tilts.split(",")], [0.0, 45.0]
        slid = incline(tilts, yaws, frames)
        engines = ["C"] + frames
        print("AntMaze ant at zero torque, 2 s upright, then 2 s with gravity tilted towards +x: "
              "x slid (m), final torso z")
        print("| tilt | yaw | " + " | ".join("C MuJoCo" if e == "C" else f"MJX, frames {e!r}"
                                          for e in engines) + " |")
        print("|---|---|" + "---|" * len(engines))
        for t in tilts:
            for y in yaws:
                print(f"| {t:g} | {y:g} | " + " | ".join(
                    f"{slid[(e, t, y)][0]:.3f} (z {slid[(e, t, y)][1]:.2f})" for e in engines) + " |")
        return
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
