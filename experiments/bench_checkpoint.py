"""Checkpoint write and read times of a sweep file's population, buffers full of noise.

A run's evaluated save writes its latest checkpoint (replay buffers included, unless
``--no-buffers``) and offers the same epoch to the best manager, which since
2026-12-21 holds everything but the buffers (``s3jax/checkpoint.py``). This times that
save against the earlier one, buffers in both, and a restore with the buffers (a
resumed run) against one without (``s3jax.load``). The buffers are filled with uniform
noise first: a fresh population's zeroed buffers would compress to nothing. Prints a
markdown table; writes it to --out.

    python experiments/bench_checkpoint.py --env antmaze \
        --sweep experiments/sweeps/table1_fast_gpu.yaml --set 'seeds=[0]' --repeats 2
"""

from __future__ import annotations

import argparse
import datetime
import shutil
import tempfile
import time
import zlib
from pathlib import Path

import jax
import jax.numpy as jnp
import orbax.checkpoint as ocp

from s3jax.checkpoint import RunCheckpointer
from s3jax.config import TrainConfig, stack_hypers
from s3jax.sweep import load_sweep
from s3jax.train import make_train


def noisy_buffers(state, key: jax.Array):
    """``state`` with every floating replay-buffer leaf replaced by uniform noise."""
    def fill(path_key, x):
        k = jax.random.fold_in(key, zlib.crc32(jax.tree_util.keystr(path_key).encode()))
        return jax.random.uniform(k, x.shape, x.dtype) if jnp.issubdtype(x.dtype, jnp.floating) else x

    buffers = jax.tree_util.tree_map_with_path(fill, (state.worker_buffer, state.manager_buffer))
    return state.replace(worker_buffer=buffers[0], manager_buffer=buffers[1])


def gib(tree) -> float:
    return sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(tree)) / 2**30


def timed_s(fn, *args, **kwargs) -> float:
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args, **kwargs))
    return time.perf_counter() - t0


def save_with_buffers_in_both(ckpt: RunCheckpointer, state) -> None:
    """An evaluated save as runs before 2026-12-21 wrote it: the whole state twice."""
    ckpt.latest.save(0, args=ocp.args.StandardSave(state))
    ckpt.best.save(0, args=ocp.args.StandardSave(state), metrics={"success": 0.5})
    ckpt.latest.wait_until_finished()
    ckpt.best.wait_until_finished()


def main(argv: list[str] | None = None) -> str:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="antmaze")
    p.add_argument("--sweep", required=True, help="YAML file (see s3jax/sweep.py)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="override the sweep file, as experiments/sweep.py --set")
    p.add_argument("--repeats", type=int, default=1, help="trials of each mode, alternated")
    p.add_argument("--dir", default=None, help="where to write (default: a temporary folder)")
    p.add_argument("--out", default=None, help="also write the table here")
    a = p.parse_args(argv)
    if a.repeats < 1:
        p.error("--repeats must be at least 1")
    pop = load_sweep(a.sweep, TrainConfig(env=a.env), a.set)[0]
    trainer = make_train(pop.config)
    keys = jnp.stack([jax.random.PRNGKey(s) for s in pop.seeds])
    state = noisy_buffers(trainer.init_population(keys, stack_hypers(pop.hypers)),
                          jax.random.PRNGKey(0))
    abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, state)
    root = Path(a.dir or tempfile.mkdtemp(prefix="bench_checkpoint_"))
    device = jax.devices()[0]
    lines = [
        f"{a.env}, {a.sweep} ({len(pop.labels)} members), state {gib(state):.2f} GiB of which "
        f"buffers {gib((state.worker_buffer, state.manager_buffer)):.2f}; "
        f"{device.platform} ({device.device_kind}), orbax {ocp.__version__}, "
        f"{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC; "
        f"--set {' '.join(a.set) or 'none'}; written under {root}",
        "",
        "| operation | trial | s |",
        "|---|---|---|",
    ]

    def row(name: str, trial: int, seconds: float) -> None:
        lines.append(f"| {name} | {trial} | {seconds:.1f} |")
        print(lines[-1], flush=True)

    try:
        for trial in range(a.repeats):
            now, before = (RunCheckpointer(root / f"{name}-{trial}") for name in ("now", "before"))
            row("evaluated save: latest with buffers, best without", trial,
                timed_s(now.save, 0, state, success=0.5))
            row("restore latest with buffers (resume)", trial, timed_s(now.restore, abstract))
            row("restore latest without buffers (s3jax.load)", trial,
                timed_s(now.restore, abstract, buffers=False))
            row("evaluated save before 2026-12-21: buffers in both", trial,
                timed_s(save_with_buffers_in_both, before, state))
            for ckpt in (now, before):
                ckpt.close()
                shutil.rmtree(ckpt.run_dir)
    finally:
        if a.dir is None:
            shutil.rmtree(root, ignore_errors=True)
    text = "\n".join(lines) + "\n"
    print(text)
    if a.out:
        Path(a.out).write_text(text)
    return text


if __name__ == "__main__":
    main()
