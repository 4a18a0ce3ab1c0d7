"""Orbax checkpoints of a whole run, for exact resume and for notebooks.

Layout under ``runs/<name>/``::

    config.json                 the resolved TrainConfig + every member's Hyper + labels
    env.xml                     the MJCF the environment was built from (Ant tasks)
    checkpoints/latest/<epoch>/ the last ``keep`` epochs' full TrainState (population)
    checkpoints/best/<epoch>/   the best epoch by mean evaluation success

A latest checkpoint holds the whole population ``TrainState``: parameters, optimiser
states, target networks, MDN, adjacency matrix and embedding, RNG keys, counters and
(unless ``save_buffers`` is off, or ``final_buffers`` is and the save is a finished
run's last) the replay buffers; environments need no state since episodes align with
epochs. A best checkpoint holds all of it but the buffers: it is
read to act and plot, never to resume, and a run's buffers are GBs that would otherwise
be written twice at every evaluated save (runs before 2026-12-21 wrote them there too;
they restore alike). Orbax writes into a temporary directory and renames it on
commit, so a run killed during a save leaves the previous checkpoint loadable.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from pathlib import Path
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp

import envs_mjx
from s3jax.config import Hyper, TrainConfig, env_overrides_from

# Fields a resumed run may change without invalidating the saved state.
RESUMABLE_FIELDS = ("total_env_steps", "eval_every", "num_eval_episodes", "update_unroll")


def config_record(config: TrainConfig, hypers: list[Hyper], labels: list[str]) -> dict:
    return {
        "config": dataclasses.asdict(config),
        "hypers": [dataclasses.asdict(h) for h in hypers],
        "labels": labels,
    }


def _jsonable(x: Any) -> Any:
    return json.loads(json.dumps(x, default=list))


def config_from_record(record: dict) -> tuple[TrainConfig, list[Hyper], list[str]]:
    raw = dict(record["config"])
    for name in ("hidden", "mdn_hidden"):
        raw[name] = tuple(raw[name])
    # JSON turned tuples (a PointMaze grid, say) into lists: back to the config's tuples.
    raw["env_overrides"] = env_overrides_from(raw["env_overrides"])
    return TrainConfig(**raw), [Hyper(**h) for h in record["hypers"]], list(record["labels"])


# Env config fields added since runs were recorded, with the value every run before the
# field ran: a record without one rebuilds and compares as it trained.
# margins (2026-12-22): margin 0.01 on every geom before (envs_mjx/README.md, "Contact margins").
# capsule_frames (2026-12-23): MJX's own plane-capsule frames before ("Contact frames").
ENV_FIELDS_SINCE = {"margins": "every_geom", "capsule_frames": "mjx"}


def recorded_env_config(record: dict) -> dict:
    """The env config fields a run recorded (``env_config``, every field; a record from
    before it: its ``env_overrides``), with fields added since at the value it ran."""
    fields = {f.name for f in dataclasses.fields(envs_mjx.config_of(record["config"]["env"]))}
    recorded = record.get("env_config", dict(env_overrides_from(record["config"]["env_overrides"])))
    return {**{k: v for k, v in ENV_FIELDS_SINCE.items() if k in fields}, **recorded}


def recorded_env_overrides(record: dict) -> tuple[tuple[str, Any], ...]:
    """The overrides that rebuild a run's env as it trained: every field of the env
    config it recorded, so a default changed since does not apply (`recorded_env_config`)."""
    return env_overrides_from(recorded_env_config(record))


def field_diffs(a: dict, b: dict, skip: tuple[str, ...] = (), prefix: str = "",
                names: tuple[str, str] = ("saved", "now")) -> list[str]:
    """One line per field whose value differs between two records' dicts."""
    return [f"{prefix}{k}: {names[0]} {a.get(k)!r} vs {names[1]} {b.get(k)!r}"
            for k in sorted(set(a) | set(b))
            if k not in skip and a.get(k) != b.get(k)]


