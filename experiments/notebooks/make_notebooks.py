"""Generate the figure notebooks (outputs empty): ``python experiments/notebooks/make_notebooks.py``.

Each notebook reads run directories from ``S3JAX_RUN`` (comma-separated) and calls
``s3jax.figures``; none trains. Edit this script, not the .ipynb files.
"""

from __future__ import annotations

from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).parent

SETUP = """\
%matplotlib inline
import os
from s3jax import figures

runs = figures.run_dirs_from_env("S3JAX_RUN")  # S3JAX_RUN=runs/a,runs/b
runs"""

NOTEBOOKS = {
    "fig3_learning_curves.ipynb": (
        "# Fig. 3: learning curves\n\n"
        "Evaluation success (any-step, the headline protocol; `eval/success_final` for "
        "HIRO's final-step protocol) against environment steps: mean over seeds with a "
        "+-1 SEM band, one line per algorithm (label without `-s<seed>`), one panel per "
        "task. Read from each run's `metrics.csv` only.",
        [
            'fig = figures.learning_curves(runs, metric="eval/success_any")\nfig',
            'fig = figures.learning_curves(runs, metric="eval/success_final")\nfig',
            "{k: (v['x'].tolist(), v['mean'].round(3).tolist(), v['sem'].round(3).tolist())\n"
            " for k, v in figures.curve_stats(runs).items()}",
        ],
    ),
    "fig4_horizon.ipynb": (
        "# Fig. 4: steps to finish under each manager period c\n\n"
        "Average evaluation steps to reach the goal (the episode length for episodes that "
        "never do): against environment steps, a line per run's `manager_period` (the "
        "paper's figure), then each run's final evaluation against c. "
        "Pass one run per c (e.g. AntMaze with c in {5, 10, 20, 50, 100}).",
        [
            "fig = figures.horizon_curves(runs)\nfig",
            "fig = figures.steps_to_finish_vs_c(runs)\nfig",
            "{k: dict(zip(v['c'].tolist(), v['values'].values()))\n"
            " for k, v in figures.horizon_stats(runs).items()}",
        ],
    ),
    "fig5_landing_states.ipynb": (
        "# Fig. 5: worker landing states\n\n"
        "Deterministic evaluation rollouts at the saved checkpoints: where the worker "
        "landed after c steps (s_{t+c} - s_t) relative to the subgoal g_t it was given, "
        "with the MDN's predicted mixture mean and 2-sigma ellipse of Sigma_mix. On "
        "AntPush the wedge g_y > |g_x| (subgoals from the start cell that push the block "
        "at (0, 8) up into the goal corridor) is shaded. `S3JAX_MEMBER` picks a member "
        "(default: the first S3 member of each run).",
        [
            'member = os.environ.get("S3JAX_MEMBER")\n'
            "member = int(member) if member and member.isdigit() else member\n"
            "for run in runs:\n"
            "    print(run, 'checkpoints:', figures.checkpoint_epochs(run))",
            "figs = [figures.landing_states(run, member=member) for run in runs]\n"
            "for fig in figs:\n"
            "    display(fig)",
            "{ep: round(d['miss'], 3) for ep, d in figs[0].s3jax_data.items()}",
        ],
    ),
    "fig6_subgoal_trajectories.ipynb": (
        "# Fig. 6: manager subgoal trajectories\n\n"
        "The manager's absolute subgoals s_t + g_t over 50 deterministic evaluation runs "
        "(episodes differ by reset noise), drawn on the top-down map of the task; S3 "
        "against HRAC (the first member of each algorithm found in the runs).",
        [
            'n = int(os.environ.get("S3JAX_EPISODES", "50"))\n'
            "fig = figures.subgoal_trajectories(runs, n=n)\nfig",
            "[(d['label'], d['epoch'], d['success_any']) for d in fig.s3jax_data]",
        ],
    ),
}


def build(name: str) -> nbformat.NotebookNode:
    intro, cells = NOTEBOOKS[name]
    nb = new_notebook(cells=[new_markdown_cell(intro), new_code_cell(SETUP)]
                      + [new_code_cell(c) for c in cells])
    for i, cell in enumerate(nb.cells):  # stable ids: regenerating gives no diff
        cell.id = f"{Path(name).stem.split('_')[0]}-{i}"
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    nb.metadata["language_info"] = {"name": "python"}
    return nb


def main() -> None:
    for name in NOTEBOOKS:
        path = HERE / name
        nbformat.write(build(name), path)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
