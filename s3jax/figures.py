"""The paper's figures (SPEC 5) from a run directory: ``metrics.csv`` and checkpoints only.

Nothing here trains. Each function takes run directories (``runs/<name>/`` as written by
:func:`s3jax.run.run_population`) and returns a :class:`matplotlib.figure.Figure` (built
without pyplot, so no global state and no display backend is needed). The numbers each
figure draws are also attached as ``fig.s3jax_data`` so that tests and notebooks can
read them back without parsing artists.

* :func:`learning_curves` (Fig. 3): an evaluation metric against environment steps, the
  mean over seeds with a +-1 SEM band, one line per algorithm, one panel per task.
* :func:`horizon_curves` (Fig. 4 as the paper draws it): evaluation steps to finish
  against environment steps, one line per manager period c (each run's ``config.json``),
  mean +- SEM over that c's seeds; :func:`steps_to_finish_vs_c` reads the same runs'
  final evaluation against c.
* :func:`landing_states` (Fig. 5): worker landing displacements s_{t+c} - s_t and the
  subgoals g_t of deterministic evaluation rollouts at several checkpoints, with the MDN's
  predicted mixture mean and 2-sigma covariance ellipse; AntPush's hazard shaded.
* :func:`subgoal_trajectories` (Fig. 6): the manager's absolute subgoals s_t + g_t over
  evaluation runs on the top-down map, one panel per algorithm (S3, HRAC, ...).

Conventions: a member's *algorithm* is its label without the trailing ``-s<seed>``
(``s3-s0`` -> ``s3``); members of the same algorithm and task, across all given run
directories, are the seeds averaged. SEM = sample std (ddof 1) / sqrt(n); 0 for n = 1.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import re
from collections import defaultdict
from collections.abc import Iterable, Sequence
from pathlib import Path

import jax
import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure
from matplotlib.patches import Ellipse, Polygon, Rectangle

from s3jax import coarse_dynamics as cd

ALGORITHM_ORDER = ("s3", "hrac", "hiro")
COLOURS = {"s3": "tab:red", "hrac": "tab:blue", "hiro": "tab:green"}
_FALLBACK = ("tab:purple", "tab:orange", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")

# AntPush hazard (Fig. 5). The block starts at (0, 8), directly above the start cell
# (centre (0, 0)). A subgoal issued from the start cell that points into the block, i.e.
# within 45 degrees of +y (the wedge g_y > |g_x|), makes the ant push the block up into
# the goal corridor (0, 16), where it cannot be moved back: the task becomes unsolvable.
# We shade that wedge in displacement coordinates and report the fraction of subgoals
# (and of landings) that fall in it, counting only periods that start in the start cell.
HAZARD_START_CELL = ((-4.0, 4.0), (-4.0, 4.0))  # x and y range of the start cell


def in_hazard(displacement: np.ndarray) -> np.ndarray:
    """AntPush hazard wedge: ``d_y > |d_x|`` (heads into the block above the start)."""
    d = np.asarray(displacement)
    return d[..., 1] > np.abs(d[..., 0])


# ---------------------------------------------------------------------------- inputs
def run_dirs_from_env(var: str = "S3JAX_RUN") -> list[Path]:
    """Run directories from a comma-separated environment variable (notebooks)."""
    value = os.environ.get(var, "").strip()
    if not value:
        raise RuntimeError(
            f"set {var} to a run directory (or a comma-separated list), e.g. "
            f"{var}=runs/antmaze-s3 jupyter lab"
        )
    return [Path(p.strip()) for p in value.split(",") if p.strip()]


MEMBER_LABEL = re.compile(r"(.*)-s(\d+)")  # a member's label: <algorithm>-s<seed>


def algorithm_of(label: str) -> str:
    """``s3-s0`` -> ``s3``: the label without its trailing ``-s<seed>``."""
    m = MEMBER_LABEL.fullmatch(label)
    return m.group(1) if m else label


def seed_of(label: str) -> int | None:
    """``s3-beta5-s7`` -> 7: the seed of the label's trailing ``-s<seed>``, or None."""
    m = MEMBER_LABEL.fullmatch(label)
    return int(m.group(2)) if m else None


def read_config(run_dir: str | Path) -> dict:
    """The run's ``config.json`` record (``config``, ``hypers``, ``labels``)."""
    path = Path(run_dir) / "config.json"
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: {run_dir} is not a run directory")
    return json.loads(path.read_text())


