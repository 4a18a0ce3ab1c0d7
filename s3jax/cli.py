"""Command line: ``python -m s3jax.cli --env antpush --algo s3 [--config.FIELD V ...]``.

Every :class:`~s3jax.config.TrainConfig` field is settable as ``--config.<field>``
and every :class:`~s3jax.config.Hyper` field as ``--hyper.<field>`` (on top of the
algorithm's preset). Bad values are rejected before anything is compiled.
"""

from __future__ import annotations

import dataclasses
import datetime
import sys
from pathlib import Path

import tyro

from s3jax.config import ALGORITHMS, Hyper, TrainConfig, algorithm_hyper, env_overrides_from

_TYPES = {float: float | None, bool: bool | None, str: str | None, int: int | None}
HyperOverrides = dataclasses.make_dataclass(
    "HyperOverrides",
    [(f.name, _TYPES[type(f.default)], dataclasses.field(default=None))
     for f in dataclasses.fields(Hyper)],
    frozen=True,
)
HyperOverrides.__doc__ = "Overrides of the algorithm's Hyper preset (unset: the preset)."


@dataclasses.dataclass(frozen=True)
class TrainArgs:
    """Train one algorithm on one env, one or more seeds in one compiled program."""

    env: str = "antpush"
    algo: str = "s3"
    steps: int | None = None
    """total environment steps per member (default: config.total_env_steps)"""
    seeds: tuple[int, ...] = (0,)
    name: str | None = None
    """run directory name under runs/ (default: <env>-<algo>-<timestamp>)"""
    env_override: tuple[str, ...] = ()
    """env config fields as KEY=VALUE (a YAML value), e.g. ls_iterations=4 (envs_mjx.make)"""
    resume: Path | None = None
    """continue the run in this directory from its last checkpoint"""
    checkpoint_every: int = 1
    keep_checkpoints: int = 3
    save_buffers: bool = True
    final_buffers: bool = True
    """a finished run's final checkpoint holds the replay buffers (off: GBs less to write; extending the run refills them)"""
    time_budget_s: float | None = None
    """wall-clock budget (compile included): stop, evaluate and checkpoint before it ends"""
    config: TrainConfig = TrainConfig()
    hyper: HyperOverrides = HyperOverrides()  # type: ignore[valid-type]


def parse_env_overrides(items: tuple[str, ...]) -> dict:
    """``("ls_iterations=4", "integrator=rk4")`` -> ``{"ls_iterations": 4, ...}`` (YAML values)."""
    import yaml

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--env-override takes KEY=VALUE, got {item!r}")
        out[key.strip()] = yaml.safe_load(value)
    return out


def build(args: TrainArgs) -> tuple[TrainConfig, list[Hyper], list[int], list[str], Path, bool]:
    if args.algo not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {args.algo!r}; valid: {ALGORITHMS}")
    config = dataclasses.replace(args.config, env=args.env, algo=args.algo)
    if args.env_override:
        config = dataclasses.replace(config, env_overrides=env_overrides_from(
            {**dict(config.env_overrides), **parse_env_overrides(args.env_override)}))
    if args.steps is not None:
        config = dataclasses.replace(config, total_env_steps=args.steps)
    overrides = {k: v for k, v in dataclasses.asdict(args.hyper).items() if v is not None}
    hyper = algorithm_hyper(args.algo, **overrides)
    seeds = list(args.seeds)
    labels = [f"{args.algo}-s{s}" for s in seeds]
    if args.resume is not None:
        run_dir, resume = Path(args.resume), True
    else:
        stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        run_dir, resume = Path("runs") / (args.name or f"{args.env}-{args.algo}-{stamp}"), False
    return config, [hyper] * len(seeds), seeds, labels, run_dir, resume


