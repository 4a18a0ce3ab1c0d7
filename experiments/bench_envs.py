"""Throughput of the envs_mjx Ant tasks against Brax's plain MJX `ant` (the yardstick).

For each env and batch size: compile time and steady-state control / physics steps per
second of `jit(vmap(lax.scan(env.step)))` over `--steps` control steps of random
actions. A batch that runs out of memory ends that env's sweep. Prints a markdown
table and appends it to --out, its header naming the settings (overrides and any
XLA_FLAGS), so a probe's rows of several settings collect in one file. Each row goes to
--out as soon as it is measured, so a device call cut short still brings back the rows
it reached (2026-12-24: a cut yardstick call returned nothing).

    python -m experiments.bench_envs --batch-sizes 1,16,128 --steps 20 --out bench.md
    python -m experiments.bench_envs --override iterations=1 --override frictionless_walls=true
    python -m experiments.bench_envs --envs "" --ant-solver 10/10 --batch-sizes 8192

The yardstick is light on two counts: Brax runs its ant's Newton solver for 1 iteration
and 4 line-search steps (these tasks: 10 / 10 by default), and only its 4 foot spheres
collide (these tasks: 54-109 contacts). ``--ant-solver I/L`` gives the ant this
project's solver caps, so the ratio at the same solver is the contacts' share.
"""

from __future__ import annotations

import argparse
import ast
import datetime
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import brax.envs
import jax
import jax.numpy as jnp

if __package__ in (None, ""):  # run as a file: import envs_mjx from this checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import envs_mjx

DEFAULT_ENVS = "antmaze,antpush,antfall"
YARDSTICK = "ant (brax mjx)"


def parse_override(text: str) -> tuple[str, object]:
    """'key=value' -> (key, python value); bare words stay strings, true/false are bools."""
    key, value = text.split("=", 1)
    lowered = value.lower()
    if lowered in ("true", "false"):
        return key, lowered == "true"
    try:
        return key, ast.literal_eval(value)
    except (ValueError, SyntaxError):
        return key, value


