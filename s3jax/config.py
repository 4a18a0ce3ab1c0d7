"""Configuration: static structure vs traced hyperparameters.

Following rejax, a run is described by two frozen dataclasses:

* :class:`TrainConfig` holds everything that changes the *shape* of the compiled
  program (sizes, counts, the manager period c, which env). Changing one of these
  means a new compile, so a population may not vary them.
* :class:`Hyper` holds scalar coefficients (learning rates, noise, discounts, the
  S3 weight beta, the adjacency coefficient, the dispersion choice, ...). They are
  turned into traced ``jnp`` leaves (:func:`hyper_arrays`), so ``jax.vmap`` over a
  stacked :class:`HyperArrays` trains a population of configurations, including the
  three algorithms side by side, in one compile.

The three algorithms differ only by coefficients (SPEC 3): HIRO has no adjacency
term and no intrinsic reward, HRAC adds the adjacency term, S3 adds beta > 0.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax.numpy as jnp
from flax import struct

from s3jax.coarse_dynamics import (
    BETA_SCHEDULES,
    DISPERSIONS,
    MDN_TARGETS,
    SHAPINGS,
    dispersion_index,
    shaping_index,
)

ALGORITHMS = ("hiro", "hrac", "s3")
TIME_LIMITS = ("terminal", "truncation")


@dataclasses.dataclass(frozen=True)
class Hyper:
    """Scalar hyperparameters; every field may differ across a vmapped population.

    Defaults are SPEC 3-4 (HRAC's settings). ``beta`` and the MDN learning rate are
    not given by the paper; the values here are this project's decision (see README).
    """

    manager_actor_lr: float = 1e-4
    manager_critic_lr: float = 1e-3
    worker_actor_lr: float = 1e-4
    worker_critic_lr: float = 1e-3
    critic_weight_decay: float = 1e-4
    tau: float = 0.005
    manager_discount: float = 0.99
    worker_discount: float = 0.95
    policy_noise: float = 0.2
    noise_clip: float = 0.5
    manager_noise: float = 1.0
    worker_noise: float = 1.0
    manager_reward_scale: float = 0.1
    adjacency_coef: float = 20.0
    adjacency_margin: float = 1.1
    adjacency_lr: float = 2e-4
    beta: float = 0.1
    beta_warmup_steps: float = 0.0
    shaping_gamma: bool = True
    shaping: str = "pbrs"
    dispersion: str = "trace"
    cvar_alpha: float = 0.1
    mdn_lr: float = 1e-3

    def validate(self) -> None:
        """Raise ValueError for values no run can use."""
        if self.dispersion not in DISPERSIONS:
            raise ValueError(f"unknown dispersion {self.dispersion!r}; valid: {DISPERSIONS}")
        if self.shaping not in SHAPINGS:
            raise ValueError(f"unknown shaping {self.shaping!r}; valid: {SHAPINGS}")
        for name in ("manager_discount", "worker_discount", "tau"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must lie in [0, 1], got {value}")
        if not 0.0 < self.cvar_alpha <= 1.0:
            raise ValueError(f"cvar_alpha must lie in (0, 1], got {self.cvar_alpha}")
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float) and not math.isfinite(value):
                raise ValueError(f"{f.name} must be finite, got {value}")
            if f.name.endswith(("_lr", "_noise", "_coef", "weight_decay")) and value < 0:
                raise ValueError(f"{f.name} must be >= 0, got {value}")
        if self.beta < 0:
            raise ValueError(f"beta must be >= 0, got {self.beta}")


def algorithm_hyper(algo: str, **overrides: Any) -> Hyper:
    """The :class:`Hyper` of one of the three algorithms, with overrides on top."""
    if algo not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algo!r}; valid: {ALGORITHMS}")
    preset = {
        "hiro": {"adjacency_coef": 0.0, "beta": 0.0},
        "hrac": {"beta": 0.0},
        "s3": {},
    }[algo]
    valid = {f.name for f in dataclasses.fields(Hyper)}
    unknown = set(overrides) - valid
    if unknown:
        raise ValueError(f"unknown hyperparameter(s) {sorted(unknown)}; valid: {sorted(valid)}")
    hyper = Hyper(**{**preset, **overrides})
    hyper.validate()
    return hyper


class HyperArrays(struct.PyTreeNode):
    """:class:`Hyper` as jnp leaves (what the compiled program sees)."""

    manager_actor_lr: jnp.ndarray
    manager_critic_lr: jnp.ndarray
    worker_actor_lr: jnp.ndarray
    worker_critic_lr: jnp.ndarray
    critic_weight_decay: jnp.ndarray
    tau: jnp.ndarray
    manager_discount: jnp.ndarray
    worker_discount: jnp.ndarray
    policy_noise: jnp.ndarray
    noise_clip: jnp.ndarray
    manager_noise: jnp.ndarray
    worker_noise: jnp.ndarray
    manager_reward_scale: jnp.ndarray
    adjacency_coef: jnp.ndarray
    adjacency_margin: jnp.ndarray
    adjacency_lr: jnp.ndarray
    beta: jnp.ndarray
    beta_warmup_steps: jnp.ndarray
    shaping_gamma: jnp.ndarray
    shaping: jnp.ndarray
    dispersion: jnp.ndarray
    cvar_alpha: jnp.ndarray
    mdn_lr: jnp.ndarray


def hyper_arrays(hyper: Hyper) -> HyperArrays:
    """Convert to traced leaves: floats to float32, the dispersion and shaping names to
    their indices."""
    hyper.validate()
    values = {}
    for f in dataclasses.fields(Hyper):
        v = getattr(hyper, f.name)
        if f.name == "dispersion":
            values[f.name] = jnp.asarray(dispersion_index(v), jnp.int32)
        elif f.name == "shaping":
            values[f.name] = jnp.asarray(shaping_index(v), jnp.int32)
        else:
            values[f.name] = jnp.asarray(float(v), jnp.float32)
    return HyperArrays(**values)


def stack_hypers(hypers: list[Hyper]) -> HyperArrays:
    """Stack several :class:`Hyper` into one population with a leading member axis."""
    arrays = [hyper_arrays(h) for h in hypers]
    return HyperArrays(
        **{
            f.name: jnp.stack([getattr(a, f.name) for a in arrays])
            for f in dataclasses.fields(Hyper)
        }
    )


def env_overrides_from(items) -> tuple[tuple[str, Any], ...]:
    """``TrainConfig.env_overrides`` from a mapping or (name, value) pairs (a YAML sweep,
    a JSON run record): sorted pairs, lists turned into tuples at any depth, so the
    static config stays hashable."""
    def as_tuples(value: Any) -> Any:
        return tuple(map(as_tuples, value)) if isinstance(value, list) else value

    pairs = items.items() if isinstance(items, dict) else items
    return tuple(sorted(((k, as_tuples(v)) for k, v in pairs), key=lambda kv: kv[0]))


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Static structure of a run. Changing any field recompiles.

    Update-to-data ratios are explicit: ``worker_updates_per_step`` gradient steps of
    the worker per environment transition (SPEC: 1), ``manager_updates_per_step`` per
    manager transition (SPEC: 1, i.e. one per c environment steps), and the same for
    the MDN (the paper: fitted at every manager step). With N parallel envs a manager
    period collects c*N worker and N manager transitions, after which
    ``round(worker_updates_per_step * c * N)`` worker and
    ``round(manager_updates_per_step * N)`` manager gradient steps run in order.
    ``worker_batch_size`` (default: ``batch_size``) sizes the worker's minibatch alone:
    on a GPU a small step is latency-bound, so fewer steps at a larger batch can sample
    as many transitions in less time (a reduced setting; timed only together with
    other reductions, docs/benchmarks.md).
    ``update_unroll`` unrolls each of the three gradient-step scans that many steps per
    loop iteration: the same updates (up to float summation order), fewer loop trips,
    a longer compile; a speed setting only, so a run may resume under another value.
    """

    env: str = "antpush"
    algo: str = "s3"
    seed: int = 0
    total_env_steps: int = 5_000_000
    num_envs: int = 64
    episodes_per_epoch: int = 1
    manager_period: int = 10
    hidden: tuple[int, ...] = (300, 300)
    batch_size: int = 128
    worker_batch_size: int | None = None
    worker_buffer_size: int = 200_000
    manager_buffer_size: int = 200_000
    worker_updates_per_step: float = 1.0
    manager_updates_per_step: float = 1.0
    mdn_updates_per_step: float = 1.0
    learning_starts: int = 5_000
    """env steps (per member) before updates begin; a run resumed without its replay
    buffers waits as long again after the resume"""
    actor_delay: int = 1
    off_policy_correction: bool = True
    correction_samples: int = 10
    update_unroll: int = 1
    time_limit: str = "terminal"
    mdn_components: int = 4
    mdn_target: str = "goal"
    mdn_hidden: tuple[int, ...] = (256, 256)
    cvar_samples: int = 64
    adjacency_k: int = 10
    adjacency_cell: float = 1.0
    adjacency_every: int = 50_000
    adjacency_train_steps: int = 2_000
    adjacency_batch: int = 64
    beta_schedule: str = "constant"
    num_eval_episodes: int = 50
    eval_every: int = 1
    env_overrides: tuple[tuple[str, Any], ...] = ()

    def validate(self, episode_length: int | None = None) -> None:
        """Reject inconsistent settings before anything is compiled."""
        if self.algo not in ALGORITHMS:
            raise ValueError(f"unknown algorithm {self.algo!r}; valid: {ALGORITHMS}")
        if self.time_limit not in TIME_LIMITS:
            raise ValueError(f"unknown time_limit {self.time_limit!r}; valid: {TIME_LIMITS}")
        if self.beta_schedule not in BETA_SCHEDULES:
            raise ValueError(
                f"unknown beta_schedule {self.beta_schedule!r}; valid: {BETA_SCHEDULES}"
            )
        if self.mdn_target not in MDN_TARGETS:
            raise ValueError(f"unknown mdn_target {self.mdn_target!r}; valid: {MDN_TARGETS}")
        if self.manager_period < 1:
            raise ValueError(f"manager_period (c) must be >= 1, got {self.manager_period}")
        positive = (
            "total_env_steps", "num_envs", "episodes_per_epoch", "batch_size",
            "worker_buffer_size", "manager_buffer_size", "actor_delay", "mdn_components",
            "cvar_samples", "adjacency_k", "adjacency_every", "adjacency_batch",
            "num_eval_episodes", "eval_every", "correction_samples", "update_unroll",
        )
        for name in positive:
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("worker_updates_per_step", "manager_updates_per_step",
                     "mdn_updates_per_step", "adjacency_cell"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.learning_starts < 0 or self.adjacency_train_steps < 0:
            raise ValueError("learning_starts and adjacency_train_steps must be >= 0")
        if any(h < 1 for h in self.hidden + self.mdn_hidden):
            raise ValueError("hidden layer sizes must be >= 1")
        if self.worker_batch_size is not None and self.worker_batch_size < 1:
            raise ValueError(f"worker_batch_size must be >= 1, got {self.worker_batch_size}")
        for name, batch in (("worker_buffer_size", self.worker_batch()),
                            ("manager_buffer_size", self.batch_size)):
            if batch > getattr(self, name):
                raise ValueError(
                    f"batch size {batch} is larger than {name} {getattr(self, name)}"
                )
        if self.adjacency_batch > self.worker_buffer_size:
            raise ValueError("adjacency_batch is larger than the worker buffer")
        if episode_length is not None:
            if episode_length % self.manager_period:
                raise ValueError(
                    f"manager_period {self.manager_period} must divide the episode length "
                    f"{episode_length}"
                )
            per_period = self.manager_period * self.num_envs
            if per_period > self.worker_buffer_size:
                raise ValueError(
                    f"one manager period inserts {per_period} worker transitions, more than "
                    f"worker_buffer_size {self.worker_buffer_size}"
                )
            if self.num_envs > self.manager_buffer_size:
                raise ValueError("num_envs is larger than manager_buffer_size")
            if self.steps_per_epoch(episode_length) > self.total_env_steps:
                raise ValueError(
                    f"one epoch ({self.steps_per_epoch(episode_length)} env steps) is longer "
                    f"than total_env_steps {self.total_env_steps}"
                )

    def steps_per_epoch(self, episode_length: int) -> int:
        """Environment steps (per population member) collected by one epoch."""
        return self.episodes_per_epoch * episode_length * self.num_envs

    def num_epochs(self, episode_length: int) -> int:
        """Whole epochs: ``total_env_steps`` rounded down to a multiple of an epoch (the
        run logs and ``summary.json`` records the steps this plans)."""
        return max(1, self.total_env_steps // self.steps_per_epoch(episode_length))

    def worker_batch(self) -> int:
        """The worker's minibatch: ``worker_batch_size``, or ``batch_size`` when unset."""
        return self.batch_size if self.worker_batch_size is None else self.worker_batch_size

    def worker_updates_per_period(self) -> int:
        return max(1, round(self.worker_updates_per_step * self.manager_period * self.num_envs))

    def manager_updates_per_period(self) -> int:
        return max(1, round(self.manager_updates_per_step * self.num_envs))

    def mdn_updates_per_period(self) -> int:
        return max(1, round(self.mdn_updates_per_step * self.num_envs))
