"""The thin host loop around the compiled epoch (Brax-training style).

``run_population`` trains P members (seeds x hyperparameters x algorithms) as one
compiled program: per epoch one jitted, donated, vmapped epoch call, then on the host
evaluation, a NaN/inf check, logging and checkpoints. Nothing inside an epoch leaves
the device.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from s3jax.checkpoint import (
    RunCheckpointer,
    check_compatible,
    config_record,
    read_record,
    write_run_files,
)
from s3jax.config import Hyper, TrainConfig, stack_hypers
from s3jax.logger import RunLogger
from s3jax.sharding import shard_population
from s3jax.train import make_train


class NonFiniteError(RuntimeError):
    """Raised when a loss or parameter becomes NaN or inf."""


@dataclasses.dataclass
class RunResult:
    trainer: object
    state: object
    history: list[dict]
    run_dir: Path | None


def _first_nonfinite(metrics: dict[str, np.ndarray]) -> str | None:
    for k in sorted(metrics):
        if not np.all(np.isfinite(metrics[k])):
            return k
    return None


def _truncate_metrics(path: Path, start_epoch: int) -> None:
    """Keep the header and the rows of epochs before ``start_epoch``."""
    if not path.exists():
        return
    lines = path.read_text().splitlines(keepends=True)
    if not lines:
        return
    kept = [line for line in lines[1:]
            if line.strip() and int(line.split(",", 1)[0]) < start_epoch]
    path.write_text("".join(lines[:1] + kept))


def run_population(
    config: TrainConfig,
    hypers: list[Hyper],
    seeds: list[int],
    labels: list[str],
    run_dir: Path | None = None,
    resume: bool = False,
    checkpoint_every: int = 1,
    keep_checkpoints: int = 3,
    save_buffers: bool = True,
    max_epochs: int | None = None,
    quiet: bool = False,
    tensorboard: bool = True,
) -> RunResult:
    """Train a population; ``max_epochs`` stops early (used to simulate interruption)."""
    if not (len(hypers) == len(seeds) == len(labels)):
        raise ValueError(
            f"hypers ({len(hypers)}), seeds ({len(seeds)}) and labels ({len(labels)}) "
            "must have one entry per member"
        )
    for h in hypers:
        h.validate()
    record = config_record(config, hypers, labels)
    record["seeds"] = [int(s) for s in seeds]
    record["save_buffers"] = save_buffers
    if run_dir is not None and resume:
        # Refuse an incompatible resume before anything is traced or compiled.
        check_compatible(read_record(run_dir), record)
    elif run_dir is not None and (Path(run_dir) / "config.json").exists():
        raise FileExistsError(
            f"{run_dir} already holds a run: resume it (RESUME={run_dir}) or choose another name"
        )
    trainer = make_train(config)
    hyper = stack_hypers(hypers)
    keys = jnp.stack([jax.random.PRNGKey(s) for s in seeds])
    hyper, keys = shard_population((hyper, keys))
    # Shard the state explicitly: leaves that do not depend on the keys (the zeroed
    # replay buffers) would otherwise come out of jit replicated on every device.
    state = shard_population(trainer.init_population(keys, hyper))

    start_epoch = 0
    ckpt = None
    if run_dir is not None:
        run_dir = Path(run_dir)
        ckpt = RunCheckpointer(run_dir, keep=keep_checkpoints, save_buffers=save_buffers)
        if resume:
            last = ckpt.latest_epoch()
            if last is None:
                ckpt.close()
                raise FileNotFoundError(f"nothing to resume under {run_dir}/checkpoints")
            _, state = ckpt.restore(state, last)
            start_epoch = last + 1
            # Epochs after the checkpoint (logged, then killed before or during their
            # save) are trained again: drop their rows so metrics.csv has each once.
            _truncate_metrics(run_dir / "metrics.csv", start_epoch)
        write_run_files(run_dir, record, trainer.env)
    logger = (
        RunLogger(run_dir, labels, config.total_env_steps, tensorboard=tensorboard,
                  quiet=quiet, append=resume)
        if run_dir is not None else None
    )
    eval_key = jax.random.PRNGKey(10_000 + seeds[0])
    history: list[dict] = []
    num_epochs = trainer.num_epochs
    stop = num_epochs if max_epochs is None else min(num_epochs, start_epoch + max_epochs)
    for epoch in range(start_epoch, stop):
        t0 = time.time()
        state, metrics = trainer.epoch_population(state, hyper, epoch)
        metrics = jax.device_get(metrics)
        dt = time.time() - t0
        steps_per_s = trainer.steps_per_epoch * len(seeds) / dt
        is_eval = (epoch + 1) % config.eval_every == 0 or epoch == num_epochs - 1
        if is_eval:
            k = jax.random.split(jax.random.fold_in(eval_key, epoch), len(seeds))
            ev, _ = trainer.evaluate_population(state, k, hyper)
            metrics.update(jax.device_get(ev))
        metrics["time/epoch_s"] = np.full(len(seeds), dt)
        bad = _first_nonfinite(metrics)
        if bad is None and np.any(metrics["health/params_finite"] < 1):
            bad = "parameters"
        if bad is not None:
            if logger:
                logger.close()
            if ckpt:
                ckpt.close()
            raise NonFiniteError(
                f"non-finite value in {bad!r} at epoch {epoch}; stopping. The last good "
                f"checkpoint is kept{' under ' + str(run_dir) if run_dir else ''}."
            )
        history.append({k: np.asarray(v) for k, v in metrics.items()})
        if logger:
            logger.log(epoch, metrics, steps_per_s)
        if ckpt and ((epoch + 1) % checkpoint_every == 0 or epoch == num_epochs - 1):
            success = float(np.mean(metrics["eval/success_any"])) if is_eval else None
            ckpt.save(epoch, state, success)
    if logger:
        logger.close()
    if ckpt:
        ckpt.close()
    return RunResult(trainer=trainer, state=state, history=history, run_dir=run_dir)
