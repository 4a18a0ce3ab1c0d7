"""Write the paper's figures (SPEC 5) for run directories as PNG; no Jupyter, no training.

    python experiments/figures.py runs/antmaze-s3 runs/antmaze-hrac [--out docs/figures]

(``make figures RUN=runs/<name>``.) Writes, under ``--out``:

* ``fig3_learning_curves.png``: every run's members, one panel per task (skipped, with
  a note, for runs of one algorithm at several manager periods c: a horizon study).
* ``fig4_steps_to_finish_curves.png``: steps to finish against environment steps, a line
  per manager period c (the paper's Fig. 4), and ``fig4_steps_to_finish_vs_c.png``: the
  final evaluation's against c (``--horizon-metric eval/final_distance`` adds
  ``fig4_final_distance_curves.png`` and ``fig4_final_distance_vs_c.png``).
* ``fig5_landing_states_<run>_<label>.png`` per run: its first S3 member (``--member``
  to choose), at its saved checkpoints (``--epochs`` to choose), or, for a run whose
  checkpoints stayed on another machine, at the evaluations saved in ``<run>/eval``.
* ``fig6_subgoal_trajectories_<task>.png`` per task: the first member of each algorithm
  over all runs of that task, or the members ``--fig6-members`` names of each run (e.g.
  ``--fig6-members s3-s3 hrac-s3 hiro-s3`` for the seed whose HRAC succeeds).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

from s3jax import figures  # noqa: E402


def main(argv: list[str] | None = None) -> list[Path]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path, help="run directories (runs/<name>)")
    parser.add_argument("--out", type=Path, default=Path("docs/figures"))
    parser.add_argument("--member", default=None,
                        help="Fig. 5 member (index or label); default: the first S3 member")
    parser.add_argument("--epochs", type=int, nargs="*", default=None,
                        help="Fig. 5 checkpoint epochs; default: the saved ones")
    parser.add_argument("--n", type=int, default=50, help="Fig. 6 evaluation runs per panel")
    parser.add_argument("--fig6-members", nargs="+", default=None, metavar="MEMBER",
                        help="Fig. 6 panels: these members (labels or indices) of every "
                             "run; default: each algorithm's first member")
    parser.add_argument("--seed", type=int, default=0, help="evaluation key")
    parser.add_argument("--dpi", type=int, default=130)
    parser.add_argument("--horizon-metric", nargs="*", default=[],
                        help="Fig. 4 also against these logged metrics, e.g. "
                             "eval/final_distance: fig4_<metric>_curves.png and "
                             "fig4_<metric>_vs_c.png")
    args = parser.parse_args(argv)
    for run in args.runs:
        if not (run / "config.json").exists():
            parser.error(f"{run} is not a run directory (no config.json)")
    member = args.member
    if member is not None and member.isdigit():
        member = int(member)
    fig6_members = [int(m) if m.isdigit() else m for m in args.fig6_members or []]
    for run in args.runs:  # a typo fails here, not after the other figures
        for m in fig6_members:
            try:
                figures.member_index(run, m)
            except ValueError as e:
                parser.error(f"--fig6-members: {e}")
    args.out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []

    def save(fig, name: str) -> None:
        path = args.out / name
        fig.savefig(path, dpi=args.dpi)
        written.append(path)
        print(f"wrote {path}", flush=True)

    t0 = time.time()
    logged = [r for r in args.runs if (r / "metrics.csv").exists()]
    for run in sorted(set(args.runs) - set(logged)):
        print(f"skip Fig. 3/4 for {run}: no metrics.csv", file=sys.stderr)
    if logged:
        if mixed := figures.several_periods(logged):
            print(f"skip Fig. 3, which pools an algorithm's seeds: {mixed}; "
                  "fig4_*_curves.png draws a line per c", file=sys.stderr)
        else:
            save(figures.learning_curves(logged), "fig3_learning_curves.png")
        for metric in ["eval/steps_to_finish", *args.horizon_metric]:
            name = metric.rsplit("/", 1)[-1]
            save(figures.horizon_curves(logged, metric=metric), f"fig4_{name}_curves.png")
            save(figures.steps_to_finish_vs_c(logged, metric=metric), f"fig4_{name}_vs_c.png")
    by_env = defaultdict(list)
    for run in args.runs:
        by_env[figures.read_config(run)["config"]["env"]].append(run)
        if not figures.checkpoint_epochs(run) and not figures.eval_record_epochs(run):
            print(f"skip Fig. 5/6 for {run}: no checkpoints or evaluation records",
                  file=sys.stderr)
            continue
        m = figures.default_member(run) if member is None else member
        fig = figures.landing_states(run, member=m, epochs=args.epochs, key=args.seed)
        label = next(iter(fig.s3jax_data.values()))["label"]
        save(fig, f"fig5_landing_states_{run.resolve().name}_{label}.png")
    for env, runs in sorted(by_env.items()):
        runs = [r for r in runs if figures.checkpoint_epochs(r) or figures.eval_record_epochs(r)]
        if runs:
            if fig6_members:
                runs = [(r, m) for r in runs for m in fig6_members]
            save(figures.subgoal_trajectories(runs, n=args.n, key=args.seed),
                 f"fig6_subgoal_trajectories_{env}.png")
    print(f"{len(written)} figures in {time.time() - t0:.0f}s", flush=True)
    return written


if __name__ == "__main__":
    main()
