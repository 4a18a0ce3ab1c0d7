"""The thin host loop around the compiled epoch (Brax-training style).

``run_population`` trains P members (seeds x hyperparameters x algorithms) as one
compiled program: per epoch one jitted, donated, vmapped epoch call, then on the host
evaluation, a NaN/inf check, logging and checkpoints. Nothing inside an epoch leaves
the device.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import datetime
import json
import os
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import envs_mjx
from s3jax import coarse_dynamics as cd
from s3jax.checkpoint import (
    RunCheckpointer,
    check_compatible,
    config_record,
    read_record,
    write_run_files,
)
from s3jax.config import Hyper, TrainConfig, stack_hypers
from s3jax.logger import RunLogger, replace_text
from s3jax.sharding import abstract_population, shard_population
from s3jax.train import make_train


class NonFiniteError(RuntimeError):
    """Raised when a loss or parameter becomes NaN or inf."""


@dataclasses.dataclass
class RunResult:
    trainer: object
    state: object
    history: list[dict]
    run_dir: Path | None


def _nonfinite(metrics: dict[str, np.ndarray], labels: list[str]) -> dict[str, list[str]]:
    """Each metric with an inf/NaN value, mapped to the members (labels) that have it."""
    out = {}
    for k in sorted(metrics):
        bad = ~np.isfinite(np.asarray(metrics[k], dtype=np.float64).reshape(len(labels), -1))
        if bad.any():
            out[k] = [label for label, b in zip(labels, bad.any(axis=1), strict=True) if b]
    health = np.asarray(metrics.get("health/params_finite", np.ones(len(labels))))
    if np.any(health < 1):
        out["parameters"] = [label for label, h in zip(labels, health, strict=True) if h < 1]
    return out


def _nonfinite_error(epoch: int, bad: dict[str, list[str]], metrics: dict[str, np.ndarray],
                     labels: list[str], run_dir: Path | None) -> NonFiniteError:
    """The error for a diverged epoch, naming its non-finite metrics and their members.

    A diverged epoch is not logged, so under a run directory its metrics go to
    ``nonfinite.json`` (every member's value of every metric): which ones broke, in which
    members, is what tells a diverged update from a diverged env.
    """
    first = next(iter(bad))
    others = [k for k in bad if k != first]
    where = f" (members {', '.join(bad[first])}" + (
        f"; also non-finite: {', '.join(others)})" if others else ")")
    if run_dir is not None:
        record = {
            "epoch": epoch,
            "nonfinite": bad,
            "metrics": {k: {label: (x if np.isfinite(x) else str(x)) for label, x in
                            zip(labels, np.asarray(v, dtype=np.float64).reshape(len(labels), -1)
                                .mean(axis=1).tolist(), strict=True)}
                        for k, v in sorted(metrics.items())},
        }
        replace_text(Path(run_dir) / "nonfinite.json", json.dumps(record, indent=1) + "\n")
    kept = f" under {run_dir}; the epoch's metrics are in nonfinite.json" if run_dir else ""
    return NonFiniteError(
        f"non-finite value in {first!r} at epoch {epoch}{where}; stopping. The last good "
        f"checkpoint is kept{kept}."
    )


def _truncate_metrics(path: Path, start_epoch: int) -> None:
    """Keep the header and the rows of epochs before ``start_epoch``."""
    if not path.exists():
        return
    lines = path.read_text().splitlines(keepends=True)
    if not lines:
        return
    kept = [line for line in lines[1:]
            if line.strip() and int(line.split(",", 1)[0]) < start_epoch]
    replace_text(path, "".join(lines[:1] + kept))


def evaluation_keys(seeds: list[int], epoch: int) -> jax.Array:
    """``[P, 2]`` PRNG keys of each member's evaluation after ``epoch``: one stream per seed,
    so a seed is evaluated alike alone or in any population, at any position."""
    return jnp.stack([jax.random.fold_in(jax.random.PRNGKey(10_000 + int(s)), epoch)
                      for s in seeds])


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
    final_buffers: bool = True,
    max_epochs: int | None = None,
    time_budget_s: float | None = None,
    eval_records: bool = True,
    quiet: bool = False,
    tensorboard: bool = True,
) -> RunResult:
    """Train a population, evaluating, logging and checkpointing between epochs.

    ``max_epochs`` stops early (used to simulate interruption). ``time_budget_s`` stops
    after the last epoch whose training, evaluation and save still fit the wall-clock
    budget (compile included); that epoch is evaluated and checkpointed, so the run can
    be resumed towards ``total_env_steps`` later. ``<run_dir>/summary.json`` records
    why and where the run stopped, its timings, device and peak memory.

    With ``eval_records`` every evaluation also writes ``<run_dir>/eval/epoch_*.npz``:
    each member's evaluation trajectories and the MDN's predicted landing moments, a few
    MB that draw Fig. 5 and 6 without the checkpoints (which can be GBs and stay on the
    machine that trained).

    ``final_buffers=False`` writes the final checkpoint of a run that reaches
    ``total_env_steps`` without its replay buffers (GBs written for nothing when no call
    will extend the run); every earlier save keeps them (with ``save_buffers``), and a
    run extended from such a checkpoint refills its buffers, as one saved without any
    does, and its ``summary.json`` call says so (``refilled_buffers``).
    """
    if not (len(hypers) == len(seeds) == len(labels)):
        raise ValueError(
            f"hypers ({len(hypers)}), seeds ({len(seeds)}) and labels ({len(labels)}) "
            "must have one entry per member"
        )
    if len(set(labels)) != len(labels):
        raise ValueError(f"member labels must be unique (a repeated seed?), got {labels}")
    for h in hypers:
        h.validate()
    clock = _Clock(time_budget_s)
    record = config_record(config, hypers, labels)
    record["seeds"] = [int(s) for s in seeds]
    record["save_buffers"] = save_buffers
    # the env's whole config, defaults included: what rebuilds its physics later
    record["env_config"] = dataclasses.asdict(envs_mjx.config_of(config.env, **dict(config.env_overrides)))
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
    # The state's shapes, placed as the state will be: a resume with buffers restores
    # into this alone, so the initial state (buffers, GBs) is never held beside the
    # restored one.
    abstract = abstract_population(jax.eval_shape(trainer.init_population, keys, hyper))

    def initial_state():
        # Shard the state explicitly: leaves that do not depend on the keys (the zeroed
        # replay buffers) would otherwise come out of jit replicated on every device.
        return shard_population(trainer.init_population(keys, hyper))

    state = None
    start_epoch = 0
    ckpt = None
    restored_buffers = False
    if run_dir is not None:
        run_dir = Path(run_dir)
        ckpt = RunCheckpointer(run_dir, keep=keep_checkpoints, save_buffers=save_buffers)
        clock.save_prior_s = save_time_prior(
            ckpt.payload_bytes(abstract) + ckpt.payload_bytes(abstract, best=True),
            _previous_save_s(run_dir))
        if resume:
            last = ckpt.latest_epoch()
            if last is None:
                ckpt.close()
                raise FileNotFoundError(f"nothing to resume under {run_dir}/checkpoints")
            start_epoch = last + 1
            restored_buffers = save_buffers and ckpt.holds_buffers(last)
            # Without saved buffers the restore keeps the initial state's (refilled).
            template = abstract if restored_buffers else initial_state()
            _, state = ckpt.restore(template, last, buffers=restored_buffers)
            del template
            if save_buffers and not restored_buffers and start_epoch < trainer.num_epochs and not quiet:
                print(f"note: epoch {last}'s checkpoint holds no replay buffers (the finished "
                      "run's final save, final_buffers off): the extended run refills them "
                      "and waits learning_starts env steps again before updating", flush=True)
            if start_epoch >= trainer.num_epochs:
                # Nothing to train: leave summary.json, metrics and record as they are.
                ckpt.close()
                if not quiet:
                    print(f"{run_dir} is complete: {start_epoch} of {trainer.num_epochs} "
                          f"epochs ({trainer.num_epochs * trainer.steps_per_epoch:,} env steps "
                          "per member); pass more total_env_steps (--steps) to continue it",
                          flush=True)
                return RunResult(trainer=trainer, state=state, history=[], run_dir=run_dir)
            # Epochs after the checkpoint (logged, then killed before or during their
            # save) are trained again: drop their rows so metrics.csv has each once.
            _truncate_metrics(run_dir / "metrics.csv", start_epoch)
        write_run_files(run_dir, record, trainer.env)
    if state is None:
        state = initial_state()
    planned = trainer.num_epochs * trainer.steps_per_epoch
    if planned != config.total_env_steps and not quiet:
        print(f"note: total_env_steps {config.total_env_steps:,} is not a whole number of "
              f"epochs ({trainer.steps_per_epoch:,} env steps each): training "
              f"{trainer.num_epochs} epochs, {planned:,} env steps per member", flush=True)
    logger = (
        RunLogger(run_dir, labels, planned, tensorboard=tensorboard,
                  quiet=quiet, append=resume)
        if run_dir is not None else None
    )
    landing_moments = make_landing_moments(trainer)
    history: list[dict] = []
    num_epochs = trainer.num_epochs
    stop = num_epochs if max_epochs is None else min(num_epochs, start_epoch + max_epochs)
    stopped = "completed" if stop == num_epochs else "max_epochs"
    epoch = start_epoch - 1

    def eval_keys(at_epoch: int) -> jax.Array:
        return evaluation_keys(seeds, at_epoch)

    # The schedules (a call out of time also evaluates and saves its last epoch).
    def evaluates(e: int) -> bool:
        return (e + 1) % config.eval_every == 0 or e == num_epochs - 1

    def saves(e: int) -> bool:
        return (e + 1) % checkpoint_every == 0 or e == num_epochs - 1

    # Compile both programs before the first epoch, timed on their own: a jit call
    # reuses the executable, so every epoch's and evaluation's wall time below is run
    # time only (on GPU a scan's dispatch is not asynchronous, so dispatch and device
    # wait cannot be told apart after the fact).
    # Resumed without buffers, the run refills them: updates wait for learning_starts
    # again (the extra argument, only then, so other runs share one compiled program).
    refill = (trainer.steps_per_epoch * start_epoch,) if resume and not restored_buffers else ()
    clock.compile_ahead({
        "epoch": (trainer.epoch_population, (state, hyper, start_epoch, *refill)),
        "evaluation": (trainer.evaluate_population, (state, eval_keys(start_epoch), hyper)),
    })
    for epoch in range(start_epoch, stop):
        t0 = time.time()
        state, metrics = trainer.epoch_population(state, hyper, epoch, *refill)
        metrics = jax.device_get(metrics)
        dt = time.time() - t0
        clock.epochs.append(dt)
        steps_per_s = trainer.steps_per_epoch * len(seeds) / dt
        out_of_time = epoch < stop - 1 and clock.must_stop()
        is_eval = evaluates(epoch) or out_of_time
        if is_eval:
            t1 = time.time()
            ev, traj = trainer.evaluate_population(state, eval_keys(epoch), hyper)
            metrics.update(jax.device_get(ev))
            clock.evals.append(time.time() - t1)
            if eval_records and run_dir is not None:
                write_eval_record(run_dir, epoch, labels, ev, traj,
                                  landing_moments(state, traj))
            metrics["time/eval_s"] = np.full(len(seeds), time.time() - t1)
        metrics["time/epoch_s"] = np.full(len(seeds), dt)
        bad = _nonfinite(metrics, list(labels))
        if bad:
            if logger:
                logger.close()
            if ckpt:
                ckpt.close()
            if run_dir is not None:  # this call's timings, stopped "nonfinite"
                write_summary(run_dir, trainer, labels, history, clock, "nonfinite",
                              epoch - 1, start_epoch, refilled_buffers=bool(refill))
            raise _nonfinite_error(epoch, bad, metrics, list(labels), run_dir)
        history.append({k: np.asarray(v) for k, v in metrics.items()})
        if logger:
            logger.log(epoch, metrics, steps_per_s)
        if ckpt and (saves(epoch) or out_of_time):
            t1 = time.time()
            success = float(np.mean(metrics["eval/success_any"])) if is_eval else None
            ckpt.save(epoch, state, success,
                      buffers=final_buffers or epoch < num_epochs - 1)
            clock.saves.append(time.time() - t1)
        if out_of_time:
            stopped = "time_budget"
            break
    if logger:
        logger.close()
    if ckpt:
        ckpt.close()
    if run_dir is not None:
        left = range(epoch + 1, num_epochs)
        to_finish = None if stopped == "completed" else {
            "epochs": len(left),
            "budget_s": round(clock.budget_to_finish(
                time.time() - clock.start, len(left),
                sum(map(evaluates, left)), sum(map(saves, left))))}
        write_summary(run_dir, trainer, labels, history, clock, stopped, epoch, start_epoch,
                      refilled_buffers=bool(refill), to_finish=to_finish)
        if to_finish and not quiet:
            print(f"stopped ({stopped}) after epoch {epoch}: {to_finish['epochs']} epochs "
                  f"left; resuming them needs a time budget of about {to_finish['budget_s']} s "
                  "(this call's start and compile included)", flush=True)
    return RunResult(trainer=trainer, state=state, history=history, run_dir=run_dir)


def make_landing_moments(trainer):
    """Jitted ``(population state, eval trajectory) -> MDN mixture moments`` per period.

    The MDN's predicted mean and covariance of s_{t+c} - s_t at each evaluation manager
    step (s_t, g_t): what Fig. 5 draws over the landings.
    """
    def one(ts, traj):
        e, periods, gd = traj["subgoals"].shape
        obs = traj["subgoal_obs"].reshape(e * periods, -1)
        subgoals = traj["subgoals"].reshape(e * periods, gd)
        params = trainer.mdn.apply(ts.agent.mdn.params, cd.mdn_input(obs, subgoals))
        mean, cov = cd.predictive_moments(cd.marginal(params, gd))
        return {"pred_mean": mean.reshape(e, periods, gd),
                "pred_cov": cov.reshape(e, periods, gd, gd)}

    return jax.jit(jax.vmap(one))


def write_eval_record(run_dir: Path, epoch: int, labels: list[str], metrics: dict,
                      traj: dict, moments: dict) -> Path:
    """``<run_dir>/eval/epoch_<epoch>.npz``: one evaluation, every member (leading axis)."""
    out = Path(run_dir) / "eval"
    out.mkdir(parents=True, exist_ok=True)
    host = jax.device_get({k: v for k, v in traj.items() if k != "subgoal_obs"})
    arrays = {
        "labels": np.asarray(labels),
        "positions": np.asarray(host["positions"], np.float16),
        **{k: np.asarray(host[k], np.float32)
           for k in ("subgoal_starts", "subgoal_targets", "subgoals")},
        **({"upright": np.asarray(host["upright"], np.float16)} if "upright" in host else {}),
        **{k: np.asarray(v, np.float32) for k, v in jax.device_get(moments).items()},
        **{k.replace("/", "_"): np.asarray(v, np.float32)
           for k, v in jax.device_get(metrics).items()},
    }
    path = out / f"epoch_{epoch:06d}.npz"
    tmp = out / f".epoch_{epoch:06d}.tmp.npz"
    np.savez_compressed(tmp, **arrays)
    tmp.replace(path)
    return path


@dataclasses.dataclass
class _Clock:
    """Wall-clock bookkeeping for ``time_budget_s``: compile, epoch, evaluation, save."""

    budget_s: float | None
    start: float = dataclasses.field(default_factory=time.time)
    compile: dict[str, float] = dataclasses.field(default_factory=dict)
    epochs: list[float] = dataclasses.field(default_factory=list)
    evals: list[float] = dataclasses.field(default_factory=list)
    saves: list[float] = dataclasses.field(default_factory=list)
    save_prior_s: float = 5.0  # a save's estimate until this call times one
    compile_wall_s: float | None = None

    def compile_ahead(self, programs: dict[str, tuple]) -> None:
        """Trace, lower and compile each ``name: (jitted, args)`` (nothing runs).

        Tracing and lowering are Python and take turns; XLA's compile releases the GIL,
        so each program compiles in its own thread while the next one is traced (the
        AntFall RK4 row's two programs: 132-145 s one after the other, 98 s overlapped,
        2-core CPU, docs/benchmarks.md). Records each program's time from its trace to
        its executable (these overlap) and the wall time of all, ``compile_wall_s``; a
        compile's error is raised here.
        """
        t0 = time.time()

        def compile_one(name: str, lowered, started: float) -> None:
            lowered.compile()
            self.compile[name] = time.time() - started

        with concurrent.futures.ThreadPoolExecutor(len(programs)) as pool:
            futures = []
            for name, (jitted, args) in programs.items():
                started = time.time()
                futures.append(pool.submit(compile_one, name, jitted.lower(*args), started))
            for future in futures:
                future.result()
        self.compile_wall_s = time.time() - t0

    @staticmethod
    def _typical(times: list[float]) -> float:
        return float(np.median(times)) if times else 0.0

    def must_stop(self) -> bool:
        """Whether another epoch (plus this one's and its own evaluation and save) overruns."""
        if self.budget_s is None:
            return False
        elapsed = time.time() - self.start
        epoch = self._typical(self.epochs)
        # Until an evaluation ran, bound one (fewer envs, no updates) by an epoch.
        evaluation = self._typical(self.evals) if self.evals else epoch
        save = self._typical(self.saves) or self.save_prior_s
        return elapsed + epoch + evaluation + 2 * save > self.budget_s

    def budget_to_finish(self, wall_s: float, epochs_left: int, evals_left: int,
                         saves_left: int) -> float:
        """The ``time_budget_s`` a resumed call needs to train the ``epochs_left`` with
        their ``evals_left`` evaluations and ``saves_left`` saves: this call's time outside
        epochs, evaluations and saves (start, restore, compile: a cold compile's here
        overstates a call that loads it from the persistent cache, the safe side), the
        work at this call's medians, and one save more, the margin :meth:`must_stop`
        keeps before the last epoch."""
        epoch = self._typical(self.epochs)
        evaluation = self._typical(self.evals) if self.evals else epoch
        save = self._typical(self.saves) or self.save_prior_s
        overhead = wall_s - sum(self.epochs) - sum(self.evals) - sum(self.saves)
        return overhead + epochs_left * epoch + evals_left * evaluation + (saves_left + 1) * save


# Checkpoint write speed on the device's disk: 20.7 s for the 15-member AntMaze state
# with its replay buffers, 5.97 GiB written twice (latest and best, both with buffers
# then), H100 machine, 2026-12-14. Until a call has timed its own first save, it
# budgets by this.
SAVE_S_PER_GIB = 1.75


def save_time_prior(save_bytes: int, previous_s: float | None = None) -> float:
    """Seconds to budget for a checkpoint write not yet timed in this call: the last call's
    median if the run recorded one, else ``save_bytes`` (what an evaluated epoch writes:
    its latest checkpoint and its best one) at :data:`SAVE_S_PER_GIB`; at least 5 s."""
    if previous_s is not None:
        return max(5.0, previous_s)
    return max(5.0, SAVE_S_PER_GIB * save_bytes / 2**30)


def _previous_save_s(run_dir: Path) -> float | None:
    path = Path(run_dir) / "summary.json"
    if not path.exists():
        return None
    return json.loads(path.read_text()).get("median_save_s")


def _peak_gib() -> float | None:
    device = jax.devices()[0]
    stats = device.memory_stats() if hasattr(device, "memory_stats") else None
    peak = (stats or {}).get("peak_bytes_in_use")
    return None if peak is None else peak / 2**30


# What ``summary.json`` keeps of each call of a run.
_CALL_FIELDS = ("date", "device", "stopped", "first_epoch", "last_epoch", "epochs_run",
                "wall_s", "compile_s", "compile_wall_s", "median_epoch_s", "checkpoint_saves",
                "refilled_buffers")


def _previous_calls(summary: dict) -> list[dict]:
    """The calls recorded by an earlier call's summary (one written before ``calls``
    existed stands for one call)."""
    if "calls" in summary:
        return list(summary["calls"])
    return [{k: summary.get(k) for k in _CALL_FIELDS}]


def write_summary(run_dir: Path, trainer, labels: list[str], history: list[dict],
                  clock: _Clock, stopped: str, last_epoch: int, start_epoch: int,
                  refilled_buffers: bool = False, to_finish: dict | None = None) -> dict:
    """``summary.json``: where and why the run stopped, timings, device, final evaluation;
    for a run stopped short, ``to_finish``: the epochs left and the time budget a resumed
    call needs for them (:meth:`_Clock.budget_to_finish`).

    The top-level timings describe this call only. ``calls`` lists every call of the run
    (carried over from the summary a resumed run found), so a row trained over several
    device calls keeps its whole wall-clock: ``wall_s_all_calls``."""
    device = jax.devices()[0]
    members = len(labels)
    epoch_s = float(np.median(clock.epochs)) if clock.epochs else None
    last_eval = next((h for h in reversed(history) if "eval/success_any" in h), None)
    path = Path(run_dir) / "summary.json"
    calls = _previous_calls(json.loads(path.read_text())) if path.exists() else []
    summary = {
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "device": f"{device.platform} ({device.device_kind})",
        "jax": jax.__version__,
        # what sets float32 matmul arithmetic (JAX's default allows TF32 on recent GPUs);
        # the physics' own setting is in config.json's env_config (matmul_precision)
        "matmul_precision": str(jax.config.jax_default_matmul_precision),
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "stopped": stopped,
        "to_finish": to_finish,
        "epochs_run": len(clock.epochs),
        "first_epoch": start_epoch,
        "last_epoch": last_epoch,
        "env_steps_per_member": int(np.asarray(history[-1]["env_steps"])[0]) if history else 0,
        "total_env_steps": trainer.config.total_env_steps,
        # whole epochs only: what the run trains towards (total_env_steps rounded down)
        "planned_env_steps_per_member": trainer.num_epochs * trainer.steps_per_epoch,
        "wall_s": time.time() - clock.start,
        "compile_s": clock.compile,  # each program's, overlapping (_Clock.compile_ahead)
        "compile_wall_s": clock.compile_wall_s,
        "first_epoch_s": clock.epochs[0] if clock.epochs else None,
        "median_epoch_s": epoch_s,
        "median_eval_s": float(np.median(clock.evals)) if clock.evals else None,
        # checkpoint writes of this call (GBs each with replay buffers)
        "checkpoint_saves": len(clock.saves),
        "median_save_s": float(np.median(clock.saves)) if clock.saves else None,
        # a resumed call whose checkpoint held no buffers: they were refilled from empty
        "refilled_buffers": refilled_buffers,
        "env_steps_per_s_all_members": (trainer.steps_per_epoch * members / epoch_s
                                        if epoch_s else None),
        "peak_device_gib": _peak_gib(),
        "final_eval": None if last_eval is None else {
            k: dict(zip(labels, np.asarray(v).astype(float).tolist(), strict=True))
            for k, v in last_eval.items() if k.startswith("eval/")
        },
    }
    calls.append({k: summary[k] for k in _CALL_FIELDS})
    summary["calls"] = calls
    summary["wall_s_all_calls"] = float(sum(c["wall_s"] for c in calls))
    path.write_text(json.dumps(summary, indent=1))
    return summary