def read_metrics(run_dir: str | Path) -> list[dict]:
    """Rows of ``metrics.csv``; numeric cells as float, empty cells as NaN."""
    path = Path(run_dir) / "metrics.csv"
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: has {run_dir} logged an epoch yet?")
    rows = []
    with open(path, newline="") as f:
        for raw in csv.DictReader(f):
            row = {}
            for k, v in raw.items():
                if k == "label":
                    row[k] = v
                elif k in ("epoch", "member"):
                    row[k] = int(v)
                else:
                    row[k] = float(v) if v not in ("", None) else math.nan
            rows.append(row)
    return rows


def checkpoint_epochs(run_dir: str | Path) -> dict[int, bool]:
    """Saved epochs -> whether only the *best* manager holds it (pass ``best=True``)."""
    root = Path(run_dir) / "checkpoints"

    def epochs(sub: str) -> set[int]:
        d = root / sub
        return {int(p.name) for p in d.iterdir() if p.name.isdigit()} if d.is_dir() else set()

    latest, best = epochs("latest"), epochs("best")
    return {e: e not in latest for e in sorted(latest | best)}


def default_member(run_dir: str | Path) -> int:
    """The first S3 member of a run (index), an S3 variant arm such as ``s3-beta5`` of a
    sweep included, else member 0."""
    labels = read_config(run_dir)["labels"]
    for i, label in enumerate(labels):
        if algorithm_of(label).split("-")[0] == "s3":
            return i
    return 0


def eval_record_epochs(run_dir: str | Path) -> list[int]:
    """Epochs with a saved evaluation record (``<run_dir>/eval/epoch_*.npz``)."""
    d = Path(run_dir) / "eval"
    if not d.is_dir():
        return []
    return sorted(int(p.stem.split("_")[1]) for p in d.glob("epoch_*.npz"))


def read_eval_record(run_dir: str | Path, epoch: int | None = None) -> dict[str, np.ndarray]:
    """One evaluation record (the latest if ``epoch`` is None); arrays have a member axis."""
    epochs = eval_record_epochs(run_dir)
    if not epochs:
        raise FileNotFoundError(f"no evaluation records under {run_dir}/eval")
    epoch = epochs[-1] if epoch is None else epoch
    if epoch not in epochs:
        raise ValueError(f"no evaluation record of epoch {epoch} in {run_dir}; saved: {epochs}")
    with np.load(Path(run_dir) / "eval" / f"epoch_{epoch:06d}.npz") as f:
        record = {k: f[k] for k in f.files}
    record["epoch"] = epoch
    return record


def member_index(run_dir: str | Path, member: int | str) -> tuple[int, str]:
    """``(index, label)`` of a member given by index or label."""
    labels = read_config(run_dir)["labels"]
    if isinstance(member, str) and member in labels:
        return labels.index(member), member
    if isinstance(member, int) and not isinstance(member, bool) and 0 <= member < len(labels):
        return member, labels[member]
    raise ValueError(f"member {member!r} not in {run_dir}; members: {labels}")


def record_trajectory(record: dict, index: int) -> dict[str, np.ndarray]:
    """Member ``index``'s evaluation trajectory from a record (as :func:`eval_rollout`)."""
    keys = ("positions", "subgoal_starts", "subgoal_targets", "subgoals")
    return {k: np.asarray(record[k][index], np.float64) for k in keys}


def record_landing_data(record: dict, index: int, manager_period: int) -> dict[str, np.ndarray]:
    """:func:`landing_data` of member ``index`` from a saved evaluation record."""
    return _landing(record_trajectory(record, index), manager_period,
                    record["pred_mean"][index], record["pred_cov"][index])


def _landing(traj: dict, manager_period: int, pred_mean, pred_cov) -> dict[str, np.ndarray]:
    """Per-period landing data (see :func:`landing_data`), flattened over episodes."""
    e, periods, gd = traj["subgoals"].shape
    ends = traj["positions"].reshape(e, periods, manager_period, gd)[:, :, -1]  # s_{t+c}
    return {
        "starts": traj["subgoal_starts"].reshape(-1, gd),
        "subgoals": traj["subgoals"].reshape(-1, gd),
        "landings": (ends - traj["subgoal_starts"]).reshape(-1, gd),
        "pred_mean": np.asarray(pred_mean).reshape(-1, gd),
        "pred_cov": np.asarray(pred_cov).reshape(-1, gd, gd),
    }