def parse_solver(text: str) -> tuple[int, int]:
    """'I/L' -> (Newton iterations, line-search iterations), both positive."""
    try:
        iterations, ls_iterations = (int(v) for v in text.split("/"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected ITERATIONS/LS_ITERATIONS, e.g. 10/10, got {text!r}") from None
    if iterations < 1 or ls_iterations < 1:
        raise argparse.ArgumentTypeError(f"solver iterations must be positive, got {text!r}")
    return iterations, ls_iterations


def make_env(name: str, overrides: dict, ant_solver: tuple[int, int] | None = None
             ) -> tuple[object, int, float]:
    """(env, physics steps per control step, action limit) for a bench entry; the
    overrides are the tasks', ``ant_solver`` (iterations, line search) the yardstick's."""
    if name == YARDSTICK:
        env = brax.envs.get_environment("ant", backend="mjx")
        if ant_solver is not None:
            env.sys = env.sys.tree_replace(
                {"opt.iterations": ant_solver[0], "opt.ls_iterations": ant_solver[1]})
        return env, int(env._n_frames), 1.0
    env = envs_mjx.make(name, **overrides)
    return env, env.n_frames, env.action_limit


def rollout_fn(env, steps: int, action_limit: float):
    """jit(vmap) of a scan of `steps` control steps under uniform random actions."""

    def one(state, key):
        def body(carry, k):
            a = jax.random.uniform(k, (env.action_size,), minval=-action_limit, maxval=action_limit)
            return env.step(carry, a), ()

        state, _ = jax.lax.scan(body, state, jax.random.split(key, steps))
        return state

    return jax.jit(jax.vmap(one))


def bench_one(env, n_frames: int, action_limit: float, batch: int, steps: int, repeats: int) -> dict:
    """Compile time and steps/s of one env at one batch size."""
    keys = jax.random.split(jax.random.PRNGKey(0), batch)
    state = jax.jit(jax.vmap(env.reset))(keys)
    fn = rollout_fn(env, steps, action_limit)
    t0 = time.perf_counter()
    compiled = fn.lower(state, keys).compile()
    compile_s = time.perf_counter() - t0
    state = jax.block_until_ready(compiled(state, keys))  # warm-up
    t0 = time.perf_counter()
    for r in range(repeats):
        state = compiled(state, jax.random.split(jax.random.PRNGKey(r + 1), batch))
    jax.block_until_ready(state.obs)
    seconds = (time.perf_counter() - t0) / repeats
    assert bool(jnp.all(jnp.isfinite(state.obs))), "non-finite observations"
    control = batch * steps / seconds
    return {"compile_s": compile_s, "call_s": seconds, "control": control, "physics": control * n_frames}


def is_oom(err: Exception) -> bool:
    text = str(err).lower()
    return "resource_exhausted" in text or "out of memory" in text


def run(names: list[str], batches: list[int], steps: int, repeats: int, overrides: dict,
        ant_solver: tuple[int, int] | None = None,
        on_row: Callable[[dict, list[dict]], None] | None = None) -> list[dict]:
    """Bench rows (one per env and batch), each passed to ``on_row`` with the rows so far
    as soon as it is measured; an env's sweep stops at its first OOM."""
    rows = []
    for name in names:
        env, n_frames, limit = make_env(name, overrides, ant_solver)
        for batch in batches:
            try:
                res = bench_one(env, n_frames, limit, batch, steps, repeats)
                row = {"env": name, "batch": batch, "oom": False, **res}
            except Exception as err:  # noqa: BLE001 - only OOM ends a sweep quietly
                if not is_oom(err):
                    raise
                row = {"env": name, "batch": batch, "oom": True}
            rows.append(row)
            if on_row is not None:
                on_row(row, rows)
            if row["oom"]:
                break
            print(f"{name} batch {batch}: {res['physics']:.0f} physics steps/s", flush=True)
    return rows


COLUMNS = ("| env | batch | control steps/s | physics steps/s | s per call | compile s | vs ant |\n"
           "|---|---|---|---|---|---|---|")


def row_line(r: dict, ant: dict[int, dict]) -> str:
    """One table row; ``ant`` maps batch size to the yardstick's row, the ratio's base."""
    if r["oom"]:
        return f"| {r['env']} | {r['batch']} | out of memory | | | | |"
    ratio = (f"{r['physics'] / ant[r['batch']]['physics']:.2f}" if r["batch"] in ant
             else "no yardstick")
    return (f"| {r['env']} | {r['batch']} | {r['control']:,.0f} | {r['physics']:,.0f} | "
            f"{r['call_s']:.3f} | {r['compile_s']:.1f} | {ratio} |")


def yardstick_rows(rows: list[dict]) -> dict[int, dict]:
    """The yardstick's measured rows by batch size (the ratio's bases)."""
    return {r["batch"]: r for r in rows if r["env"] == YARDSTICK and not r["oom"]}


def table(rows: list[dict], header: str) -> str:
    """Markdown table with the maze/ant physics-throughput ratio at each batch."""
    ant = yardstick_rows(rows)
    return "\n".join([header, "", COLUMNS, *(row_line(r, ant) for r in rows)]) + "\n"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", default=DEFAULT_ENVS,
                   help="comma-separated envs_mjx names ('' for the yardstick alone)")
    p.add_argument("--batch-sizes", default="1,16,128,1024,4096,16384")
    p.add_argument("--steps", type=int, default=100, help="control steps per timed call")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--override", action="append", default=[], help="config key=value")
    p.add_argument("--no-yardstick", action="store_true", help="skip Brax's MJX ant")
    p.add_argument("--ant-solver", type=parse_solver, default=None, metavar="I/L",
                   help="the yardstick's Newton and line-search iterations (Brax's: 1/4)")
    p.add_argument("--out", default=None, help="also append the table to this file")
    a = p.parse_args()
    overrides = dict(parse_override(o) for o in a.override)
    tasks = [name for name in a.envs.split(",") if name]
    if a.no_yardstick and a.ant_solver is not None:
        p.error("--ant-solver sets the yardstick's solver; --no-yardstick leaves it out")
    if not tasks and a.no_yardstick:
        p.error("nothing to bench: no --envs and --no-yardstick")
    unknown = sorted(set(tasks) - set(envs_mjx.REGISTRY))
    if unknown:  # before the yardstick's compile, not after it
        p.error(f"unknown envs {unknown}; valid names: {sorted(envs_mjx.REGISTRY)}")
    names = ([] if a.no_yardstick else [YARDSTICK]) + tasks  # a cut run keeps it
    batches = [int(b) for b in a.batch_sizes.split(",")]
    device = jax.devices()[0]
    header = (
        f"{datetime.date.today()}, {device.platform} ({device.device_kind}), jax {jax.__version__}, "
        f"{a.steps} control steps per call, overrides {overrides or 'none'}"
        + (f", the ant's solver {a.ant_solver[0]}/{a.ant_solver[1]}" if a.ant_solver else "")
        + (f", XLA_FLAGS {os.environ['XLA_FLAGS']}" if os.environ.get("XLA_FLAGS") else "")
    )
    on_row = None
    if a.out is not None:
        with open(a.out, "a") as f:
            f.write(f"{header}\n\n{COLUMNS}\n")

        def on_row(row: dict, so_far: list[dict]) -> None:
            with open(a.out, "a") as f:
                f.write(row_line(row, yardstick_rows(so_far)) + "\n")

    rows = run(names, batches, a.steps, a.repeats, overrides, a.ant_solver, on_row=on_row)
    print(table(rows, header))
    if a.out is not None:
        with open(a.out, "a") as f:
            f.write("\n")


if __name__ == "__main__":
    main()
