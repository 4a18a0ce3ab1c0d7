"""Does the scripted solution survive the reset noise? AntFall's block and the soft limit.

AntFall's block (0.99 of a cell) clears the chasm by 0.08: past a y slide of 8.04 its
north edge rests on the far platform and it hangs half-dropped, leaving a gap on the
near side. Its slide limit at 8 is soft (MuJoCo's default solref), so a block shoved
hard overshoots it. This script drags the ant along the task's scripted solution
(`envs_mjx.scripted`, a 12 N PD pull on the torso) in C MuJoCo from `--starts` starts
drawn by the env's own `reset` (its qpos and qvel noise), and counts per start:

- the block's peak y slide and where it ended (flush: fallen to z slide -4 +- 0.05);
- whether the ant ended within the success radius of the eval goal (crossed) and
  whether it fell (torso z ever below 3, i.e. into the chasm).

For AntPush it reports the same with the block's x/y slides. The zero-noise start,
the model's initial state, is what the solvability tests use.

Usage: python experiments/block_drag.py --env antfall --starts 40
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import mujoco
import numpy as np

if __package__ in (None, ""):  # run as a file: import this checkout's packages
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import envs_mjx
from envs_mjx import scripted
from envs_mjx.ant_maze import ANT_NQ

FLUSH_TOL = 0.05


def noisy_starts(env, n: int, seed: int) -> list[mujoco.MjData]:
    """n C MuJoCo datas at the env's own reset draws (one compiled `vmap(env.reset)`)."""
    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(seed), n))
    data, datas = states.pipeline_state, []
    for qpos, qvel in zip(np.asarray(data.qpos), np.asarray(data.qvel), strict=True):
        d = mujoco.MjData(env.mj_model)
        d.qpos[:], d.qvel[:] = qpos, qvel
        datas.append(d)
    return datas


def drag_from(env, d: mujoco.MjData) -> dict[str, float]:
    """One scripted drag from d; the block's slides are the qpos after the ant's."""
    qpos = scripted.drag_c(env.mj_model, d, scripted.SOLUTION_PATHS[env.layout.name])
    block = qpos[:, ANT_NQ:]
    row = {
        "success": float(np.linalg.norm(d.qpos[:env.goal_dims] - np.asarray(env.eval_goal)) < env.success_radius),
        "min_torso_z": float(qpos[:, 2].min()),
    }
    if env.layout.name == "antfall":
        row["peak_slide"] = float(block[:, 0].max())
        row["final_slide"] = float(block[-1, 0])
        row["flush"] = float(abs(block[-1, 1] + 4.0) < FLUSH_TOL)
        row["fell"] = float(qpos[:, 2].min() < 3.0)
    else:
        row["block_x"], row["block_y"] = float(block[-1, 0]), float(block[-1, 1])
    return row


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="antfall", choices=["antfall", "antpush"])
    p.add_argument("--starts", type=int, default=40, help="noisy starts (plus the noiseless one)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    if args.starts < 1:
        p.error("--starts must be at least 1")
    env = envs_mjx.make(args.env)
    t0 = time.perf_counter()
    clean = drag_from(env, mujoco.MjData(env.mj_model))
    rows = [drag_from(env, d) for d in noisy_starts(env, args.starts, args.seed)]
    secs = time.perf_counter() - t0
    keys = list(clean)
    print(f"{args.env}: scripted drag (C MuJoCo {mujoco.__version__}), {args.starts} noisy starts, "
          f"seed {args.seed}, {secs:.0f} s")
    print(f"{'':>16} {'noiseless':>10} {'noisy mean':>11} {'min':>8} {'max':>8}")
    for k in keys:
        v = np.asarray([r[k] for r in rows])
        print(f"{k:>16} {clean[k]:10.3f} {v.mean():11.3f} {v.min():8.3f} {v.max():8.3f}")


if __name__ == "__main__":
    main()
