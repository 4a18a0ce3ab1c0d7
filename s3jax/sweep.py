"""Populations: algorithms x seeds x traced hyperparameters in one compiled program.

A sweep file (YAML) names the members::

    algos: [hiro, hrac, s3]        # each a Hyper preset (they differ by coefficients)
    seeds: [0, 1, 2, 3, 4]
    hyper:                         # Hyper fields; a list is swept (cartesian product)
      beta: [0.05, 0.1]
    algo_hyper:                    # one algorithm's own fixed Hyper fields, over its preset
      s3: {beta: 5.0}
    config:                        # TrainConfig fields; static, so one value each
      num_envs: 256
      env_overrides: {speed: 0.5}  # the env's own config fields (envs_mjx.make)

Every member is one (algo, hyper combination, seed); its label is
``<algo>[-<field><value>...]-s<seed>``, an ``algo_hyper`` field tagged first. ``hyper``
applies to every algorithm (a swept beta gives HRAC and HIRO members a beta too, as
their labels say); ``algo_hyper`` sets one algorithm's fields alone, e.g. S3 at beta 5
beside HRAC and HIRO at their presets, and wins over a fixed ``hyper`` field. Structural settings cannot vary inside one
program and are refused, except ``manager_period`` (c): a list of c values runs one
compiled program per value, one after another, each in ``<run_dir>/c<value>``.
Before compiling, the device memory the population needs is estimated and a sweep
that cannot fit is refused, saying by how much.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import yaml

from s3jax.config import (
    ALGORITHMS,
    Hyper,
    TrainConfig,
    algorithm_hyper,
    env_overrides_from,
    stack_hypers,
)

SWEEP_KEYS = ("algos", "seeds", "hyper", "algo_hyper", "config")


@dataclasses.dataclass(frozen=True)
class Population:
    config: TrainConfig
    hypers: list[Hyper]
    seeds: list[int]
    labels: list[str]


def _fmt(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def parse_sweep(spec: dict, base: TrainConfig) -> list[Population]:
    """Members of a sweep; one :class:`Population` per manager period c."""
    unknown = set(spec) - set(SWEEP_KEYS)
    if unknown:
        raise ValueError(f"unknown sweep key(s) {sorted(unknown)}; valid: {SWEEP_KEYS}")
    algos = list(spec.get("algos", [base.algo]))
    for a in algos:
        if a not in ALGORITHMS:
            raise ValueError(f"unknown algorithm {a!r}; valid: {ALGORITHMS}")
    seeds = [int(s) for s in spec.get("seeds", [base.seed])]
    hyper_spec = dict(spec.get("hyper") or {})
    valid_hyper = {f.name for f in dataclasses.fields(Hyper)}
    bad = set(hyper_spec) - valid_hyper
    if bad:
        raise ValueError(f"unknown hyperparameter(s) {sorted(bad)}; valid: {sorted(valid_hyper)}")
    algo_spec = _algo_hyper(spec.get("algo_hyper") or {}, algos, valid_hyper, hyper_spec)
    config_spec = dict(spec.get("config") or {})
    valid_config = {f.name for f in dataclasses.fields(TrainConfig)}
    bad = set(config_spec) - valid_config
    if bad:
        raise ValueError(f"unknown config field(s) {sorted(bad)}; valid: {sorted(valid_config)}")
    periods = config_spec.pop("manager_period", base.manager_period)
    periods = list(periods) if isinstance(periods, list) else [periods]
    if "env_overrides" in config_spec:
        overrides = config_spec["env_overrides"]
        if not isinstance(overrides, dict):
            raise ValueError("config.env_overrides must be a mapping of env config fields")
        config_spec["env_overrides"] = env_overrides_from(overrides)
    for name, value in config_spec.items():
        if isinstance(value, list) and name not in ("hidden", "mdn_hidden"):
            raise ValueError(
                f"structural setting {name!r} cannot vary within one compiled sweep "
                f"(got {value}); run one sweep per value"
            )
        if name in ("hidden", "mdn_hidden"):
            config_spec[name] = tuple(value)
    swept = {k: v for k, v in hyper_spec.items() if isinstance(v, list)}
    fixed = {k: v for k, v in hyper_spec.items() if not isinstance(v, list)}
    grid = [dict(zip(swept, combo, strict=True)) for combo in itertools.product(*swept.values())]
    populations = []
    for c in periods:
        config = dataclasses.replace(base, **config_spec, manager_period=int(c))
        hypers, member_seeds, labels = [], [], []
        for algo in algos:
            own = algo_spec.get(algo, {})
            for combo in grid:
                tag = "".join(f"-{k}{_fmt(v)}" for k, v in {**own, **combo}.items())
                for seed in seeds:
                    hypers.append(algorithm_hyper(algo, **{**fixed, **own, **combo}))
                    member_seeds.append(seed)
                    labels.append(f"{algo}{tag}-s{seed}")
        populations.append(Population(config, hypers, member_seeds, labels))
    return populations


def _algo_hyper(spec: Any, algos: list[str], valid: set[str],
                hyper_spec: dict) -> dict[str, dict]:
    """The sweep's ``algo_hyper`` checked: ``{algo: {field: value}}`` for algorithms of
    the sweep, fixed values of Hyper fields that ``hyper`` does not sweep."""
    if not isinstance(spec, dict) or not all(isinstance(v, dict) for v in spec.values()):
        raise ValueError("algo_hyper maps an algorithm to its Hyper fields, "
                         "e.g. {s3: {beta: 5.0}}")
    for algo, fields in spec.items():
        if algo not in algos:
            raise ValueError(f"algo_hyper names {algo!r}, not one of the sweep's algos {algos}")
        bad = set(fields) - valid
        if bad:
            raise ValueError(f"unknown hyperparameter(s) {sorted(bad)} in algo_hyper.{algo}; "
                             f"valid: {sorted(valid)}")
        swept = sorted(k for k, v in fields.items() if isinstance(v, list)
                       or isinstance(hyper_spec.get(k), list))
        if swept:
            raise ValueError(f"algo_hyper.{algo} fields {swept} are swept (a list, here or in "
                             "hyper): algo_hyper holds one algorithm's fixed values")
    return {algo: dict(fields) for algo, fields in spec.items()}


def load_sweep(path: str | Path, base: TrainConfig,
               overrides: Sequence[str] = ()) -> list[Population]:
    """Populations of a sweep file; ``overrides`` are ``section.field=value`` strings
    (YAML values) replacing the file's entries, e.g. ``config.manager_period=20``."""
    spec = yaml.safe_load(Path(path).read_text()) or {}
    if not isinstance(spec, dict):
        raise ValueError(f"{path}: a sweep file is a mapping with keys {SWEEP_KEYS}")
    return parse_sweep(apply_overrides(spec, overrides), base)