def resume_settings(args: TrainArgs, asked: TrainConfig
                    ) -> tuple[TrainConfig, list[Hyper], list[int], list[str], bool]:
    """What ``--resume RUN`` trains: the saved run, with the settings a resume may change.

    ``asked`` is the configuration the flags describe (:func:`build`). A flag left at its
    default keeps the saved value. ``--steps`` and the resumable
    ``--config`` fields (``RESUMABLE_FIELDS``: length, evaluation cadence and size, update
    unrolling) apply. Any other ``--config`` or ``--hyper`` value that differs from the
    saved run is refused, before anything compiles. ``--env``, ``--algo`` and ``--seeds``
    name the run being created, so the saved run's are used (with a warning where given
    and different). Whether checkpoints hold buffers is the saved run's choice.
    """
    from s3jax.checkpoint import RESUMABLE_FIELDS, config_from_record, read_record

    record = read_record(Path(args.resume))
    saved_config, saved_hypers, labels = config_from_record(record)
    seeds = [int(s) for s in record.get("seeds", [lab.rsplit("-s", 1)[1] for lab in labels])]
    default, config, refused = TrainConfig(), saved_config, []
    for f in dataclasses.fields(TrainConfig):
        if f.name in ("env", "algo", "total_env_steps"):
            continue
        value, saved = getattr(asked, f.name), getattr(saved_config, f.name)
        if value == getattr(default, f.name) or value == saved:
            continue
        if f.name in RESUMABLE_FIELDS:
            config = dataclasses.replace(config, **{f.name: value})
        else:
            refused.append(f"config.{f.name}: saved {saved!r} vs now {value!r}")
    if args.steps is not None:
        config = dataclasses.replace(config, total_env_steps=args.steps)
    for name, value in dataclasses.asdict(args.hyper).items():
        saved = {getattr(h, name) for h in saved_hypers}
        if value is not None and saved != {value}:
            refused.append(f"hyper.{name}: saved {sorted(saved, key=str)} vs now {value!r}")
    if refused:
        raise ValueError(f"{args.resume} was trained with other settings; refusing to "
                         "resume:\n  " + "\n  ".join(refused))
    defaults = TrainArgs()
    for name, given, default_value, saved in (
        ("env", args.env, defaults.env, saved_config.env),
        ("algo", args.algo, defaults.algo, saved_config.algo),
        ("seeds", list(args.seeds), list(defaults.seeds), seeds),
    ):
        if given not in (default_value, saved):
            print(f"warning: --{name} {given} ignored: {args.resume} continues with {saved}",
                  file=sys.stderr)
    return config, saved_hypers, seeds, labels, bool(record.get("save_buffers", True))


def main(argv: list[str] | None = None) -> int:
    args = tyro.cli(TrainArgs, args=argv)
    try:
        config, hypers, seeds, labels, run_dir, resume = build(args)
        save_buffers = args.save_buffers
        if resume:
            config, hypers, seeds, labels, save_buffers = resume_settings(args, config)
        import envs_mjx

        config.validate(episode_length=envs_mjx.make(config.env, **dict(config.env_overrides))
                        .episode_length)
    except (ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    from s3jax.run import run_population

    trainer_summary(config, len(seeds), run_dir)
    try:
        result = run_population(
            config, hypers, seeds, labels, run_dir=run_dir, resume=resume,
            checkpoint_every=args.checkpoint_every, keep_checkpoints=args.keep_checkpoints,
            save_buffers=save_buffers, final_buffers=args.final_buffers,
            time_budget_s=args.time_budget_s,
        )
    except (ValueError, FileExistsError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    last = result.history[-1] if result.history else {}
    if "eval/success_any" in last:
        print(f"final eval success (any-step) per member: {last['eval/success_any']}")
    print(f"run directory: {run_dir}")
    return 0


def trainer_summary(config: TrainConfig, members: int, run_dir: Path) -> None:
    """Print the update-to-data ratios and sizes, so every log states them."""
    c, n = config.manager_period, config.num_envs
    print(
        f"env={config.env} algo={config.algo} members={members} num_envs={n} c={c} "
        f"steps={config.total_env_steps:,} time_limit={config.time_limit}\n"
        f"UTD: worker {config.worker_updates_per_period()} grad steps per {c * n} transitions "
        f"({config.worker_updates_per_period() / (c * n):.3f}/step, batch {config.worker_batch()}); "
        f"manager {config.manager_updates_per_period()} per {n} manager transitions "
        f"({config.manager_updates_per_period() / n:.3f}, batch {config.batch_size}); MDN {config.mdn_updates_per_period()}"
        f" per {n}\nrun dir: {run_dir}",
        flush=True,
    )


if __name__ == "__main__":
    sys.exit(main())
