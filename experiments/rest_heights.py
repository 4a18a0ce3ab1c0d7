"""Torso height of an ant at rest, upright and on its back, per task (C MuJoCo).

Why: in AntFall the subgoal has a z component and the worker is rewarded by its 3-D
distance to it, so how much lower a flipped ant sits says how much of a subgoal's z a
flip can meet (docs/results.md, "AntFall to 3,072k steps").

AntMaze's upright ant settles lower (0.38 against 0.58) at zero torque: its ankles sink
to their 30-degree limits, where the block mazes' stiffer contacts (solimp .995) hold
them at 57 degrees. The contacts decide it: AntMaze at .995 settles at 0.58, AntPush at
AntMaze's .8 at 0.38 (2026-12-16; SPEC 2: .995 with a block, .8 without).

    python experiments/rest_heights.py [--steps 150]
"""

from __future__ import annotations

import argparse

import mujoco
import numpy as np

from envs_mjx.ant_maze import default_config, torso_up_z
from envs_mjx.layouts import LAYOUTS
from envs_mjx.mjcf import build_model, substeps_of

POSES = {"upright": (1.0, 0.0, 0.0, 0.0), "on its back": (0.0, 1.0, 0.0, 0.0)}


def rest_height(m: mujoco.MjModel, quat, steps: int) -> tuple[float, float]:
    """Torso z and up-axis z after `steps` zero-torque control steps from `quat`."""
    d = mujoco.MjData(m)
    d.qpos[3:7] = quat
    mujoco.mj_step(m, d, nstep=steps * substeps_of(m))
    return float(d.qpos[2]), float(torso_up_z(np.asarray(d.qpos[3:7])))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", default="antmaze,antpush,antfall")
    p.add_argument("--steps", type=int, default=150, help="control steps to settle")
    args = p.parse_args()
    print("| env | pose | torso z above the floor | up axis z |\n|---|---|---|---|")
    for name in args.envs.split(","):
        layout = LAYOUTS[name]
        m = build_model(layout, default_config(name))
        for pose, quat in POSES.items():
            z, up = rest_height(m, quat, args.steps)
            print(f"| {name} | {pose} | {z - layout.height_offset:.3f} | {up:+.2f} |")


if __name__ == "__main__":
    main()