def _use_records(run_dir: str | Path, source: str) -> bool:
    if source not in ("auto", "checkpoints", "records"):
        raise ValueError(f"source must be 'auto', 'checkpoints' or 'records', got {source!r}")
    if source == "auto":
        return not checkpoint_epochs(run_dir) and bool(eval_record_epochs(run_dir))
    return source == "records"


def _colour(algo: str, seen: dict) -> str:
    if algo in COLOURS:
        return COLOURS[algo]
    if algo not in seen:
        seen[algo] = _FALLBACK[len(seen) % len(_FALLBACK)]
    return seen[algo]


def _algo_sort_key(algo: str):
    return (ALGORITHM_ORDER.index(algo) if algo in ALGORITHM_ORDER else len(ALGORITHM_ORDER),
            algo)


def mean_sem(values: Sequence[float]) -> tuple[float, float, int]:
    """Mean, SEM (ddof 1; 0 for a single value) and count of the finite values."""
    v = np.asarray([x for x in values if np.isfinite(x)], dtype=np.float64)
    if v.size == 0:
        return math.nan, math.nan, 0
    sem = float(v.std(ddof=1) / np.sqrt(v.size)) if v.size > 1 else 0.0
    return float(v.mean()), sem, int(v.size)


def _members(run_dirs: Iterable[str | Path]):
    """Yield (env, algorithm, manager period c, member key, rows) for every member."""
    for run_dir in run_dirs:
        config = read_config(run_dir)["config"]
        env, c = config["env"], int(config["manager_period"])
        by_member = defaultdict(list)
        for row in read_metrics(run_dir):
            by_member[row["member"]].append(row)
        for member, rows in sorted(by_member.items()):
            algo = algorithm_of(rows[0]["label"])
            yield env, algo, c, (str(run_dir), member), sorted(rows, key=lambda r: r["epoch"])


# ---------------------------------------------------------------------------- Fig. 3
def curve_stats(run_dirs: Iterable[str | Path], metric: str = "eval/success_any",
                by_c: bool = False) -> dict:
    """``{(env, algo): {"x", "mean", "sem", "n", "members"}}`` for :func:`learning_curves`;
    with ``by_c``, keyed ``(env, algo, c)`` by each run's manager period, for
    :func:`horizon_curves`.

    x is the union of the ``env_steps`` at which any seed logged ``metric``; at each x the
    mean and SEM are over the seeds that logged it there (rows with an empty cell, e.g.
    epochs without evaluation, are skipped).
    """
    series = defaultdict(dict)  # group -> member -> {x: value}
    for env, algo, c, key, rows in _members(run_dirs):
        if metric not in rows[0]:
            raise KeyError(f"{metric!r} not in metrics.csv of {key[0]}")
        points = {r["env_steps"]: r[metric] for r in rows if np.isfinite(r[metric])}
        series[(env, algo, c) if by_c else (env, algo)][key] = points
    stats = {}
    for group, members in series.items():
        xs = sorted({x for pts in members.values() for x in pts})
        cols = [mean_sem([pts[x] for pts in members.values() if x in pts]) for x in xs]
        stats[group] = {
            "x": np.asarray(xs),
            "mean": np.asarray([c[0] for c in cols]),
            "sem": np.asarray([c[1] for c in cols]),
            "n": np.asarray([c[2] for c in cols]),
            "members": sorted(members),
        }
    return stats


def manager_periods(run_dirs: Iterable[str | Path]) -> dict[tuple[str, str], list[int]]:
    """``{(env, algo): [c, ...]}``: the manager periods each algorithm's members ran at."""
    periods = defaultdict(set)
    for env, algo, c, _, _ in _members(run_dirs):
        periods[(env, algo)].add(c)
    return {group: sorted(cs) for group, cs in periods.items()}


def several_periods(run_dirs: Iterable[str | Path]) -> str | None:
    """Which algorithms ran at more than one manager period (a horizon study), in words;
    None where each ran at one, so that Fig. 3 may pool its seeds."""
    mixed = {g: cs for g, cs in manager_periods(run_dirs).items() if len(cs) > 1}
    if not mixed:
        return None
    return "; ".join(f"{algo} on {env}: c = {cs}" for (env, algo), cs in sorted(mixed.items()))


def _curve_axes(ax, env: str, metric: str, ylabel: str) -> None:
    """Title, labels, grid and legend of a panel of ``metric`` against environment steps."""
    ax.set_title(env)
    ax.set_xlabel("environment steps")
    ax.set_ylabel(ylabel)
    if metric.startswith("eval/success"):
        ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


