"""Print the paper's Table 1 and each row's provenance for run directories, as markdown.

    python experiments/table1.py runs/antmaze-table1 runs/antpush-table1 [--out table1.md]
    python experiments/table1.py runs/antmaze-fast5m --failures [--by-member]
    python experiments/table1.py runs/antmaze-shaping --turns
    python experiments/table1.py runs/antmaze-beta-scale --postures
    python experiments/table1.py runs/antmaze-fast-fixed --curve [--last 3]
    python experiments/table1.py runs/antmaze-fast-fixed runs/antmaze-beta5 --curve --common --last 99
    python experiments/table1.py runs/antpush-x-s3 runs/antpush-x-hiro runs/antpush-x-hrac --merge
    python experiments/table1.py runs/antmaze-beta5 runs/antmaze-beta5-s5 --merge --paired --last 99
    python experiments/table1.py runs/antmaze-horizon1536k-c* --horizon
    python experiments/table1.py runs/antmaze-horizon5m-c5 runs/antmaze-fixed-s5 --curve --metric eval/steps_to_finish

(``make table RUNS="runs/a runs/b"``.) Each run gives two rows (any-step and final-step
success at its last evaluation, mean ± SEM over seeds) beside the paper's numbers, and a
provenance row (card, date, compile, epoch and evaluation times, env steps/s) from its
``summary.json``: the layout of ``docs/results.md``. ``--merge`` makes one row of a
task's runs that split one population by algorithm or by seed (the same config and
physics, evaluated last at the same env steps, no member twice), e.g. a row run one
algorithm per device session, or five more seeds of each arm run later.
``--failures`` adds, per run and algorithm, how the failed episodes of its last
evaluation record fail; ``--turns`` where and under which subgoals its ants first
turn over, beside the base rates; ``--postures`` the MDN's dispersion Psi for an ant
upright and on its back, and what a plain penalty at the run's beta charges less for the
latter. ``--by-member`` gives these three per member (seed) instead of per algorithm.
``--curve`` adds each run's any-step success at every evaluation (and the
share of ants ending on their backs), closing with each algorithm's mean over seeds of
each seed's mean over the last ``--last`` evaluations; ``--common`` keeps only the env
steps every given run evaluated, to compare runs evaluated at different intervals, and
with ``--merge`` a task's runs give one curve of their pooled members. ``--paired``
adds each pair of algorithms' seed-by-seed difference (a seed's members start from the
same networks and keys), at the last evaluation and over the last ``--last``.
``--metric`` makes ``--curve`` and ``--paired`` follow another evaluation metric than
any-step success: final-step success, steps to finish or the distance to the goal.
``--horizon`` adds the horizon study (Fig. 4) as rows per manager period c: steps to
finish, success and distance at the final evaluation, training success at the last
epoch, mean ± SEM over seeds (the numbers ``figures.py`` plots against c).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from s3jax import tables


def main(argv: list[str] | None = None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path, help="run directories (runs/<name>)")
    parser.add_argument("--out", type=Path, default=None, help="also write the markdown here")
    parser.add_argument("--failures", action="store_true",
                        help="also how each run's failed evaluation episodes fail, from its "
                             "last evaluation record")
    parser.add_argument("--turns", action="store_true",
                        help="also where the evaluation ants first turn over and under "
                             "which subgoals, against base rates (Ant tasks)")
    parser.add_argument("--postures", action="store_true",
                        help="also S3's dispersion Psi for evaluation ants upright and on "
                             "their backs (Ant tasks)")
    parser.add_argument("--by-member", action="store_true",
                        help="--failures, --turns and --postures per member (seed) instead "
                             "of per algorithm")
    parser.add_argument("--curve", action="store_true",
                        help="also any-step success at every evaluation, and the mean "
                             "over seeds of each seed's last --last evaluations")
    parser.add_argument("--last", type=int, default=3,
                        help="evaluations per seed averaged by --curve (default 3)")
    parser.add_argument("--common", action="store_true",
                        help="--curve only at env steps every given run evaluated")
    parser.add_argument("--paired", action="store_true",
                        help="also each pair of algorithms' seed-by-seed difference, at "
                             "the last evaluation and over each seed's last --last")
    parser.add_argument("--metric", default="eval/success_any", choices=tables.CURVE_METRICS,
                        help="the evaluation metric --curve and --paired follow (default "
                             "any-step success)")
    parser.add_argument("--horizon", action="store_true",
                        help="also the horizon study (Fig. 4): each manager period c's steps "
                             "to finish, success and distance at the final evaluation")
    parser.add_argument("--merge", action="store_true",
                        help="one row per task from runs that split its population by "
                             "algorithm or seed (same config, physics and last evaluated "
                             "step)")
    args = parser.parse_args(argv)
    if args.by_member and not (args.failures or args.turns or args.postures):
        parser.error("--by-member splits --failures, --turns or --postures: give one of them")
    if args.metric != "eval/success_any" and not (args.curve or args.paired):
        parser.error("--metric is the metric of --curve or --paired: give one of them")
    for run in args.runs:
        if not (run / "config.json").exists():
            parser.error(f"{run} is not a run directory (no config.json)")
    try:
        text = (f"{tables.table1(args.runs, merge=args.merge)}\nProvenance:\n\n"
                f"{tables.provenance(args.runs)}")
        if args.failures:
            text += f"\nFailed evaluation episodes:\n\n{tables.failures(args.runs, args.by_member)}"
        if args.turns:
            text += f"\nFirst turns over:\n\n{tables.turns(args.runs, args.by_member)}"
        if args.postures:
            text += f"\nDispersion by posture:\n\n{tables.postures(args.runs, args.by_member)}"
        if args.curve:
            curve = tables.curve(args.runs, args.last, args.common, args.merge, args.metric)
            text += f"\nEvaluations over training ({args.metric}):\n\n{curve}"
        if args.paired:
            paired = tables.paired(args.runs, args.last, args.common, args.merge, args.metric)
            text += f"\nSeed-paired differences ({args.metric}):\n\n{paired}"
        if args.horizon:
            text += f"\nHorizon study (Fig. 4):\n\n{tables.horizon(args.runs)}"
    except (ValueError, FileNotFoundError) as e:
        parser.error(str(e))
    print(text, end="")
    if args.out is not None:
        args.out.write_text(text)
    return text


if __name__ == "__main__":
    main(sys.argv[1:])