def setting_diffs(a: dict, b: dict, skip: tuple[str, ...] = (),
                  names: tuple[str, str] = ("saved", "now")) -> list[str]:
    """How two run records' settings differ: their TrainConfig fields (less ``skip``) and,
    where both recorded it, the physics of their env config, defaults included."""
    diffs = field_diffs(a["config"], b["config"], skip=skip, names=names)
    if "env_config" in a and "env_config" in b:
        diffs += field_diffs(recorded_env_config(a), recorded_env_config(b),
                             prefix="env_config.", names=names)
    return diffs


def _normalised(record: dict) -> dict:
    """A run record with its config and hypers read back through their dataclasses, so a
    field added since the run was saved compares at its default (older runs resume)."""
    config, hypers, _ = config_from_record(_jsonable(record))
    return _jsonable({**record, "config": dataclasses.asdict(config),
                      "hypers": [dataclasses.asdict(h) for h in hypers]})


def check_compatible(saved: dict, current: dict) -> None:
    """Refuse to resume a run with a different structure or population."""
    a, b = _normalised(saved), _normalised(current)
    diffs = setting_diffs(a, b, skip=RESUMABLE_FIELDS)
    if len(a["hypers"]) != len(b["hypers"]):
        diffs.append(f"population size: saved {len(a['hypers'])} vs now {len(b['hypers'])}")
    else:
        for i, (x, y) in enumerate(zip(a["hypers"], b["hypers"], strict=True)):
            diffs += field_diffs(x, y, prefix=f"hyper[{i}].")
    if a["labels"] != b["labels"]:
        diffs.append(f"members: saved {a['labels']} vs now {b['labels']}")
    for key in ("seeds", "save_buffers"):  # absent in records of older runs
        if key in a and key in b and a[key] != b[key]:
            diffs.append(f"{key}: saved {a[key]!r} vs now {b[key]!r}")
    if diffs:
        raise ValueError(
            "checkpoint was written by a different configuration; refusing to resume:\n  "
            + "\n  ".join(diffs)
        )


