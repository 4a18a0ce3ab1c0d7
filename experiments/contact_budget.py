"""How many contacts are ever within margin, and what a contact cap changes (MJX).

MJX allocates a contact slot and four constraint rows (pyramidal, condim 3) for every
candidate geom pair, every step, whether or not the geoms are close: AntPush carries
109 slots. A contact farther than its margin adds no force (its rows are zeroed), so
`PhysicsConfig(max_contacts=K)`, which keeps the K deepest contacts, changes nothing
while at most K are within margin. This script measures that count in the MJX envs
themselves, per physics step, over two kinds of rollouts:

- *pushed*: random torques (uniform in [-30, 30], held for a control step) and a
  constant horizontal push on the torso in a random direction, starts spread over the
  free cells: ants that ram walls, blocks and each corner, and flip;
- *dragged*: the task's scripted solution (`envs_mjx.scripted`), a PD pull on the torso
  along waypoints, with random torques on top: the block pushed against the walls, the
  ant on the fallen block.

With `--cap K` it reruns the same rollouts with the cap and reports how far the capped
trajectories move from the uncapped ones: identical but for float summation order,
which chaos amplifies over hundreds of steps. Beside it, the *chaos floor*: the uncapped
rollouts against themselves with 1e-6 added to the start. A cap that drops no contact
moves the ants apart no faster than that floor.

Usage: python experiments/contact_budget.py --envs antmaze,antpush,antfall --cap 16
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

if __package__ in (None, ""):  # run as a file: import this checkout's packages
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import envs_mjx
from envs_mjx import scripted
from envs_mjx.ant_maze import contacts_within_margin
from experiments.envs_physics_check import starts


def rollouts(env, qpos: np.ndarray, torques: np.ndarray, pushes: np.ndarray,
             targets: np.ndarray | None) -> dict[str, np.ndarray]:
    """Batched rollouts: torques (B, T, 8); a constant push (B, 2) or, with targets (T, 2),
    the scripted PD drag. Returns torso qpos (B, T, nq) and contacts within margin (B, T, env.n_frames)."""
    m, mx = env.mj_model, env.mjx_model
    torso = m.body("torso").id
    T = torques.shape[1]
    tgt = jnp.zeros((T, 2)) if targets is None else jnp.asarray(targets, jnp.float32)

    def one(q0, u, push):
        d = mjx.make_data(mx).replace(qpos=q0)

        def control(d, inp):
            ctrl, target = inp
            force = push if targets is None else scripted.drag_force(d.qpos[:2], d.qvel[:2], target)
            d = d.replace(ctrl=ctrl, xfrc_applied=d.xfrc_applied.at[torso, :2].set(force))

            def sub(d, _):
                d = mjx.step(mx, d)
                return d, contacts_within_margin(d)

            d, n = jax.lax.scan(sub, d, None, length=env.n_frames)
            return d, (d.qpos, n)

        return jax.lax.scan(control, d, (u, tgt))[1]

    q, n = jax.jit(jax.vmap(one))(jnp.asarray(qpos, jnp.float32), jnp.asarray(torques, jnp.float32),
                                  jnp.asarray(pushes, jnp.float32))
    return {"qpos": np.asarray(q), "within": np.asarray(n)}


def divergence(q: np.ndarray, ref: np.ndarray, label: str) -> dict[str, float]:
    """How far rollouts q (B, T, nq) move from ref: max |qpos| difference over the first
    10 control steps, the first step at which it passes 1e-3, and the torso xy RMS over
    the batch at step 50 and at the end."""
    diff = np.abs(q - ref).max(axis=-1)
    over = diff > 1e-3
    first = np.where(over.any(1), over.argmax(1), diff.shape[1])
    xy = np.sqrt(np.mean(np.sum((q[:, :, :2] - ref[:, :, :2]) ** 2, -1), axis=0))
    return {f"{label} max@10": float(diff[:, :10].max()), f"{label} first>1e-3": int(first.min()),
            f"{label} xy@50": float(xy[min(49, len(xy) - 1)]), f"{label} xy@end": float(xy[-1])}


def scenario_inputs(name: str, kind: str, batch: int, steps: int, push: float, seed: int):
    """Start qpos (B, nq), torques (B, T, 8), pushes (B, 2) and drag targets (T, 2) or None."""
    env = envs_mjx.make(name)
    rng = np.random.default_rng(seed)
    qpos = np.tile(env.mj_model.qpos0, (batch, 1))
    qpos[:, :15] += rng.uniform(-0.1, 0.1, (batch, 15))
    if kind == "pushed":
        qpos[:, :3] = starts(name, batch, rng, spread=True) + qpos[:, :3] - env.mj_model.qpos0[:3]
        angle = rng.uniform(0, 2 * np.pi, batch)
        pushes, targets = push * np.stack([np.cos(angle), np.sin(angle)], 1), None
    else:
        pushes = np.zeros((batch, 2))
        targets = scripted.waypoint_targets(scripted.SOLUTION_PATHS[name])
        steps = len(targets)
    qpos[:, 3:7] /= np.linalg.norm(qpos[:, 3:7], axis=1, keepdims=True)
    torques = rng.uniform(-30, 30, (batch, steps, 8)) * (1.0 if kind == "pushed" else 0.3)
    return qpos, torques, pushes, targets


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", default="antmaze,antpush,antfall")
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--steps", type=int, default=300, help="control steps of a pushed rollout")
    p.add_argument("--push", type=float, default=2.0, help="pushed rollouts' torso push (N)")
    p.add_argument("--cap", type=int, default=None, help="also run with max_contacts=CAP")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    rows = []
    for name in a.envs.split(","):
        for kind in ("pushed", "dragged"):
            qpos, torques, pushes, targets = scenario_inputs(name, kind, a.batch, a.steps, a.push, a.seed)
            t0 = time.time()
            env = envs_mjx.make(name, max_contacts=None)
            ref = rollouts(env, qpos, torques, pushes, targets)
            n = ref["within"]
            row = {"env": name, "rollouts": f"{kind}, {a.batch} x {torques.shape[1]}",
                   "slots": mjx.make_data(env.mjx_model)._impl.contact.dist.shape[0],
                   "max": int(n.max()), "p99.9": float(np.percentile(n, 99.9)),
                   "mean": float(n.mean()), "s": time.time() - t0}
            if a.cap is not None:
                capped = rollouts(envs_mjx.make(name, max_contacts=a.cap), qpos, torques, pushes, targets)
                floor = rollouts(env, qpos + 1e-6, torques, pushes, targets)
                row["capped max"] = int(capped["within"].max())
                for label, other in (("cap", capped), ("floor", floor)):
                    row |= divergence(other["qpos"], ref["qpos"], label)
            rows.append(row)
            print(row, flush=True)
    cols = ["env", "rollouts", "slots", "max", "p99.9", "mean"]
    if a.cap is not None:
        cols += ["capped max"] + [f"{lab} {k}" for lab in ("cap", "floor")
                                  for k in ("max@10", "first>1e-3", "xy@50", "xy@end")]
    print(f"\ncontacts within margin per physics step; cap {a.cap}")
    print("| " + " | ".join(cols) + " |")
    print("|---" * len(cols) + "|")
    for r in rows:
        print("| " + " | ".join(f"{r[c]:.3g}" if isinstance(r[c], float) else str(r[c]) for c in cols) + " |")


if __name__ == "__main__":
    main()