def learning_curves(run_dirs: Iterable[str | Path], metric: str = "eval/success_any") -> Figure:
    """Fig. 3: ``metric`` vs environment steps, mean +- SEM over seeds, a line per algorithm.

    Seeds are pooled only at one manager period: runs of a horizon study (several c for
    one algorithm) are refused, as their mean would mix the c's; :func:`horizon_curves`
    draws them a line per c.
    """
    run_dirs = list(run_dirs)
    if mixed := several_periods(run_dirs):
        raise ValueError("Fig. 3 pools an algorithm's seeds, but these ran at several "
                         f"manager periods: {mixed} (horizon_curves draws a line per c)")
    stats = curve_stats(run_dirs, metric)
    envs = sorted({env for env, _ in stats})
    fig = Figure(figsize=(4.8 * len(envs), 3.6), layout="constrained")
    axes = fig.subplots(1, len(envs), squeeze=False)[0]
    seen: dict = {}
    for ax, env in zip(axes, envs, strict=True):
        for algo in sorted({a for e, a in stats if e == env}, key=_algo_sort_key):
            s = stats[(env, algo)]
            colour = _colour(algo, seen)
            ax.plot(s["x"], s["mean"], "-o", ms=3, color=colour, gid=f"curve:{algo}",
                    label=f"{algo} (n={len(s['members'])})")
            ax.fill_between(s["x"], s["mean"] - s["sem"], s["mean"] + s["sem"], color=colour,
                            alpha=0.25, lw=0, gid=f"sem:{algo}")
        _curve_axes(ax, env, metric, ylabel=metric)
    fig.suptitle(f"Learning curves: mean +- SEM over seeds ({metric})", fontsize=10)
    fig.s3jax_data = stats
    return fig


# ---------------------------------------------------------------------------- Fig. 4
HORIZON_LABELS = {
    "eval/steps_to_finish": "eval steps to finish (episode length if never)",
    "eval/final_distance": "eval distance to the goal at the last step",
    "train/success_any": "training-episode success (random goals)",
}
_LINESTYLES = ("-", "--", ":", "-.")


def horizon_curves(run_dirs: Iterable[str | Path],
                   metric: str = "eval/steps_to_finish") -> Figure:
    """Fig. 4 as the paper draws it: ``metric`` vs environment steps, a line per manager
    period c (colour) and algorithm (line style), mean +- SEM over that c's seeds.

    ``fig.s3jax_data`` is :func:`curve_stats` with ``by_c``: ``{(env, algo, c): ...}``.
    """
    stats = curve_stats(list(run_dirs), metric, by_c=True)
    envs = sorted({env for env, _, _ in stats})
    fig = Figure(figsize=(4.8 * len(envs), 3.6), layout="constrained")
    axes = fig.subplots(1, len(envs), squeeze=False)[0]
    for ax, env in zip(axes, envs, strict=True):
        groups = sorted((g for g in stats if g[0] == env),
                        key=lambda g: (_algo_sort_key(g[1]), g[2]))
        cs = sorted({c for _, _, c in groups})
        algos = sorted({a for _, a, _ in groups}, key=_algo_sort_key)
        for group in groups:
            _, algo, c = group
            s = stats[group]
            colour = colormaps["viridis"](cs.index(c) / max(len(cs) - 1, 1) * 0.9)
            ax.plot(s["x"], s["mean"], _LINESTYLES[algos.index(algo) % len(_LINESTYLES)],
                    marker="o", ms=3, color=colour, gid=f"horizon_curve:{algo}:c{c}",
                    label=f"{algo}, c = {c} (n={len(s['members'])})")
            ax.fill_between(s["x"], s["mean"] - s["sem"], s["mean"] + s["sem"], color=colour,
                            alpha=0.2, lw=0, gid=f"horizon_sem:{algo}:c{c}")
        _curve_axes(ax, env, metric, ylabel=HORIZON_LABELS.get(metric, metric))
    fig.suptitle(f"Horizon curves: mean +- SEM over seeds ({metric})", fontsize=10)
    fig.s3jax_data = stats
    return fig


