"""Measure what each MJX-forced physics choice changes in the ant's motion.

For each variant of `PhysicsConfig` the same batch of rollouts is run with C MuJoCo
(default, on the variant's own model) or, with ``--backend mjx``, with MJX on the env's
model (`envs_mjx.make(env, **variant)`: the task's contact cap and solver defaults under
the variant's settings; MJX's line search runs every one of its iterations under vmap,
unlike C's, so its truncation is measured here):
the same noisy starts and the same random torque sequences (uniform in [-30, 30], or
with ``--torques bangbang`` each at -30 or +30, held for a control step). Optionally a constant horizontal push on
the torso drives the ants into walls (to exercise wall contacts). Reported against the
reference variant:

- per-rollout torso xy / z difference at given control steps (RMS over the batch),
  next to a *chaos floor*: the reference against itself with 1e-6 added to the start,
  since random-torque ant rollouts are chaotic and diverge whatever the integrator;
- batch statistics that should not depend on chaos: mean torso height, mean xy
  displacement at the end, fraction of time upside-down (± its SEM over the rollouts),
  max wall penetration.

Usage: python experiments/envs_physics_check.py --env antmaze --steps 500 --batch 16
       python experiments/envs_physics_check.py --env antfall --backend mjx --steps 300 --batch 32
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys
from pathlib import Path

import mujoco
import numpy as np

if __package__ in (None, ""):  # run as a file: import envs_mjx from this checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from envs_mjx.layouts import get_layout
from envs_mjx.mjcf import PhysicsConfig, build_model, substeps_of

VARIANTS: dict[str, dict] = {
    "rk4 (SPEC)": dict(integrator="rk4", iterations=100, ls_iterations=50),
    "rk4 perturbed 1e-6 (chaos floor)": dict(integrator="rk4", iterations=100, ls_iterations=50),
    "euler": dict(integrator="euler", iterations=100, ls_iterations=50),
    "euler, eulerdamp off": dict(integrator="euler", iterations=100, ls_iterations=50, eulerdamp=False),
    "implicitfast": dict(integrator="implicitfast", iterations=100, ls_iterations=50),
    "euler, iterations 4 ls 8": dict(integrator="euler", iterations=4, ls_iterations=8),
    "rk4, iterations 4 ls 8": dict(integrator="rk4", iterations=4, ls_iterations=8),
    "rk4, iterations 10 ls 10": dict(integrator="rk4", iterations=10, ls_iterations=10),
    "rk4, iterations 10 ls 10, perturbed 1e-6 (chaos floor)": dict(integrator="rk4", iterations=10,
                                                                   ls_iterations=10),
    "rk4, iterations 10 ls 4": dict(integrator="rk4", iterations=10, ls_iterations=4),
    "rk4, iterations 2 ls 4": dict(integrator="rk4", iterations=2, ls_iterations=4),
    "euler, iterations 1 ls 4": dict(integrator="euler", iterations=1, ls_iterations=4),
    "euler, iterations 10 ls 10": dict(integrator="euler", iterations=10, ls_iterations=10),
    "euler, iterations 10 ls 10, perturbed 1e-6 (chaos floor)": dict(integrator="euler", iterations=10,
                                                                     ls_iterations=10),
    "euler, iterations 10 ls 6": dict(integrator="euler", iterations=10, ls_iterations=6),
    "euler, iterations 10 ls 4": dict(integrator="euler", iterations=10, ls_iterations=4),
    # Matmul precision (MJX backend). The envs trace the physics with full float32 dots
    # (matmul_precision="highest"); "jax-default matmuls" leaves JAX's default, which on
    # H100/H200 lets XLA run dots as TF32 (10-bit mantissa inputs), as the GPU runs did
    # before 2026-12-17; "tf32 matmuls" rounds every dot's inputs to TF32 (an emulation on
    # any backend: the upper bound of what TF32 can do to the physics).
    "euler, iterations 10 ls 10, jax-default matmuls": dict(integrator="euler", iterations=10,
                                                           ls_iterations=10, matmul_precision="default"),
    "euler, iterations 10 ls 10, tf32 matmuls": dict(integrator="euler", iterations=10,
                                                    ls_iterations=10),
    "rk4, iterations 10 ls 4, perturbed 1e-6 (chaos floor)": dict(integrator="rk4", iterations=10,
                                                                  ls_iterations=4),
    "rk4, iterations 10 ls 4, jax-default matmuls": dict(integrator="rk4", iterations=10, ls_iterations=4,
                                                        matmul_precision="default"),
    "rk4, iterations 10 ls 4, tf32 matmuls": dict(integrator="rk4", iterations=10, ls_iterations=4),
    "euler, iterations 10 ls 4, jax-default matmuls": dict(integrator="euler", iterations=10,
                                                          ls_iterations=4, matmul_precision="default"),
    "euler, iterations 10 ls 4, tf32 matmuls": dict(integrator="euler", iterations=10, ls_iterations=4),
    "euler, iterations 20 ls 10": dict(integrator="euler", iterations=20, ls_iterations=10),
    "euler, iter 4 ls 8, frictionless walls": dict(integrator="euler", iterations=4,
                                                   ls_iterations=8, frictionless_walls=True),
    "rk4, HIRO-literal contacts": dict(integrator="rk4", iterations=100, ls_iterations=50, contacts="hiro"),
    # The SPEC's contact softness, swapped: stiff (with a block) against soft (without).
    "euler, iterations 10 ls 10, solimp .995": dict(integrator="euler", iterations=10,
                                                   ls_iterations=10, solimp=".995 .995 .01"),
    "euler, iterations 10 ls 10, solimp .8": dict(integrator="euler", iterations=10,
                                                 ls_iterations=10, solimp=".8 .8 .01"),
    "rk4, solimp .995": dict(integrator="rk4", iterations=100, ls_iterations=50,
                             solimp=".995 .995 .01"),
    "rk4, solimp .8": dict(integrator="rk4", iterations=100, ls_iterations=50, solimp=".8 .8 .01"),
    # Contact margins (README: "Contact margins"): the envs' default puts HIRO's pair
    # margin on floor pairs only; "every geom" is the margin on every geom (pairs of 0.02,
    # which MJX's box colliders do not honour), as every run before 2026-12-22.
    "euler, iterations 10 ls 4, margins every geom": dict(integrator="euler", iterations=10,
                                                         ls_iterations=4, margins="every_geom"),
    "rk4, margins every geom": dict(integrator="rk4", iterations=100, ls_iterations=50,
                                    margins="every_geom"),
    "rk4, HIRO margins": dict(integrator="rk4", iterations=100, ls_iterations=50, margins="hiro"),
    "euler, iterations 10 ls 4, HIRO margins": dict(integrator="euler", iterations=10,
                                                   ls_iterations=4, margins="hiro"),
    # Plane-capsule contact frames (MJX backend; README: "Contact frames"): the envs' default
    # is C MuJoCo's; MJX's own turned each foot's friction pyramid, as every run before
    # 2026-12-23, and before 2026-12-22 with the margin on every geom too.
    "euler, iterations 10 ls 4, MJX's capsule frames": dict(integrator="euler", iterations=10,
                                                          ls_iterations=4, capsule_frames="mjx"),
    "euler, iterations 10 ls 4, MJX's capsule frames, margins every geom": dict(
        integrator="euler", iterations=10, ls_iterations=4, capsule_frames="mjx", margins="every_geom"),
    # Euler at a smaller step: 10 or 20 of 0.01 / 0.005 s per control step.
    "euler, iterations 10 ls 10, 10 substeps": dict(integrator="euler", iterations=10,
                                                   ls_iterations=10, substeps=10),
    "euler, iterations 10 ls 10, 20 substeps": dict(integrator="euler", iterations=10,
                                                   ls_iterations=10, substeps=20),
}


def starts(layout_name: str, batch: int, rng: np.random.Generator, spread: bool) -> np.ndarray:
    """(batch, 3) torso starts: the SPEC start, or spread uniformly over free cells."""
    layout = get_layout(layout_name)
    base = np.array([0.0, 0.0, 0.75 + layout.height_offset])
    if not spread:
        return np.tile(base, (batch, 1))
    free = [c for c in layout.cells_of(0) if layout.grid[c[0]][c[1]] != "M"]  # not in a block
    cells = [free[k] for k in rng.integers(len(free), size=batch)]
    xy = np.array([layout.cell_centre(*c) for c in cells]) + rng.uniform(-3, 3, (batch, 2))
    return np.concatenate([xy, np.full((batch, 1), base[2])], axis=1)


def random_torques(rng: np.random.Generator, batch: int, steps: int, kind: str) -> np.ndarray:
    """(batch, steps, 8) torques held for a control step: uniform in [-30, 30], or
    "bangbang", each motor at -30 or +30 (a saturated tanh actor's actions)."""
    torques = rng.uniform(-30, 30, (batch, steps, 8))
    if kind == "bangbang":
        return 30.0 * np.sign(torques)
    if kind != "uniform":
        raise ValueError(f"torques must be 'uniform' or 'bangbang', got {kind!r}")
    return torques


def rollout(
    model: mujoco.MjModel,
    start: np.ndarray,
    noise: np.ndarray,
    torques: np.ndarray,
    push: np.ndarray,
) -> dict[str, np.ndarray]:
    """One rollout; returns torso xyz per control step, upright flag, penetration."""
    data = mujoco.MjData(model)
    data.qpos[:15] = model.qpos0[:15] + noise
    data.qpos[:3] = start + noise[:3]
    data.qpos[3:7] /= np.linalg.norm(data.qpos[3:7])
    torso = model.body("torso").id
    xyz, upright, pen = [], [], 0.0
    for ctrl in torques:
        data.ctrl[:] = ctrl
        data.xfrc_applied[torso, :2] = push
        mujoco.mj_step(model, data, nstep=substeps_of(model))
        xyz.append(data.qpos[:3].copy())
        upright.append(data.xmat[torso][8] > 0)
        walls = [c.dist for c in data.contact[: data.ncon] if model.geom(c.geom2).name.startswith("wall")
                 or model.geom(c.geom1).name.startswith("wall")]
        pen = max([pen] + [-d for d in walls])
    return {"xyz": np.array(xyz), "upright": np.array(upright), "pen": np.array(pen)}


def round_to_tf32(x):
    """``x`` with each float32 rounded to TF32 (8-bit exponent, 10-bit mantissa; nearest,
    ties away from zero), the input format of NVIDIA tensor cores' float32 matmuls; other
    dtypes unchanged. A product of two TF32 numbers is exact in float32."""
    import jax.numpy as jnp
    from jax import lax

    if jnp.result_type(x) != jnp.float32:
        return x
    bits = lax.bitcast_convert_type(jnp.asarray(x), jnp.uint32)
    return lax.bitcast_convert_type((bits + jnp.uint32(0x1000)) & jnp.uint32(0xFFFFE000), jnp.float32)


@contextlib.contextmanager
def emulated_tf32_matmuls():
    """While tracing inside this block, every ``dot_general`` (jnp.dot, @, einsum, under
    jit and vmap) multiplies its inputs rounded to TF32 and accumulates in float32: what
    the GPU's TF32 mode does, on any backend, for every dot at once (XLA:GPU may run
    small dots without tensor cores, so this bounds TF32's effect from above)."""
    import jax
    from jax._src.lax import lax as lax_internal

    prim = lax_internal.dot_general_p
    bind = prim.bind

    def rounded_bind(lhs, rhs, **params):
        return bind(round_to_tf32(lhs), round_to_tf32(rhs), **params)

    # jnp.matmul, einsum and MJX's own jitted helpers cache their traces: clear them on
    # the way in and out, so neither side of the block reuses the other's dots
    jax.clear_caches()
    prim.bind = rounded_bind
    try:
        yield
    finally:
        del prim.bind  # back to Primitive.bind
        jax.clear_caches()


def matmul_precision(name: str):
    """The context a variant's MJX rollout is traced under, beside its env's own
    ``matmul_precision``: the TF32 emulation for the "tf32 matmuls" variants."""
    return emulated_tf32_matmuls() if "tf32 matmuls" in name else contextlib.nullcontext()


def run_variant(name, layout_name, overrides, starts_, noise, torques, pushes, perturb) -> dict:
    """All rollouts of one variant, stacked."""
    model = build_model(get_layout(layout_name), dataclasses.replace(PhysicsConfig(), **overrides))
    outs = [
        rollout(model, s + perturb, n, t, p)
        for s, n, t, p in zip(starts_, noise, torques, pushes, strict=True)
    ]
    return {k: np.stack([o[k] for o in outs]) for k in outs[0]}


def run_variant_mjx(layout_name, overrides, starts_, noise, torques, pushes, perturb,
                    precision=None) -> dict:
    """The same rollouts as :func:`run_variant`, stepped by MJX (jit of vmap of a scan),
    traced under ``precision`` (:func:`matmul_precision`; None: no context)."""
    import jax
    import jax.numpy as jnp
    from mujoco import mjx

    import envs_mjx
    from envs_mjx.ant_maze import physics_context

    env = envs_mjx.make(layout_name, **overrides)
    m, mx, n = env.mj_model, env.mjx_model, env.n_frames
    torso = m.body("torso").id
    wall = jnp.array([m.geom(i).name.startswith("wall") for i in range(m.ngeom)])

    def one(start, nz, seq, push):
        qpos = jnp.asarray(m.qpos0).at[:15].add(nz).at[:3].set(start + nz[:3])
        qpos = qpos.at[3:7].set(qpos[3:7] / jnp.linalg.norm(qpos[3:7]))
        xfrc = jnp.zeros((m.nbody, 6)).at[torso, :2].set(push)
        d = mjx.make_data(mx).replace(qpos=qpos, xfrc_applied=xfrc)

        def control_step(d, ctrl):
            with physics_context(env.config):
                d = jax.lax.fori_loop(0, n, lambda _, d: mjx.step(mx, d), d.replace(ctrl=ctrl))
            c = d._impl.contact
            on_wall = wall[c.geom[:, 0]] | wall[c.geom[:, 1]]
            pen = jnp.max(jnp.where(on_wall, -c.dist, 0.0), initial=0.0)
            return d, (d.qpos[:3], d.xmat[torso, 2, 2] > 0, pen)

        _, (xyz, upright, pen) = jax.lax.scan(control_step, d, seq)
        return xyz, upright, pen.max()

    f = jax.jit(jax.vmap(one))
    args = [jnp.asarray(x, jnp.float32) for x in (starts_ + perturb, noise, torques, pushes)]
    with precision or contextlib.nullcontext():  # entered around the trace: the dots are fixed when jit traces
        xyz, upright, pen = f(*args)
    return {"xyz": np.asarray(xyz), "upright": np.asarray(upright), "pen": np.asarray(pen)}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="antmaze")
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--push", type=float, default=0.0, help="torso push (N), random direction")
    p.add_argument("--spread", action="store_true", help="start anywhere in free space")
    p.add_argument("--start", type=float, nargs=2, metavar=("X", "Y"),
                   help="start every torso here instead (e.g. 0 1.5: facing AntPush's block)")
    p.add_argument("--push-angle", type=float, metavar="DEG",
                   help="push every torso this way (90: north) instead of a random direction")
    p.add_argument("--variants", default=";".join(VARIANTS), help="';'-separated")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--torques", choices=("uniform", "bangbang"), default="uniform",
                   help="random torques uniform in [-30, 30], or each at -30 or +30 (the "
                        "saturated actions a tanh actor often settles on)")
    p.add_argument("--backend", choices=("c", "mjx"), default="c",
                   help="step the rollouts with C MuJoCo or with MJX (the env's model)")
    a = p.parse_args(argv)
    names = a.variants.split(";")
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:  # before any rollout runs
        p.error(f"unknown variants {unknown}; known: {list(VARIANTS)}")
    if a.backend == "c" and any("matmuls" in n for n in names):
        p.error("the matmul-precision variants need --backend mjx (C MuJoCo is float64)")
    rng = np.random.default_rng(a.seed)
    starts_ = starts(a.env, a.batch, rng, a.spread)
    if a.start is not None:
        starts_[:, :2] = a.start
    noise = rng.uniform(-0.1, 0.1, (a.batch, 15))
    torques = random_torques(rng, a.batch, a.steps, a.torques)
    angle = rng.uniform(0, 2 * np.pi, a.batch)
    if a.push_angle is not None:
        angle = np.full(a.batch, np.deg2rad(a.push_angle))
    pushes = a.push * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    results = {}
    for name in names:
        perturb = 1e-6 if "perturbed" in name else 0.0
        if a.backend == "mjx":
            results[name] = run_variant_mjx(a.env, VARIANTS[name], starts_, noise, torques, pushes,
                                            perturb, matmul_precision(name))
        else:
            results[name] = run_variant(name, a.env, VARIANTS[name], starts_, noise, torques, pushes, perturb)
    ref = results[names[0]]
    marks = sorted({min(100, a.steps), a.steps})
    import jax

    where = f"start {tuple(a.start)}" if a.start is not None else f"spread {a.spread}"
    towards = f" towards {a.push_angle} deg" if a.push_angle is not None else ""
    print(f"{a.env}, batch {a.batch}, {a.steps} control steps, push {a.push} N{towards}, {where}, "
          f"torques {a.torques}, backend {a.backend}"
          + (f" on {jax.devices()[0].device_kind}" if a.backend == "mjx" else ""))
    cols = [f"xy RMS diff @{m}" for m in marks] + [
        "z RMS diff (all t)", "mean z", "mean |dxy| end", "upside-down frac ± SEM", "max wall pen."]
    print("| variant | " + " | ".join(cols) + " |")
    print("|---" * (len(cols) + 1) + "|")
    for name, r in results.items():
        dxy = [np.sqrt(np.mean(np.sum((r["xyz"][:, m - 1, :2] - ref["xyz"][:, m - 1, :2]) ** 2, -1))) for m in marks]
        dz = np.sqrt(np.mean((r["xyz"][..., 2] - ref["xyz"][..., 2]) ** 2))
        disp = np.mean(np.linalg.norm(r["xyz"][:, -1, :2] - starts_[:, :2], axis=-1))
        vals = dxy + [dz, r["xyz"][..., 2].mean(), disp, 1 - r["upright"].mean(), r["pen"].max()]
        cells = [f"{v:.3f}" for v in vals]
        per_rollout = 1 - r["upright"].mean(axis=1)  # rollouts are the independent samples
        sem = per_rollout.std(ddof=1) / np.sqrt(len(per_rollout)) if len(per_rollout) > 1 else 0.0
        cells[-2] += f" ± {sem:.3f}"
        print(f"| {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
