"""How still an ant stands at zero torque, in MJX and in C MuJoCo, under each margin setting.

MJX's colliders against a box report a contact only once the geoms overlap, while the
constraint still subtracts the pair's margin; with a margin on the AntFall platforms the
standing ant hops (envs_mjx/README.md, "Contact margins"). From the model's initial
state, zero torques for ``--steps`` physics steps; over the second half: torso z mean
and std, and the contacts within margin per physics step (mean, min, share of steps with
none).

Usage: python experiments/standing_contacts.py --env antfall --steps 1000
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
from envs_mjx.ant_maze import physics_context

MARGINS = ("every_geom", "floor", "hiro")


def stand_mjx(env, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Torso z and contacts within margin after each physics step, stepped by MJX."""
    import jax
    from mujoco import mjx

    from envs_mjx.ant_maze import contacts_within_margin

    def run(d):
        def body(d, _):
            d = mjx.step(env.mjx_model, d)
            return d, (d.qpos[2], contacts_within_margin(d))

        with physics_context(env.config):
            return jax.lax.scan(body, d, None, length=steps)[1]

    z, n = jax.jit(run)(mjx.make_data(env.mjx_model))
    return np.asarray(z), np.asarray(n, dtype=np.float64)


def stand_c(env, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """The same, stepped by C MuJoCo on the env's model."""
    m = env.mj_model
    d = mujoco.MjData(m)
    z, n = np.empty(steps), np.empty(steps)
    for t in range(steps):
        mujoco.mj_step(m, d)
        z[t] = d.qpos[2]
        n[t] = sum(d.contact[i].dist < d.contact[i].includemargin for i in range(d.ncon))
    return z, n


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="antfall", choices=("antmaze", "antpush", "antfall"))
    p.add_argument("--steps", type=int, default=1000, help="physics steps")
    p.add_argument("--margins", default=",".join(MARGINS), help="comma-separated settings")
    a = p.parse_args(argv)
    settings = a.margins.split(",")
    bad = [s for s in settings if s not in MARGINS]
    if bad or a.steps < 2:
        p.error(f"margins must be among {MARGINS} (got {bad}) and steps >= 2")
    print(f"{a.env}, zero torque from the initial state, {a.steps} physics steps, "
          f"statistics over steps {a.steps // 2}-{a.steps}")
    print("| margins | engine | torso z mean | torso z std | contacts mean | min | share with none |")
    print("|---|---|---|---|---|---|---|")
    for margins in settings:
        env = envs_mjx.make(a.env, margins=margins)
        for engine, stand in (("C MuJoCo", stand_c), ("MJX", stand_mjx)):
            z, n = (x[a.steps // 2:] for x in stand(env, a.steps))
            print(f"| {margins} | {engine} | {z.mean():.4f} | {z.std():.5f} | {n.mean():.2f} | "
                  f"{n.min():.0f} | {(n == 0).mean():.3f} |")


if __name__ == "__main__":
    main()