def apply_overrides(spec: dict, overrides: Sequence[str]) -> dict:
    """``["config.num_envs=32", "seeds=[0, 1]", "hyper.beta=[0.1, 1]"]`` onto a sweep spec."""
    spec = {k: (dict(v) if isinstance(v, dict) else v) for k, v in spec.items()}
    for item in overrides:
        name, sep, value = item.partition("=")
        section, _, field = name.strip().partition(".")
        nested = section in ("hyper", "algo_hyper", "config")
        if not sep or section not in SWEEP_KEYS or nested != bool(field):
            raise ValueError(
                f"override {item!r}: expected algos=..., seeds=..., hyper.<field>=..., "
                "algo_hyper.<algo>={<field>: ...} or config.<field>=..."
            )
        parsed = yaml.safe_load(value)
        if field:
            spec[section] = {**(spec.get(section) or {}), field: parsed}
        else:
            spec[section] = parsed
    return spec


def size_manager_buffers(populations: Sequence[Population], steps: int) -> list[Population]:
    """Each population's manager buffer cut to the ``ceil(steps / c)`` transitions a run
    of ``steps`` env steps per member stores, never above its configured size.

    Training is unchanged for runs of at most ``steps``: the smaller buffer never fills,
    and ``replay_sample`` draws from the filled part alone. What shrinks is memory and a
    checkpoint with buffers: at c = 100 the default 200,000 c-step sequences are 2.9 GiB
    a member (AntMaze), 5M steps need 50,000 of them."""
    if steps < 1:
        raise ValueError(f"manager buffer steps must be >= 1, got {steps}")
    out = []
    for pop in populations:
        c = pop.config.manager_period
        size = min(pop.config.manager_buffer_size, -(-steps // c))
        out.append(dataclasses.replace(
            pop, config=dataclasses.replace(pop.config, manager_buffer_size=size)))
    return out


def estimate_bytes(population: Population) -> dict[str, int]:
    """Device bytes the population needs: train state (buffers included) and env states.

    Training state is exact (``jax.eval_shape``; held twice around a donated epoch is
    avoided, once for the carry inside the scan); environment and rollout memory is
    estimated as 4 copies of the batched env state (the scan carry, c-step outputs,
    evaluation), which over-counts rather than under-counts.
    """
    from s3jax.train import make_train

    trainer = make_train(population.config)
    hyper = stack_hypers(population.hypers)
    keys = jnp.stack([jax.random.PRNGKey(s) for s in population.seeds])
    state = jax.eval_shape(trainer.init_population, keys, hyper)
    state_bytes = sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(state))
    n = len(population.seeds) * population.config.num_envs
    env_state = jax.eval_shape(jax.vmap(trainer.env.reset), jax.random.split(keys[0], n))
    env_bytes = 4 * sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(env_state))
    return {"state": state_bytes, "env": env_bytes, "total": state_bytes + env_bytes}


def check_fits(population: Population, device=None) -> dict[str, int]:
    """Refuse a population whose estimate exceeds the device's memory limit."""
    need = estimate_bytes(population)
    device = device or jax.devices()[0]
    stats = device.memory_stats() if hasattr(device, "memory_stats") else None
    limit = (stats or {}).get("bytes_limit")
    if limit is not None and need["total"] > limit:
        gib = 2**30
        raise MemoryError(
            f"population of {len(population.labels)} members needs about "
            f"{need['total'] / gib:.1f} GiB (state {need['state'] / gib:.1f}, envs "
            f"{need['env'] / gib:.1f}) but {device.device_kind} has {limit / gib:.1f} GiB: "
            f"{(need['total'] - limit) / gib:.1f} GiB too much; use fewer members, "
            f"smaller buffers or fewer num_envs"
        )
    return need