class RunCheckpointer:
    """Latest-K and best-by-success checkpoint managers for one run directory."""

    def __init__(self, run_dir: Path, keep: int = 3, save_buffers: bool = True):
        self.run_dir = Path(run_dir).absolute()
        self.save_buffers = save_buffers
        root = self.run_dir / "checkpoints"
        self.latest = ocp.CheckpointManager(
            root / "latest",
            options=ocp.CheckpointManagerOptions(max_to_keep=keep, create=True,
                                                 enable_async_checkpointing=False),
        )
        self.best = ocp.CheckpointManager(
            root / "best",
            options=ocp.CheckpointManagerOptions(
                max_to_keep=1, create=True, best_fn=lambda m: m["success"], best_mode="max",
                enable_async_checkpointing=False,
            ),
        )
        # (best, epoch) -> whether that checkpoint holds buffers: what this object wrote
        # or has read from a checkpoint's metadata, so a resume reads it once
        self._holds: dict[tuple[bool, int], bool] = {}

    @staticmethod
    def _without_buffers(state):
        return state.replace(worker_buffer=None, manager_buffer=None)

    def _payload(self, state, buffers: bool | None = None):
        """``state`` as a checkpoint holds it: buffers only if ``buffers`` (default
        ``save_buffers``)."""
        buffers = self.save_buffers if buffers is None else buffers
        return state if buffers else self._without_buffers(state)

    def payload_bytes(self, state, best: bool = False) -> int:
        """Bytes one checkpoint of ``state`` writes: a latest one (buffers only with
        ``save_buffers``) or, with ``best``, a best one (never buffers)."""
        payload = self._payload(state, buffers=False if best else None)
        return int(sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(payload)))

    def save(self, epoch: int, state, success: float | None = None,
             buffers: bool | None = None) -> None:
        """Save ``state`` as the latest epoch and, with a finite ``success``, offer it
        (without buffers) to the best manager, which keeps it if it beats the kept one.

        ``buffers=False`` leaves the replay buffers out of this latest checkpoint alone
        (a finished run's final save, when nothing will extend it: ``final_buffers`` of
        :func:`s3jax.run.run_population`); default ``save_buffers``."""
        buffers = self.save_buffers if buffers is None else buffers and self.save_buffers
        self.latest.save(epoch, args=ocp.args.StandardSave(self._payload(state, buffers)))
        self._holds[False, epoch] = buffers
        if success is not None and np.isfinite(success):
            self.best.save(epoch, args=ocp.args.StandardSave(self._without_buffers(state)),
                           metrics={"success": float(success)})
            self._holds[True, epoch] = False
        self.latest.wait_until_finished()
        self.best.wait_until_finished()

    def latest_epoch(self) -> int | None:
        return self.latest.latest_step()

    def holds_buffers(self, epoch: int, best: bool = False) -> bool:
        """Whether the checkpoint of ``epoch`` holds replay buffers (from its metadata:
        no array is read). A run saved with ``save_buffers`` holds them in every latest
        checkpoint but, with ``final_buffers`` off, its finished run's final one."""
        if (best, epoch) in self._holds:
            return self._holds[best, epoch]
        mngr = self.best if best else self.latest
        path = Path(mngr.directory) / str(epoch) / "default"
        # orbax warns (through absl's logger) that the item, unlike its step, has no
        # _CHECKPOINT_METADATA: harmless, so not shown
        absl = logging.getLogger("absl")
        level = absl.level
        absl.setLevel(logging.ERROR)
        try:
            tree = ocp.PyTreeCheckpointer().metadata(path).item_metadata.tree
        finally:
            absl.setLevel(level)
        self._holds[best, epoch] = tree.get("worker_buffer") is not None
        return self._holds[best, epoch]

    def restore(self, template, epoch: int | None = None, best: bool = False,
                buffers: bool | None = None):
        """Restore into the structure of ``template`` (a population TrainState).

        ``buffers`` (default: whether the checkpoint holds them, from its metadata: a
        latest one of a run with ``save_buffers``, but for a final save without them;
        never a best one) says whether to read the saved replay buffers; without them
        the result holds ``template``'s buffers, or ``None`` where ``template`` is
        abstract (enough to act: :func:`s3jax.load` reads no buffers).
        """
        if buffers and (best or not self.save_buffers):
            raise ValueError("this checkpoint holds no replay buffers to restore: "
                             + ("best checkpoints never do" if best else
                                "the run was saved with save_buffers off"))
        mngr = self.best if best else self.latest
        epoch = epoch if epoch is not None else (
            mngr.best_step() if best else mngr.latest_step()
        )
        if epoch is None:
            raise FileNotFoundError(f"no checkpoint under {mngr.directory}")
        kept = sorted(mngr.all_steps())
        if epoch not in kept:
            raise FileNotFoundError(
                f"no checkpoint of epoch {epoch} under {mngr.directory}; kept epochs: "
                f"{', '.join(map(str, kept)) or 'none'}"
            )
        held = self.save_buffers and not best and self.holds_buffers(epoch)
        if buffers and not held:
            raise ValueError(f"the checkpoint of epoch {epoch} holds no replay buffers to "
                             "restore: the finished run's final save, written without them "
                             "(final_buffers off)")
        buffers = held if buffers is None else buffers
        payload = self._payload(template, buffers)
        abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, payload)
        if not buffers:
            # A partial restore reads only the arrays named, so buffers saved in the
            # checkpoint stay on disk (StandardRestore refuses a target without them;
            # the manager's single item is "default").
            restored = ocp.PyTreeCheckpointer().restore(
                Path(mngr.directory) / str(epoch) / "default",
                args=ocp.args.PyTreeRestore(
                    item=abstract, partial_restore=True,
                    restore_args=ocp.checkpoint_utils.construct_restore_args(abstract)),
            )
        else:
            restored = mngr.restore(epoch, args=ocp.args.StandardRestore(abstract))
        if not buffers and not isinstance(
            jax.tree.leaves(template.worker_buffer)[0], jax.ShapeDtypeStruct
        ):
            restored = restored.replace(
                worker_buffer=template.worker_buffer, manager_buffer=template.manager_buffer
            )
        return epoch, restored

    def close(self) -> None:
        self.latest.close()
        self.best.close()


def write_run_files(run_dir: Path, record: dict, env) -> None:
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.json").write_text(json.dumps(_jsonable(record), indent=2))
    xml = getattr(env, "xml", None)
    if xml:
        (run_dir / "env.xml").write_text(xml)


def read_record(run_dir: Path) -> dict:
    path = Path(run_dir) / "config.json"
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: not a run directory")
    return json.loads(path.read_text())