def horizon_stats(run_dirs: Iterable[str | Path], metric: str = "eval/steps_to_finish",
                  last: int = 1) -> dict:
    """``{(env, algo): {"c", "mean", "sem", "n", "values"}}`` for :func:`steps_to_finish_vs_c`.

    A member's value is the mean of its last ``last`` evaluations of ``metric`` (steps to
    the goal; the episode length for episodes that never reach it); c is its run's
    ``manager_period``. Mean and SEM are across the members (seeds) with the same c.
    """
    values = defaultdict(lambda: defaultdict(list))  # group -> c -> [member values]
    for env, algo, c, _, rows in _members(run_dirs):
        evals = [r[metric] for r in rows if np.isfinite(r.get(metric, math.nan))]
        if evals:
            values[(env, algo)][c].append(float(np.mean(evals[-last:])))
    stats = {}
    for group, by_c in values.items():
        cs = sorted(by_c)
        cols = [mean_sem(by_c[c]) for c in cs]
        stats[group] = {
            "c": np.asarray(cs),
            "mean": np.asarray([m for m, _, _ in cols]),
            "sem": np.asarray([s for _, s, _ in cols]),
            "n": np.asarray([n for _, _, n in cols]),
            "values": {c: by_c[c] for c in cs},
        }
    return stats


def steps_to_finish_vs_c(run_dirs: Iterable[str | Path], last: int = 1,
                         metric: str = "eval/steps_to_finish") -> Figure:
    """Fig. 4: average evaluation steps to finish vs manager period c, mean +- SEM.

    ``metric`` plots another logged quantity against c the same way, e.g.
    ``eval/final_distance`` for runs too short for any episode to finish. Algorithms
    sharing a c are drawn a few percent apart on the log axis so their error bars stay
    apart; ``fig.s3jax_data`` holds the exact c values.
    """
    stats = horizon_stats(list(run_dirs), metric=metric, last=last)
    envs = sorted({env for env, _ in stats})
    fig = Figure(figsize=(4.8 * len(envs), 3.6), layout="constrained")
    axes = fig.subplots(1, len(envs), squeeze=False)[0]
    seen: dict = {}
    for ax, env in zip(axes, envs, strict=True):
        cs = set()
        algos = sorted({a for e, a in stats if e == env}, key=_algo_sort_key)
        for i, algo in enumerate(algos):
            s = stats[(env, algo)]
            cs |= set(s["c"].tolist())
            dodge = 1.04 ** (i - (len(algos) - 1) / 2)  # side by side on the log axis
            ax.errorbar(s["c"] * dodge, s["mean"], yerr=s["sem"], fmt="-o", ms=4, capsize=3,
                        color=_colour(algo, seen), gid=f"horizon:{algo}",
                        label=f"{algo} (seeds per c: {', '.join(map(str, s['n']))})")
        ax.set_xscale("log")
        ax.set_xlim(min(cs) / 1.5, max(cs) * 1.5)
        ax.set_xticks(sorted(cs), [str(c) for c in sorted(cs)])
        ax.minorticks_off()
        ax.set_xlabel("manager period c")
        ax.set_ylabel(HORIZON_LABELS.get(metric, metric))
        ax.set_title(env)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    what = "final evaluation" if last == 1 else f"mean of the last {last} evaluations"
    name = "Steps to finish" if metric == "eval/steps_to_finish" else metric
    fig.suptitle(f"{name} vs c: mean +- SEM over seeds ({what})", fontsize=10)
    fig.s3jax_data = stats
    return fig


# ---------------------------------------------------------------------------- rollouts
_ROLLOUTS: dict[str, object] = {}


def _rollout_fn(loaded):
    """Jitted ``(agent, key) -> trajectory`` of ``Trainer.evaluate`` (one compile per config).

    The agent is an argument, so checkpoints of one configuration share the compilation.
    """
    cache_key = repr(loaded.config)
    if cache_key not in _ROLLOUTS:
        trainer = loaded.trainer
        _ROLLOUTS[cache_key] = jax.jit(lambda agent, key: trainer.evaluate(agent, key, None)[1])
    return _ROLLOUTS[cache_key]


def eval_rollout(loaded, key) -> dict[str, np.ndarray]:
    """Deterministic evaluation rollouts of a :class:`s3jax.LoadedRun` (as numpy).

    The same episodes as ``loaded.evaluate(key)[1]`` (keys ``positions`` [E, T, gd],
    ``subgoal_starts`` / ``subgoal_targets`` [E, T/c, gd]) plus ``subgoal_obs`` and
    ``subgoals``; ``key`` may be an int seed.
    """
    key = jax.random.PRNGKey(key) if isinstance(key, int) else key
    return jax.tree.map(np.asarray, _rollout_fn(loaded)(loaded.state.agent, key))


