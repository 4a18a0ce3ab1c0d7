"""``make sweep ENV=antmaze SWEEP=experiments/sweeps/algos.yaml``: a population run.

Each member's metrics land in ``<run_dir>/metrics.csv`` labelled by member; orbax
checkpoints hold the whole population (``s3jax.load(run_dir, member=label)``).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import sys
from pathlib import Path

from s3jax.checkpoint import read_record
from s3jax.cli import trainer_summary
from s3jax.config import TrainConfig
from s3jax.run import run_population
from s3jax.sweep import check_fits, load_sweep, size_manager_buffers


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="antmaze")
    p.add_argument("--sweep", required=True, help="YAML file (see s3jax/sweep.py)")
    p.add_argument("--steps", type=int, default=None,
                   help="env steps per member (on --resume: default the saved run's)")
    p.add_argument("--name", default=None, help="run directory name under runs/")
    p.add_argument("--resume", action="store_true", help="continue runs/<name>")
    p.add_argument("--checkpoint-every", type=int, default=1, help="epochs between saves")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="override the sweep file, e.g. --set config.manager_period=20 "
                        "--set 'seeds=[0, 1]' (repeatable)")
    p.add_argument("--time-budget-s", type=float, default=None,
                   help="wall-clock seconds per compiled program (compile included): stop, "
                        "evaluate and checkpoint before it runs out; resume continues")
    p.add_argument("--manager-buffer-steps", type=int, default=None, metavar="N",
                   help="cut each program's manager buffer to the ceil(N / c) transitions "
                        "a run of N env steps stores (same training for runs <= N)")
    p.add_argument("--no-buffers", action="store_true",
                   help="checkpoints without replay buffers (small; resume refills them)")
    p.add_argument("--no-final-buffers", action="store_true",
                   help="a finished run's final checkpoint without its replay buffers "
                        "(GBs less to write; extending the run then refills them)")
    a = p.parse_args(argv)
    base = TrainConfig(env=a.env)
    if a.steps is not None:
        base = dataclasses.replace(base, total_env_steps=a.steps)
    try:
        populations = load_sweep(a.sweep, base, a.set)
        if a.manager_buffer_steps is not None:
            populations = size_manager_buffers(populations, a.manager_buffer_steps)
        needs = [check_fits(pop) for pop in populations]
    except (ValueError, MemoryError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    root = Path("runs") / (a.name or f"{a.env}-{Path(a.sweep).stem}-{stamp}")
    for pop, need in zip(populations, needs, strict=True):
        run_dir = root / f"c{pop.config.manager_period}" if len(populations) > 1 else root
        if (a.resume and a.steps is None and pop.config.total_env_steps == base.total_env_steps
                and (run_dir / "config.json").exists()):
            # A resumed run keeps its saved length unless --steps (or the sweep file) sets one.
            saved = read_record(run_dir)["config"]["total_env_steps"]
            pop = dataclasses.replace(
                pop, config=dataclasses.replace(pop.config, total_env_steps=saved))
        print(f"{len(pop.labels)} members: {', '.join(pop.labels)}; estimated device memory "
              f"{need['total'] / 2**30:.2f} GiB")
        trainer_summary(pop.config, len(pop.labels), run_dir)
        try:
            run_population(pop.config, pop.hypers, pop.seeds, pop.labels, run_dir=run_dir,
                           resume=a.resume, checkpoint_every=a.checkpoint_every,
                           time_budget_s=a.time_budget_s, save_buffers=not a.no_buffers,
                           final_buffers=not a.no_final_buffers)
        except (ValueError, FileExistsError, FileNotFoundError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
