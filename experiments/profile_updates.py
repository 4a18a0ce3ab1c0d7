"""Where a gradient step's time goes on the device, and what unrolling its scan buys.

A run's learning steps are three ``lax.scan`` loops per manager period (worker TD3,
manager TD3 with the off-policy correction, MDN), run for every member at once. On a GPU
a small step can be bound by the kernels it launches and the loop's trip back to the
host rather than by its arithmetic. This script, for a sweep file's population (the very
shapes a GPU row runs, buffers filled with random rows):

1. times ``--periods`` periods' worth of each part under each ``--variants`` entry (a
   ``TrainConfig`` change a run could make: ``update_unroll``, ``worker_batch_size``, ...),
   us per gradient step and s per epoch;
2. with ``--trace``, records one call of each part under each variant with
   ``jax.profiler`` and sums the device's kernel events: kernels per gradient step,
   kernel time against wall time per step (the gap is launch overhead and host waits),
   and, for the first variant, the costliest kernels by name.

Prints markdown tables; writes them to --out.

    python experiments/profile_updates.py --env antpush \
        --sweep experiments/sweeps/table1_fast_blocks_ls4_gpu.yaml --trace \
        --variants "update_unroll=1;update_unroll=4;update_unroll=16"
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import datetime
import gzip
import json
import os
import re
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import yaml

from s3jax.config import TrainConfig, stack_hypers
from s3jax.sweep import load_sweep
from s3jax.train import make_train

PARTS = ("worker", "manager", "mdn")


def filled(buffer, key):
    """The buffer with every row random (normal floats; zeros elsewhere) and full."""
    leaves, tree = jax.tree.flatten(buffer.data)
    keys = jax.random.split(key, len(leaves))
    data = [jax.random.normal(k, x.shape, x.dtype) if jnp.issubdtype(x.dtype, jnp.floating)
            else x for k, x in zip(keys, leaves, strict=True)]
    return buffer.replace(data=jax.tree.unflatten(tree, data),
                          size=jnp.full_like(buffer.size, buffer.capacity))


def part_program(trainer, part: str, periods: int):
    """``jit(vmap(member))``: ``periods`` calls of one learning step, as an epoch makes them."""
    def step(agent, ts, key, hyper):
        if part == "worker":
            return trainer.update_worker(agent, ts.worker_buffer, key, hyper, 0)[0]
        if part == "manager":
            return trainer.update_manager(agent, ts.manager_buffer, key, hyper, 0)[0]
        return trainer.update_mdn(agent, ts.manager_buffer, key, hyper)[0]

    def member(ts, key, hyper):
        body = lambda a, k: (step(a, ts, k, hyper), ())  # noqa: E731
        return jax.lax.scan(body, ts.agent, jax.random.split(key, periods))[0]

    return jax.jit(jax.vmap(member))


def steps_per_period(config: TrainConfig, part: str) -> int:
    return {"worker": config.worker_updates_per_period(),
            "manager": config.manager_updates_per_period(),
            "mdn": config.mdn_updates_per_period()}[part]


def best_of(fn, args, repeats: int) -> tuple[float, float]:
    """(seconds of the first call, compile included; best of ``repeats`` later calls)."""
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return first, best


def device_events(trace_dir: str) -> list[dict]:
    """Complete events on the accelerator's streams of the newest trace under ``trace_dir``
    (on a CPU-only machine, the XLA ops of the host's threads)."""
    files = sorted(Path(trace_dir).glob("plugins/profile/*/*.trace.json.gz"),
                   key=os.path.getmtime)
    events = json.load(gzip.open(files[-1]))["traceEvents"]
    procs = {e["pid"]: e["args"]["name"] for e in events
             if e.get("ph") == "M" and e.get("name") == "process_name"}
    device = {pid for pid, name in procs.items() if "/device:" in name}
    if device:
        return [e for e in events if e.get("pid") in device and "dur" in e]
    return [e for e in events if "dur" in e and not e["name"].startswith(("$", "end: "))
            and e["name"][:1].islower()]


def busy_us(events: list[dict]) -> float:
    """Microseconds in which at least one event runs (the union of their intervals)."""
    total, end = 0.0, -float("inf")
    for start, stop in sorted((e["ts"], e["ts"] + e["dur"]) for e in events):
        if stop > end:
            total += stop - max(start, end)
            end = stop
    return total


def kernel_family(name: str) -> str:
    """A kernel's name without its numeric suffixes (``loop_add_fusion.12`` -> ``loop_add_fusion``)."""
    return re.sub(r"([._]\d+)+$", "", name)


def parse_variants(text: str) -> list[dict]:
    """``"update_unroll=4;worker_batch_size=1280,update_unroll=4"`` -> a list of field dicts
    (YAML values; an empty entry is the sweep's config unchanged)."""
    variants = []
    for entry in text.split(";"):
        fields = {}
        for item in filter(None, (x.strip() for x in entry.split(","))):
            name, sep, value = (x.strip() for x in item.partition("="))
            if not sep or name not in {f.name for f in dataclasses.fields(TrainConfig)}:
                raise ValueError(f"variant {entry!r}: {item!r} is not FIELD=VALUE of a "
                                 "TrainConfig field")
            fields[name] = yaml.safe_load(value)
        variants.append(fields)
    return variants


def label(fields: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in fields.items()) or "as the sweep"


def trace_summary(fn, args, grad_steps: int, wall_s: float, top: int) -> list[str]:
    with tempfile.TemporaryDirectory() as d:
        with jax.profiler.trace(d):
            jax.block_until_ready(fn(*args))
        events = device_events(d)
    if not events:
        return ["(the trace had no device events)"]
    span = max(e["ts"] + e["dur"] for e in events) - min(e["ts"] for e in events)
    kernel = sum(e["dur"] for e in events)
    lines = [
        f"{len(events) / grad_steps:.1f} device events per gradient step; per step "
        f"{kernel / grad_steps:.1f} us of kernel time, {busy_us(events) / grad_steps:.1f} us "
        f"busy, {span / grad_steps:.1f} us from first to last event, "
        f"{wall_s * 1e6 / grad_steps:.1f} us wall (untraced call).",
        "",
        "| kernel | count per step | us per step | share of kernel time |",
        "|---|---|---|---|",
    ]
    fam_time, fam_count = collections.Counter(), collections.Counter()
    for e in events:
        fam_time[kernel_family(e["name"])] += e["dur"]
        fam_count[kernel_family(e["name"])] += 1
    for name, t in fam_time.most_common(top):
        lines.append(f"| `{name[:70]}` | {fam_count[name] / grad_steps:.1f} | "
                     f"{t / grad_steps:.1f} | {t / kernel:.1%} |")
    return lines


def main(argv: list[str] | None = None) -> str:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="antpush")
    p.add_argument("--sweep", required=True, help="YAML file (see s3jax/sweep.py)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="override the sweep file, as experiments/sweep.py --set")
    p.add_argument("--variants", default="update_unroll=1;update_unroll=4;update_unroll=16",
                   help="';'-separated config changes, each 'FIELD=VALUE[,FIELD=VALUE]'")
    p.add_argument("--parts", default=",".join(PARTS))
    p.add_argument("--periods", type=int, default=5,
                   help="manager periods of updates per timed call (an epoch has T / c)")
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--trace", action="store_true", help="profile each part and variant")
    p.add_argument("--top", type=int, default=10, help="kernels listed per traced part")
    p.add_argument("--out", default=None, help="also write the tables here")
    a = p.parse_args(argv)
    parts = a.parts.split(",")
    unknown = sorted(set(parts) - set(PARTS))
    if unknown or a.periods < 1 or a.repeats < 1:
        p.error(f"parts must be among {PARTS} (got {unknown or parts}); periods and repeats "
                "must be >= 1")
    pop = load_sweep(a.sweep, TrainConfig(env=a.env), a.set)[0]
    try:
        variants = parse_variants(a.variants)
        configs = [dataclasses.replace(pop.config, **v) for v in variants]
        for config in configs:
            config.validate()
    except (ValueError, TypeError) as err:
        p.error(str(err))
    hypers = stack_hypers(pop.hypers)
    members = len(pop.labels)
    device = jax.devices()[0]
    lines = [
        f"{a.env}, {a.sweep} ({members} members, {pop.config.num_envs} envs each), "
        f"{device.platform} ({device.device_kind}), jax {jax.__version__}, "
        f"{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC; --set "
        f"{' '.join(a.set) or 'none'}; {a.periods} periods a call, best of {a.repeats}",
        "",
        "| part | variant | steps per period | compile + first call s | "
        "us per gradient step | s per epoch |",
        "|---|---|---|---|---|---|",
    ]
    print("\n".join(lines), flush=True)
    keys = jax.random.split(jax.random.PRNGKey(2), members)
    traces = []
    for v, (fields, config) in enumerate(zip(variants, configs, strict=True)):
        trainer = make_train(config)
        periods_per_epoch = trainer.env.episode_length // config.manager_period
        state = trainer.init_population(jnp.stack([jax.random.PRNGKey(s) for s in pop.seeds]),
                                        hypers)
        kw, km = jax.random.split(jax.random.PRNGKey(1))
        state = state.replace(
            worker_buffer=jax.vmap(filled)(state.worker_buffer, jax.random.split(kw, members)),
            manager_buffer=jax.vmap(filled)(state.manager_buffer, jax.random.split(km, members)))
        for part in parts:
            fn = part_program(trainer, part, a.periods)
            first, best = best_of(fn, (state, keys, hypers), a.repeats)
            n = steps_per_period(config, part) * a.periods
            lines.append(f"| {part} | {label(fields)} | {steps_per_period(config, part)} | "
                         f"{first:.1f} | {best / n * 1e6:.0f} | "
                         f"{best / a.periods * periods_per_epoch:.2f} |")
            print(lines[-1], flush=True)
            if a.trace:
                summary = trace_summary(fn, (state, keys, hypers), n, best, a.top)
                block = ["", f"**{part}**, {label(fields)}: one traced call of {n} gradient "
                         f"steps for the {members} members:", ""]
                block += summary if v == 0 else summary[:1]
                traces += block
                print("\n".join(block), flush=True)
    lines += traces
    text = "\n".join(lines) + "\n"
    if a.out:
        Path(a.out).write_text(text)
    return text


if __name__ == "__main__":
    main()