def landing_data(loaded, key=0) -> dict[str, np.ndarray]:
    """Per manager period of the evaluation rollouts (flattened over episodes and periods):

    ``starts`` s_t, ``subgoals`` g_t, ``landings`` s_{t+c} - s_t, ``pred_mean`` and
    ``pred_cov`` the MDN's mixture moments of s_{t+c} - s_t given (s_t, g_t); all in goal
    dimensions.
    """
    traj = eval_rollout(loaded, key)
    e, periods, gd = traj["subgoals"].shape
    obs = traj["subgoal_obs"].reshape(e * periods, -1)
    params = loaded.mdn(obs, traj["subgoals"].reshape(-1, gd))
    mean, cov = cd.predictive_moments(cd.marginal(params, gd))
    return _landing(traj, loaded.config.manager_period, mean, cov)


def covariance_ellipse(mean, cov, n_std: float = 2.0, **style) -> Ellipse:
    """The ``n_std``-sigma ellipse of a 2-D Gaussian (first two dimensions of ``cov``)."""
    cov = np.asarray(cov, np.float64)[:2, :2]
    eig, vec = np.linalg.eigh(cov)
    eig = np.maximum(eig, 0.0)
    angle = math.degrees(math.atan2(vec[1, 1], vec[0, 1]))  # of the major axis
    return Ellipse(tuple(np.asarray(mean)[:2]), 2 * n_std * math.sqrt(eig[1]),
                   2 * n_std * math.sqrt(eig[0]), angle=angle, **style)


