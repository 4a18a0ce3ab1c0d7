"""Compile time of a run's two programs, one after the other against overlapped.

``run_population`` compiles the epoch and the evaluation before the first epoch with
``_Clock.compile_ahead``: each program compiles in a thread while the next one is
traced, since XLA's compile releases the GIL. This times that against tracing and
compiling them one after the other, for a sweep file's population (so the very programs
a GPU row compiles), with XLA's persistent cache off and JAX's in-memory caches cleared
before every trial. Prints a markdown table; writes it to --out.

    python experiments/bench_compile.py --env antfall \
        --sweep experiments/sweeps/table1_fast_blocks_rk4_gpu.yaml --repeats 2
"""

from __future__ import annotations

import argparse
import datetime
import os
import time

import jax
import jax.numpy as jnp

from s3jax.config import TrainConfig, stack_hypers
from s3jax.run import _Clock
from s3jax.sweep import load_sweep
from s3jax.train import make_train


def programs(trainer, state, hypers, keys) -> dict[str, tuple]:
    return {
        "epoch": (trainer.epoch_population, (state, hypers, 0)),
        "evaluation": (trainer.evaluate_population, (state, keys, hypers)),
    }


def sequential_s(progs: dict[str, tuple]) -> dict[str, float]:
    """Trace and compile each program afresh, one after the other."""
    jax.clear_caches()
    times = {}
    for name, (jitted, args) in progs.items():
        t0 = time.time()
        jitted.lower(*args).compile()
        times[name] = time.time() - t0
    return {**times, "wall": sum(times.values())}


def overlapped_s(progs: dict[str, tuple]) -> dict[str, float]:
    """Trace and compile each program afresh as a run does (``_Clock.compile_ahead``)."""
    jax.clear_caches()
    clock = _Clock(budget_s=None)
    clock.compile_ahead(progs)
    return {**clock.compile, "wall": clock.compile_wall_s}


def main(argv: list[str] | None = None) -> str:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="antfall")
    p.add_argument("--sweep", required=True, help="YAML file (see s3jax/sweep.py)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="override the sweep file, as experiments/sweep.py --set")
    p.add_argument("--repeats", type=int, default=1, help="trials of each mode, alternated")
    p.add_argument("--out", default=None, help="also write the table here")
    a = p.parse_args(argv)
    if a.repeats < 1:
        p.error("--repeats must be at least 1")
    pop = load_sweep(a.sweep, TrainConfig(env=a.env), a.set)[0]
    cache_was = jax.config.jax_enable_compilation_cache
    jax.config.update("jax_enable_compilation_cache", False)  # real compiles to time
    try:
        return _bench(a, pop)
    finally:
        jax.config.update("jax_enable_compilation_cache", cache_was)


def _bench(a: argparse.Namespace, pop) -> str:
    trainer = make_train(pop.config)
    hypers = stack_hypers(pop.hypers)
    state = trainer.init_population(jnp.stack([jax.random.PRNGKey(s) for s in pop.seeds]),
                                    hypers)
    keys = jax.random.split(jax.random.PRNGKey(0), len(pop.seeds))
    progs = programs(trainer, state, hypers, keys)
    device = jax.devices()[0]
    lines = [
        f"{a.env}, {a.sweep} ({len(pop.labels)} members, {pop.config.num_envs} envs each), "
        f"{device.platform} ({device.device_kind}), jax {jax.__version__}, "
        f"{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC; "
        f"--set {' '.join(a.set) or 'none'}; XLA_FLAGS={os.environ.get('XLA_FLAGS') or 'none'}",
        "",
        "| compiles | trial | epoch s | evaluation s | wall s |",
        "|---|---|---|---|---|",
    ]
    for trial in range(a.repeats):
        for mode, fn in (("one after the other", sequential_s), ("overlapped", overlapped_s)):
            t = fn(progs)
            lines.append(f"| {mode} | {trial} | {t['epoch']:.1f} | {t['evaluation']:.1f} | "
                         f"{t['wall']:.1f} |")
            print(lines[-1], flush=True)
    text = "\n".join(lines) + "\n"
    print(text)
    if a.out:
        with open(a.out, "w") as f:
            f.write(text)
    return text


if __name__ == "__main__":
    main()
