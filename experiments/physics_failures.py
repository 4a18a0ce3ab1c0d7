"""How often the Ant tasks' MJX physics diverges under random torques.

An env step whose physics goes inf/NaN (or past C MuJoCo's 1e10) is undone by the env
and reported as ``physics_failed`` (``envs_mjx.ant_maze.hold_on_failure``). This counts
those steps: for each task and torque kind, ``--envs`` batched envs run whole episodes
from reset (one jitted ``lax.scan`` of ``--steps`` control steps an episode) until
``--seconds`` of run have passed, and a markdown row reports the failed steps, the envs
with at least one, the share of ants on their back at the episodes' ends and the control
steps/s. Torques are drawn afresh each control step, ``uniform`` in +-30 or ``bangbang``
(+-30 by a random sign: the harshest the actuators allow); the kind is traced, so each
task compiles once. Each row goes to ``--out`` as soon as it is measured.

    python experiments/physics_failures.py --tasks antpush,antfall --envs 8192 --seconds 90 \\
        --override ls_iterations=4 --out physics_failures.md

``--inject-nan K`` gives env 0 NaN torques at control step K of every episode, so the
count can be checked: exactly one failed step per episode.
"""

from __future__ import annotations

import argparse
import datetime
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import jax
import jax.numpy as jnp

if __package__ in (None, ""):  # run as a file: import envs_mjx from this checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import envs_mjx
from experiments.bench_envs import parse_override

TORQUES = ("uniform", "bangbang")


def make_episode(env, n: int, steps: int, inject_nan: int | None):
    """``episode(key, bangbang) -> (failed steps, envs with a failure, flipped share,
    all observations finite)`` for ``n`` envs of ``steps`` control steps."""
    limit = env.action_limit

    def episode(key: jax.Array, bangbang: jax.Array):
        k_reset, k_act = jax.random.split(key)
        state = jax.vmap(env.reset)(jax.random.split(k_reset, n))

        def step(state, xs):
            k, t = xs
            u = jax.random.uniform(k, (n, env.action_size), minval=-1.0, maxval=1.0)
            action = limit * jnp.where(bangbang, jnp.sign(u), u)
            if inject_nan is not None:
                action = action.at[0].set(jnp.where(t == inject_nan, jnp.nan, action[0]))
            state = jax.vmap(env.step)(state, action)
            return state, (state.metrics["physics_failed"], jnp.all(jnp.isfinite(state.obs)))

        state, (failed, finite) = jax.lax.scan(
            step, state, (jax.random.split(k_act, steps), jnp.arange(steps)))
        return (failed.sum(), jnp.any(failed > 0, axis=0).sum(),
                (state.metrics["upright"] < 0).mean(), jnp.all(finite))

    return jax.jit(episode)


def measure(task: str, overrides: dict, n: int, steps: int, seconds: float, seed: int,
            inject_nan: int | None = None) -> Iterator[dict]:
    """One row per torque kind, as each is measured: episodes of ``task`` until
    ``seconds`` of run each."""
    env = envs_mjx.make(task, **overrides)
    episode = make_episode(env, n, steps, inject_nan)
    key = jax.random.PRNGKey(seed)
    t0 = time.time()
    compiled = episode.lower(key, jnp.asarray(False)).compile()
    compile_s = time.time() - t0
    for kind in TORQUES:
        bangbang = jnp.asarray(kind == "bangbang")
        episodes = failed = envs_failed = 0
        flipped, finite, run_s = [], True, 0.0
        while run_s < seconds or episodes == 0:
            key, k = jax.random.split(key)
            t1 = time.time()
            f, e, flip, ok = jax.device_get(compiled(k, bangbang))
            run_s += time.time() - t1
            episodes += 1
            failed, envs_failed = failed + int(f), envs_failed + int(e)
            flipped.append(float(flip))
            finite = finite and bool(ok)
        yield {
            "task": task, "torques": kind, "envs": n, "episodes": episodes,
            "control_steps": episodes * n * steps, "failed_steps": failed,
            "envs_with_failure": envs_failed, "flipped_end": sum(flipped) / len(flipped),
            "obs_finite": finite, "compile_s": compile_s, "run_s": run_s,
            "steps_per_s": episodes * n * steps / run_s,
        }


HEADER = ("| task | torques | envs | episodes | control steps | failed steps | env-episodes "
          "with a failure | on its back at the end | observations finite | compile s | "
          "control steps/s |\n|---|---|---|---|---|---|---|---|---|---|---|")


def row_text(r: dict) -> str:
    return (f"| {r['task']} | {r['torques']} | {r['envs']:,} | {r['episodes']} | "
            f"{r['control_steps']:,} | {r['failed_steps']:,} | {r['envs_with_failure']:,} | "
            f"{r['flipped_end']:.3f} | {'yes' if r['obs_finite'] else 'NO'} | "
            f"{r['compile_s']:.1f} | {r['steps_per_s']:,.0f} |")


def main(argv: list[str] | None = None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", default="antpush,antfall")
    p.add_argument("--envs", type=int, default=1024)
    p.add_argument("--steps", type=int, default=500, help="control steps an episode")
    p.add_argument("--seconds", type=float, default=60.0, help="run time per task and torque kind")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--override", action="append", default=[], metavar="KEY=VALUE",
                   help="an envs_mjx PhysicsConfig field, e.g. ls_iterations=4")
    p.add_argument("--inject-nan", type=int, metavar="K",
                   help="NaN torques for env 0 at control step K of every episode")
    p.add_argument("--out", type=Path, help="append the table here, row by row")
    args = p.parse_args(argv)
    tasks = [t for t in args.tasks.split(",") if t]
    for t in tasks:
        if t not in envs_mjx.REGISTRY or t == "pointmaze":
            raise SystemExit(f"unknown Ant task {t!r}; valid: antmaze, antpush, antfall")
    if args.envs < 1 or args.steps < 1:
        raise SystemExit("--envs and --steps must be positive")
    if args.inject_nan is not None and not 0 <= args.inject_nan < args.steps:
        raise SystemExit(f"--inject-nan must be a control step in [0, {args.steps})")
    overrides = dict(parse_override(o) for o in args.override)
    envs_mjx.config_of(tasks[0], **overrides)  # a bad override fails before compiling
    device = jax.devices()[0]
    title = (f"\n{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC, "
             f"{getattr(device, 'device_kind', device.platform)}, overrides {overrides or 'none'}, "
             f"{args.steps} control steps an episode, seed {args.seed}\n\n{HEADER}")
    print(title, flush=True)
    if args.out:
        with open(args.out, "a") as f:
            f.write(title + "\n")
    rows = []
    for task in tasks:
        for r in measure(task, overrides, args.envs, args.steps, args.seconds, args.seed,
                         args.inject_nan):
            rows.append(r)
            print(row_text(r), flush=True)
            if args.out:
                with open(args.out, "a") as f:
                    f.write(row_text(r) + "\n")
    return rows


if __name__ == "__main__":
    main()