# ---------------------------------------------------------------------------- Fig. 5
def landing_states(run_dir: str | Path, member: int | str | None = None,
                   epochs: Sequence[int] | None = None, key=0, n_ellipses: int = 12,
                   max_checkpoints: int = 4, source: str = "auto") -> Figure:
    """Fig. 5: landing displacements s_{t+c} - s_t and subgoals g_t, one panel per checkpoint.

    ``member`` defaults to the run's first S3 member; ``epochs`` to the saved checkpoints
    (``checkpoints/latest`` and ``checkpoints/best``, at most ``max_checkpoints`` spread
    evenly). Each panel: grey segments join each subgoal to where the worker landed; for
    ``n_ellipses`` periods spread over the rollouts the MDN's predicted mixture mean (+)
    and 2-sigma ellipse of Sigma_mix. On AntPush the hazard wedge (:func:`in_hazard`) is
    shaded and the title gives the fraction of start-cell subgoals / landings inside it.

    ``source``: ``"checkpoints"`` rolls the saved policies out again (``key`` picks the
    episodes); ``"records"`` draws the evaluations saved during training
    (``<run_dir>/eval``, ``epochs`` then name evaluation epochs); ``"auto"`` uses the
    checkpoints when there are any, else the records.
    """
    import s3jax

    run_dir = Path(run_dir)
    member = default_member(run_dir) if member is None else member
    records = _use_records(run_dir, source)
    saved = ({e: False for e in eval_record_epochs(run_dir)} if records
             else checkpoint_epochs(run_dir))
    if not saved:
        raise FileNotFoundError(
            f"no {'evaluation records' if records else 'checkpoints'} under {run_dir}")
    if epochs is None:
        avail = sorted(saved)
        idx = np.unique(np.linspace(0, len(avail) - 1, min(max_checkpoints, len(avail)))
                        .round().astype(int))
        epochs = [avail[i] for i in idx]
    missing = [ep for ep in epochs if ep not in saved]
    if missing:
        raise ValueError(f"epochs {missing} not saved in {run_dir}; saved: {sorted(saved)}")
    record = read_config(run_dir)
    env = record["config"]["env"]
    panels = []
    if records:
        index, label = member_index(run_dir, member)
    for ep in epochs:
        if records:
            d = record_landing_data(read_eval_record(run_dir, ep), index,
                                    int(record["config"]["manager_period"]))
        else:
            loaded = s3jax.load(run_dir, member=member, epoch=ep, best=saved[ep])
            label, d = loaded.label, landing_data(loaded, key)
        panels.append((ep, label, d))

    fig = Figure(figsize=(max(5.5, 4.2 * len(panels)), 4.6), layout="constrained")
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    data = {}
    for ax, (ep, label, d) in zip(axes, panels, strict=True):
        g, land, mu = d["subgoals"][:, :2], d["landings"][:, :2], d["pred_mean"][:, :2]
        pick = np.unique(np.linspace(0, len(g) - 1, min(n_ellipses, len(g))).round().astype(int))
        radius = 1.1 * max(np.abs(g).max(), np.abs(land).max(), np.abs(mu[pick]).max(), 1e-3)
        if env == "antpush":
            ax.add_patch(Polygon([(0, 0), (-radius, radius), (radius, radius)], closed=True,
                                 fc="#d62728", alpha=0.12, ec="none", gid="hazard",
                                 label="hazard: heads into the block"))
        segments = np.stack([g, land], 1)
        for seg in segments[:: max(1, len(segments) // 400)]:
            ax.plot(seg[:, 0], seg[:, 1], "-", color="0.75", lw=0.4, zorder=1)
        ax.scatter(g[:, 0], g[:, 1], s=10, marker="x", color="tab:blue", lw=0.8, zorder=2,
                   gid="subgoals", label=r"subgoal $g_t$")
        ax.scatter(land[:, 0], land[:, 1], s=8, color="tab:orange", alpha=0.8, zorder=3,
                   gid="landings", label=r"landing $s_{t+c}-s_t$")
        for n, i in enumerate(pick):
            ax.add_patch(covariance_ellipse(mu[i], d["pred_cov"][i], fill=False, ec="tab:purple",
                                            lw=1.0, zorder=4, gid="mdn_ellipse",
                                            label=r"MDN $2\sigma$ of $\Sigma_{mix}$"
                                            if n == 0 else None))
            ax.plot([g[i, 0], mu[i, 0]], [g[i, 1], mu[i, 1]], ":", color="tab:purple", lw=0.8)
        ax.scatter(mu[pick, 0], mu[pick, 1], s=30, marker="+", color="tab:purple", zorder=5,
                   gid="mdn_mean", label=r"MDN mean $\mu_{mix}$")
        ax.axhline(0, color="k", lw=0.5)
        ax.axvline(0, color="k", lw=0.5)
        ax.set_xlim(-radius, radius)
        ax.set_ylim(-radius, radius)
        ax.set_aspect("equal")
        ax.set_xlabel(r"$\Delta x$ (relative to $s_t$)")
        ax.set_ylabel(r"$\Delta y$")
        miss = float(np.linalg.norm(land - g, axis=-1).mean())
        title = f"{label}, epoch {ep}: mean miss {miss:.2f}"
        info = {"label": label, "miss": miss, "pick": pick, **d}
        if env == "antpush":
            (x0, x1), (y0, y1) = HAZARD_START_CELL
            s = d["starts"]
            at_start = (s[:, 0] > x0) & (s[:, 0] < x1) & (s[:, 1] > y0) & (s[:, 1] < y1)
            if at_start.any():
                hz_g = float(in_hazard(g[at_start]).mean())
                hz_l = float(in_hazard(land[at_start]).mean())
                title += f"\nhazard (start cell): subgoals {hz_g:.0%}, landings {hz_l:.0%}"
                info.update(hazard_subgoals=hz_g, hazard_landings=hz_l)
        ax.set_title(title, fontsize=8)
        data[ep] = info
    axes[0].legend(fontsize=7, loc="lower left")
    fig.suptitle(f"Worker landing states around $s_t$ and $g_t$ ({env}, deterministic "
                 "evaluation)", fontsize=9)
    fig.s3jax_data = data
    return fig


# ---------------------------------------------------------------------------- Fig. 6
@dataclasses.dataclass(frozen=True)
class _Member:
    """What a Fig. 6 panel needs of a member, from a checkpoint or a record."""

    label: str
    epoch: int
    config: object
    env: object


def _expand_members(items) -> list[tuple[Path, int | str]]:
    """Run dirs -> their first member of each algorithm; (run_dir, member) pairs kept."""
    out = []
    for item in items:
        if isinstance(item, tuple | list):
            out.append((Path(item[0]), item[1]))
            continue
        labels = read_config(item)["labels"]
        firsts = {}
        for i, label in enumerate(labels):
            firsts.setdefault(algorithm_of(label), i)
        out.extend((Path(item), i) for i in firsts.values())
    return out


def _draw_map(ax, env_name: str, env) -> None:
    """The task's top-down map, or for PointMaze (no layout) its bounds and goal."""
    try:
        from envs_mjx.render import draw_layout

        draw_layout(ax, env_name)
        return
    except (ValueError, KeyError):
        pass
    low, high = (np.asarray(b, np.float64) for b in env.world_bounds)
    ax.add_patch(Rectangle(tuple(low[:2]), *(high - low)[:2], fill=False, ec="0.4", ls="--",
                           label="world bounds"))
    ax.plot(0, 0, "o", color="tab:green", ms=8, label="start")
    goal = np.asarray(env.eval_goal)
    ax.plot(goal[0], goal[1], "*", color="gold", mec="k", ms=14, label="eval goal")
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")


def subgoal_trajectories(run_dirs_or_members, n: int = 50, key=0,
                         show_paths: bool = True, source: str = "auto") -> Figure:
    """Fig. 6: the manager's absolute subgoals s_t + g_t over ``n`` evaluation runs.

    ``run_dirs_or_members``: run directories (each contributes its first member of every
    algorithm) and/or ``(run_dir, member)`` pairs. One panel per member, S3 first, then
    HRAC, HIRO, others. Each episode's subgoal sequence is a line of dots; the ant's path
    is drawn in light grey under it. Deterministic policies, so episodes differ only by
    the reset noise of their keys (as in training's evaluation). ``source`` as in
    :func:`landing_states`; records give the run's last evaluation (at most its
    ``num_eval_episodes`` runs).
    """
    import s3jax
    from s3jax.checkpoint import config_from_record
    from s3jax.train import make_env

    items = [run_dirs_or_members] if isinstance(run_dirs_or_members, str | Path) \
        else list(run_dirs_or_members)
    members = _expand_members(items)
    panels = []
    for run_dir, member in members:
        if _use_records(run_dir, source):
            index, label = member_index(run_dir, member)
            rec = read_eval_record(run_dir)
            config = config_from_record(read_config(run_dir))[0]
            traj = {k: v[:n] for k, v in record_trajectory(rec, index).items()}
            panels.append((algorithm_of(label), run_dir,
                           _Member(label, rec["epoch"], config, make_env(config)), traj))
            continue
        loaded = s3jax.load(run_dir, member=member)
        base = jax.random.PRNGKey(key) if isinstance(key, int) else key
        trajs, got, i = [], 0, 0
        while got < n:
            t = eval_rollout(loaded, jax.random.fold_in(base, i))
            trajs.append(t)
            got += t["positions"].shape[0]
            i += 1
        traj = {k: np.concatenate([t[k] for t in trajs])[:n] for k in trajs[0]}
        panels.append((algorithm_of(loaded.label), run_dir,
                       _Member(loaded.label, loaded.epoch, loaded.config, loaded.trainer.env),
                       traj))
    panels.sort(key=lambda p: _algo_sort_key(p[0]))

    fig = Figure(figsize=(5.2 * len(panels), 5.4), layout="constrained")
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    data = []
    seen: dict = {}
    for ax, (algo, run_dir, loaded, traj) in zip(axes, panels, strict=True):
        env = loaded.env
        _draw_map(ax, loaded.config.env, env)
        colour = _colour(algo, seen)
        targets = traj["subgoal_targets"]
        for e in range(targets.shape[0]):
            if show_paths:
                p = traj["positions"][e]
                ax.plot(p[:, 0], p[:, 1], "-", color="0.55", lw=0.5, alpha=0.5, zorder=2)
            ax.plot(targets[e, :, 0], targets[e, :, 1], "-o", color=colour, ms=2.0, lw=0.5,
                    alpha=0.45, zorder=3, gid="subgoal_trajectory",
                    label=r"subgoals $s_t+g_t$" if e == 0 else None)
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        pad = 1.0
        ax.set_xlim(min(x0, targets[..., 0].min() - pad), max(x1, targets[..., 0].max() + pad))
        ax.set_ylim(min(y0, targets[..., 1].min() - pad), max(y1, targets[..., 1].max() + pad))
        dist = np.linalg.norm(traj["positions"] - np.asarray(env.eval_goal)[None, None], axis=-1)
        success = float((dist < env.success_radius).any(axis=1).mean())
        ax.set_title(f"{loaded.label} ({Path(run_dir).name}, epoch {loaded.epoch}): "
                     f"{targets.shape[0]} eval runs, success {success:.0%}", fontsize=8)
        ax.legend(fontsize=6, loc="lower right", framealpha=0.8)
        data.append({"algorithm": algo, "label": loaded.label, "run_dir": run_dir,
                     "epoch": loaded.epoch, "success_any": success, **traj})
    fig.suptitle("Manager subgoal trajectories over evaluation runs", fontsize=10)
    fig.s3jax_data = data
    return fig
