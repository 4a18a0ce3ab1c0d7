"""The paper's figures from a real (tiny) run directory: data drawn, CLI, notebooks.

One module-scoped PointMaze population (S3 and HRAC x 2 seeds, 3 epochs, every epoch
evaluated and checkpointed) is trained once; every figure is then computed from its
``metrics.csv`` and orbax checkpoints only, and checked against numbers recomputed here
by hand from the same files.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
from collections import defaultdict
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import jax
import numpy as np
import pytest
from matplotlib.collections import PathCollection, PolyCollection
from matplotlib.patches import Ellipse
from test_train import TINY  # the shared tiny config

import s3jax
from s3jax import coarse_dynamics as cd
from s3jax import figures
from s3jax.checkpoint import read_record
from s3jax.config import algorithm_hyper
from s3jax.run import evaluation_keys, run_population

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "experiments" / "notebooks").glob("*.ipynb"))
LABELS = ["s3-s0", "s3-s1", "hrac-s0", "hrac-s1"]
EPOCHS = 3


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    config = dataclasses.replace(TINY, total_env_steps=EPOCHS * 50 * 8)
    hypers = [algorithm_hyper(label.split("-")[0]) for label in LABELS]
    path = tmp_path_factory.mktemp("figures") / "run"
    run_population(config, hypers, [0, 1, 0, 1], LABELS, run_dir=path, quiet=True,
                   tensorboard=False, save_buffers=False)
    return path


def _execute_notebooks(paths: list[Path], run_dir: Path, cwd: Path) -> dict[str, object]:
    """Run the notebooks one after another in one python3 kernel (the venv's) with
    S3JAX_RUN set: {name: the executed notebook, or the exception its cells raised}.
    The user namespace is reset between notebooks, so each must define what it uses;
    what the kernel keeps is what a user's does too: imported modules and jit caches
    (one kernel, not four: 85 CPU-s for the notebook tests against 112, 2-core CPU)."""
    import nbformat
    from nbclient import NotebookClient

    env = {**os.environ, "S3JAX_RUN": str(run_dir), "S3JAX_EPISODES": "8"}
    # nbclient stores each executed cell back at its index in client.nb: the reset runs
    # in a scratch notebook of its own, so it never takes the place of a notebook's cell
    scratch = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(
        "%reset -f\nimport matplotlib.pyplot\nmatplotlib.pyplot.close('all')")])
    results: dict[str, object] = {}
    client = NotebookClient(scratch, kernel_name="python3", timeout=300,
                            resources={"metadata": {"path": str(cwd)}})
    with client.setup_kernel(env=env):
        for path in paths:
            nb = nbformat.read(path, as_version=4)
            try:
                client.nb = scratch
                client.execute_cell(scratch.cells[0], 0)
                client.nb = nb
                for index, cell in enumerate(nb.cells):
                    client.execute_cell(cell, index)
                results[path.name] = nb
            except Exception as e:  # noqa: BLE001 -- re-raised by the notebook's own test
                results[path.name] = e
    return results


@pytest.fixture(scope="module", autouse=True)
def background(run_dir, tmp_path_factory):
    """The CLI and the notebooks run in other processes: start them beside the in-process
    tests (the 2 CPU cores would otherwise idle one), collect them in their own tests."""
    out = tmp_path_factory.mktemp("cli")
    log = open(out.parent / "cli.log", "w+")  # noqa: SIM115
    cli = subprocess.Popen(
        [sys.executable, str(ROOT / "experiments" / "figures.py"), str(run_dir), "--out",
         str(out / "figs"), "--n", "8", "--dpi", "60"],
        stdout=log, stderr=subprocess.STDOUT, cwd=ROOT,
    )
    pool = ThreadPoolExecutor(max_workers=1)
    cwd = tmp_path_factory.mktemp("nb")
    notebooks = pool.submit(_execute_notebooks, NOTEBOOKS, run_dir, cwd)
    yield {"cli": cli, "cli_log": log, "cli_out": out / "figs", "notebooks": notebooks}
    pool.shutdown(wait=True, cancel_futures=True)
    if cli.poll() is None:
        cli.kill()
        cli.wait()
    log.close()


def _csv_rows(path: Path) -> list[dict]:
    with open(path / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


def _write_rows(path: Path, rows: list[dict]) -> None:
    """Write ``rows`` back as the run's metrics.csv, in their own column order."""
    with open(path / "metrics.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def _hand_stats(rows, metric, x="env_steps"):
    """{algo: {x: (mean, sem)}} with statistics.stdev, independent of figures.mean_sem."""
    groups = defaultdict(lambda: defaultdict(list))
    for r in rows:
        if r[metric] != "":
            groups[r["label"].rsplit("-s", 1)[0]][float(r[x])].append(float(r[metric]))
    out = {}
    for algo, by_x in groups.items():
        out[algo] = {
            k: (statistics.fmean(v), statistics.stdev(v) / math.sqrt(len(v)) if len(v) > 1
                else 0.0)
            for k, v in by_x.items()
        }
    return out


def test_learning_curves_mean_and_sem(run_dir):
    metric = "eval/success_any"
    fig = figures.learning_curves([run_dir], metric=metric)
    (ax,) = fig.axes
    hand = _hand_stats(_csv_rows(run_dir), metric)
    assert sorted(hand) == ["hrac", "s3"]
    lines = {ln.get_gid(): ln for ln in ax.get_lines()}
    assert sorted(lines) == ["curve:hrac", "curve:s3"]  # one line per algorithm
    bands = {c.get_gid(): c for c in ax.collections if isinstance(c, PolyCollection)}
    for algo, by_x in hand.items():
        xs = sorted(by_x)
        assert len(xs) == EPOCHS
        mean = np.array([by_x[x][0] for x in xs])
        sem = np.array([by_x[x][1] for x in xs])
        np.testing.assert_allclose(lines[f"curve:{algo}"].get_xdata(), xs)
        np.testing.assert_allclose(lines[f"curve:{algo}"].get_ydata(), mean, atol=1e-12)
        stats = fig.s3jax_data[("pointmaze", algo)]
        np.testing.assert_allclose(stats["sem"], sem, atol=1e-12)
        assert list(stats["n"]) == [2] * EPOCHS
        verts = bands[f"sem:{algo}"].get_paths()[0].vertices
        for x, m, s in zip(xs, mean, sem, strict=True):  # the band spans mean +- SEM
            for y in (m - s, m + s):
                assert np.any(np.all(np.isclose(verts, [x, y], atol=1e-9), axis=1)), (x, y)
    # a metric that is only ever logged where evaluation ran still plots
    fig = figures.learning_curves([run_dir], metric="eval/steps_to_finish")
    assert len(fig.axes[0].get_lines()) == 2


def _run_at_c(run_dir: Path, dst: Path, shift, c: int = 10) -> Path:
    """A copy of ``run_dir`` at manager period ``c`` whose metrics.csv row i has its
    ``eval/steps_to_finish`` raised by ``shift(i)``."""
    dst.mkdir()
    record = json.loads((run_dir / "config.json").read_text())
    record["config"]["manager_period"] = c
    (dst / "config.json").write_text(json.dumps(record))
    rows = _csv_rows(run_dir)
    for i, r in enumerate(rows):
        r["eval/steps_to_finish"] = str(float(r["eval/steps_to_finish"]) + shift(i))
    _write_rows(dst, rows)
    return dst


def test_steps_to_finish_vs_c_groups_runs_by_manager_period(run_dir, tmp_path):
    """A second run directory with c = 10 (same logs, shifted values) adds a point per line."""
    other = _run_at_c(run_dir, tmp_path / "c10", lambda i: 3.0 * (i % 3))
    metric = "eval/steps_to_finish"

    fig = figures.steps_to_finish_vs_c([run_dir, other])
    (ax,) = fig.axes
    final = {}  # (c, algo) -> per-seed value at the last epoch
    for c, path in ((5, run_dir), (10, other)):
        for r in _csv_rows(path):
            if int(r["epoch"]) == EPOCHS - 1:
                final.setdefault((c, r["label"].rsplit("-s", 1)[0]), []).append(float(r[metric]))
    assert len(ax.containers) == 2  # one error-bar line per algorithm
    for algo in ("s3", "hrac"):
        stats = fig.s3jax_data[("pointmaze", algo)]
        assert list(stats["c"]) == [5, 10]
        for j, c in enumerate((5, 10)):
            v = final[(c, algo)]
            assert len(v) == 2
            assert stats["mean"][j] == pytest.approx(statistics.fmean(v))
            assert stats["sem"][j] == pytest.approx(statistics.stdev(v) / math.sqrt(2))
    container = next(c for c in ax.containers if c.lines[0].get_gid() == "horizon:s3")
    np.testing.assert_allclose(container.lines[0].get_ydata(),
                               fig.s3jax_data[("pointmaze", "s3")]["mean"])
    segs = container.lines[2][0].get_segments()  # vertical error bars: mean -+ SEM
    s = fig.s3jax_data[("pointmaze", "s3")]
    np.testing.assert_allclose([seg[:, 1] for seg in segs],
                               np.stack([s["mean"] - s["sem"], s["mean"] + s["sem"]], 1))

    # another metric against c: the same grouping of that metric's final values
    dist = figures.steps_to_finish_vs_c([run_dir, other], metric="eval/final_distance")
    want = statistics.fmean(float(r["eval/final_distance"]) for r in _csv_rows(run_dir)
                            if int(r["epoch"]) == EPOCHS - 1 and r["label"].startswith("s3"))
    assert dist.s3jax_data[("pointmaze", "s3")]["mean"][0] == pytest.approx(want)
    assert dist.axes[0].get_ylabel() == figures.HORIZON_LABELS["eval/final_distance"]


def test_horizon_curves_are_a_line_per_manager_period(run_dir, tmp_path, capsys):
    """Fig. 4 as the paper draws it: a line per (algorithm, c), each the mean ± SEM over
    that c's seeds at every evaluation, recomputed here from each run's metrics.csv; and
    Fig. 3, which pools an algorithm's seeds, refuses runs at several c."""
    other = _run_at_c(run_dir, tmp_path / "c10", lambda i: 3.0 * (i % 3))
    metric = "eval/steps_to_finish"

    fig = figures.horizon_curves([run_dir, other], metric=metric)
    (ax,) = fig.axes
    lines = {ln.get_gid(): ln for ln in ax.get_lines()}
    assert sorted(lines) == sorted(f"horizon_curve:{a}:c{c}" for a in ("s3", "hrac")
                                   for c in (5, 10))
    bands = {c.get_gid(): c for c in ax.collections if isinstance(c, PolyCollection)}
    for c, path in ((5, run_dir), (10, other)):
        for algo, by_x in _hand_stats(_csv_rows(path), metric).items():
            xs = sorted(by_x)
            assert len(xs) == EPOCHS
            line = lines[f"horizon_curve:{algo}:c{c}"]
            np.testing.assert_allclose(line.get_xdata(), xs)
            np.testing.assert_allclose(line.get_ydata(), [by_x[x][0] for x in xs], atol=1e-9)
            stats = fig.s3jax_data[("pointmaze", algo, c)]
            np.testing.assert_allclose(stats["sem"], [by_x[x][1] for x in xs], atol=1e-9)
            assert list(stats["n"]) == [2] * EPOCHS
            verts = bands[f"horizon_sem:{algo}:c{c}"].get_paths()[0].vertices
            x, (m, s) = xs[-1], by_x[xs[-1]]
            for y in (m - s, m + s):
                assert np.any(np.all(np.isclose(verts, [x, y], atol=1e-9), axis=1)), (x, y)
    # each c's line is its own run's: the copy's last row of each seed finishes later
    assert not np.allclose(lines["horizon_curve:s3:c5"].get_ydata(),
                           lines["horizon_curve:s3:c10"].get_ydata())
    assert figures.manager_periods([run_dir, other]) == {("pointmaze", "s3"): [5, 10],
                                                         ("pointmaze", "hrac"): [5, 10]}
    assert figures.several_periods([run_dir]) is None
    with pytest.raises(ValueError, match=r"s3 on pointmaze: c = \[5, 10\]"):
        figures.learning_curves([run_dir, other])

    # the CLI on such runs (the copy has no checkpoints, so Fig. 4 alone): Fig. 3 skipped
    sys.path.insert(0, str(ROOT / "experiments"))
    try:
        import figures as cli
    finally:
        sys.path.pop(0)
    c20 = _run_at_c(run_dir, tmp_path / "c20", lambda i: 0.0, c=20)
    written = cli.main([str(other), str(c20), "--out", str(tmp_path / "figs"), "--dpi", "40"])
    assert sorted(p.name for p in written) == ["fig4_steps_to_finish_curves.png",
                                               "fig4_steps_to_finish_vs_c.png"]
    assert "skip Fig. 3, which pools an algorithm's seeds: hrac on pointmaze: c = [10, 20]" \
        in capsys.readouterr().err


def test_horizon_table_is_each_c_final_values_mean_and_sem(run_dir, tmp_path):
    """``tables.horizon`` (``table1.py --horizon``): a row per algorithm and c, each cell
    the mean ± SEM over seeds of the final evaluation's value (training success: the last
    epoch's), recomputed here from the two runs' metrics.csv."""
    from s3jax import tables

    other = _run_at_c(run_dir, tmp_path / "c10", lambda i: 7.0)  # finishes 7 steps later

    lines = tables.horizon([other, run_dir]).splitlines()
    assert _cells(lines[0])[:5] == ["Task", "algorithm", "c", "seeds", "env steps / member"]
    body = [_cells(ln) for ln in lines[2:]]
    assert [(r[1], r[2]) for r in body] == [("S3", "5"), ("S3", "10"), ("HRAC", "5"), ("HRAC", "10")]
    last_steps = max(int(float(r["env_steps"])) for r in _csv_rows(run_dir))
    for row in body:
        algo, path = row[1].lower(), {"5": run_dir, "10": other}[row[2]]
        final = [r for r in _csv_rows(path)
                 if int(r["epoch"]) == EPOCHS - 1 and r["label"].startswith(algo + "-")]
        assert row[0] == "PointMaze" and row[3] == str(len(final)) == "2"
        assert row[4] == tables._steps(last_steps)
        for cell, metric in zip(row[5:], tables.HORIZON_METRICS.values(), strict=True):
            v = [float(r[metric]) for r in final]
            assert cell == f"{statistics.fmean(v):.3f} ± {statistics.stdev(v) / math.sqrt(2):.3f}"
    s3_c5, s3_c10 = (float(row[5].split(" ± ")[0]) for row in body[:2])
    assert s3_c10 == pytest.approx(s3_c5 + 7.0, abs=1e-3)  # each c's row is its own run's


def test_rollout_replays_evaluate(run_dir):
    """figures' rollout (which also keeps the full s_t for the MDN) = LoadedRun.evaluate."""
    loaded = s3jax.load(run_dir, member=0)
    key = jax.random.PRNGKey(3)
    _, traj = loaded.evaluate(key)
    mine = figures.eval_rollout(loaded, key)
    for k in ("positions", "subgoal_starts", "subgoal_targets"):
        np.testing.assert_allclose(mine[k], np.asarray(traj[k]), atol=1e-5)
    np.testing.assert_allclose(mine["subgoal_obs"][..., :2], mine["subgoal_starts"])


def _by_gid(ax, gid):
    return [c for c in ax.collections if isinstance(c, PathCollection) and c.get_gid() == gid]


def test_default_member_is_the_first_s3_arm_variants_included(tmp_path):
    for labels, expected in ((["hrac-s0", "s3-s0"], 1), (["hrac-s0", "s3-beta5-s0"], 1),
                             (["hiro-s0", "hrac-s1"], 0), (["s3x-s0", "hrac-s0"], 0)):
        (tmp_path / "config.json").write_text(json.dumps({"labels": labels}))
        assert figures.default_member(tmp_path) == expected, labels


def test_landing_states_draws_rollouts_and_mdn_moments(run_dir):
    saved = figures.checkpoint_epochs(run_dir)
    assert sorted(saved) == list(range(EPOCHS))  # keep=3 latest (best is one of them)
    # defaults: the first S3 member, every saved checkpoint
    fig = figures.landing_states(run_dir, key=5, n_ellipses=6)
    assert len(fig.axes) == EPOCHS
    assert {d["label"] for d in fig.s3jax_data.values()} == {"s3-s0"}
    c = 5
    for ax, ep in zip(fig.axes, range(EPOCHS), strict=True):
        if ep == 1:
            continue  # two checkpoints are enough to check against
        loaded = s3jax.load(run_dir, member=0, epoch=ep)
        assert loaded.epoch == ep
        traj = figures.eval_rollout(loaded, jax.random.PRNGKey(5))  # = evaluate (above)
        pos, starts = traj["positions"], traj["subgoal_starts"]
        landing = (pos[:, c - 1::c] - starts).reshape(-1, 2)  # s_{t+c} - s_t
        subgoal = (traj["subgoal_targets"] - starts).reshape(-1, 2)
        (land_sc,), (goal_sc,) = _by_gid(ax, "landings"), _by_gid(ax, "subgoals")
        np.testing.assert_allclose(land_sc.get_offsets(), landing, atol=1e-5)
        np.testing.assert_allclose(goal_sc.get_offsets(), subgoal, atol=1e-5)
        # ellipses: the MDN's mixture moments at the picked (s_t, g_t)
        obs = traj["subgoal_obs"].reshape(len(landing), -1)
        mean, cov = cd.predictive_moments(loaded.mdn(obs, subgoal))
        mean, cov = np.asarray(mean), np.asarray(cov)
        ellipses = [p for p in ax.patches if isinstance(p, Ellipse)]
        pick = fig.s3jax_data[ep]["pick"]
        assert len(ellipses) == len(pick) == 6
        for e, i in zip(ellipses, pick, strict=True):
            np.testing.assert_allclose(e.center, mean[i], rtol=1e-4, atol=1e-5)
            # 2-sigma ellipse: area = pi * (2 sqrt(l1)) (2 sqrt(l2)) = 4 pi sqrt(det)
            area = math.pi * e.width * e.height / 4
            assert area == pytest.approx(4 * math.pi * math.sqrt(np.linalg.det(cov[i])),
                                         rel=1e-3)
        (mu_sc,) = _by_gid(ax, "mdn_mean")
        np.testing.assert_allclose(mu_sc.get_offsets(), mean[pick], rtol=1e-4, atol=1e-5)
        assert not any(p.get_gid() == "hazard" for p in ax.patches)  # AntPush only
    fig = figures.landing_states(run_dir, member="hrac-s1", epochs=[1], n_ellipses=2)
    assert [d["label"] for d in fig.s3jax_data.values()] == ["hrac-s1"]
    with pytest.raises(ValueError, match="not saved"):
        figures.landing_states(run_dir, epochs=[99])


def test_eval_records_replay_the_checkpoints(run_dir):
    """Each evaluation record = a rollout of that epoch's checkpoint with the same key,
    and the records alone draw Fig. 5 and 6 (the path for runs whose checkpoints stayed
    on the GPU machine)."""
    assert figures.eval_record_epochs(run_dir) == list(range(EPOCHS))
    c, ep = 5, EPOCHS - 1
    rec = figures.read_eval_record(run_dir, ep)
    assert list(rec["labels"]) == LABELS
    key = evaluation_keys(read_record(run_dir)["seeds"], ep)
    for i in (0, 2):
        loaded = s3jax.load(run_dir, member=i, epoch=ep)
        traj = figures.eval_rollout(loaded, key[i])
        mine = figures.record_trajectory(rec, i)
        np.testing.assert_allclose(mine["positions"], traj["positions"], rtol=2e-3, atol=2e-3)
        np.testing.assert_allclose(mine["subgoal_targets"], traj["subgoal_targets"], atol=1e-5)
        d = figures.record_landing_data(rec, i, c)
        obs = traj["subgoal_obs"].reshape(len(d["subgoals"]), -1)
        mean, cov = cd.predictive_moments(loaded.mdn(obs, d["subgoals"]))
        np.testing.assert_allclose(d["pred_mean"], mean, rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(d["pred_cov"], cov, rtol=1e-4, atol=1e-6)
        success = (np.linalg.norm(traj["positions"] - np.asarray(loaded.trainer.env.eval_goal),
                                  axis=-1) < loaded.trainer.env.success_radius).any(1).mean()
        assert rec["eval_success_any"][i] == pytest.approx(success)
    fig = figures.landing_states(run_dir, source="records", n_ellipses=3)
    assert sorted(fig.s3jax_data) == list(range(EPOCHS))
    np.testing.assert_allclose(fig.s3jax_data[ep]["landings"],
                               figures.record_landing_data(rec, 0, c)["landings"])
    fig = figures.subgoal_trajectories([run_dir], n=3, source="records")
    assert [(d["label"], d["epoch"]) for d in fig.s3jax_data] == [("s3-s0", ep), ("hrac-s0", ep)]
    np.testing.assert_allclose(fig.s3jax_data[1]["subgoal_targets"],
                               rec["subgoal_targets"][2][:3])
    with pytest.raises(ValueError, match="source"):
        figures.landing_states(run_dir, source="disk")


def test_hazard_wedge():
    d = np.array([[0.0, 1.0], [1.0, 0.0], [-1.0, 2.0], [0.0, -1.0], [2.0, 1.0]])
    np.testing.assert_array_equal(figures.in_hazard(d), [True, False, True, False, False])


def test_subgoal_trajectories_s3_beside_hrac(run_dir):
    n = 10  # more than one evaluation call (8 episodes each)
    fig = figures.subgoal_trajectories([run_dir], n=n)
    assert [d["label"] for d in fig.s3jax_data] == ["s3-s0", "hrac-s0"]  # S3 first
    for ax, d in zip(fig.axes, fig.s3jax_data, strict=True):
        lines = [ln for ln in ax.get_lines() if ln.get_gid() == "subgoal_trajectory"]
        assert len(lines) == n
        np.testing.assert_allclose(np.stack([ln.get_xydata() for ln in lines]),
                                   d["subgoal_targets"][..., :2])
        assert d["subgoal_targets"].shape == (n, 50 // 5, 2)
    # explicit members, in any order: S3 still drawn first
    fig = figures.subgoal_trajectories([(run_dir, "hrac-s1"), (run_dir, 1)], n=3)
    assert [d["label"] for d in fig.s3jax_data] == ["s3-s1", "hrac-s1"]
    loaded = s3jax.load(run_dir, member="s3-s1")
    first = figures.eval_rollout(loaded, jax.random.fold_in(jax.random.PRNGKey(0), 0))
    np.testing.assert_allclose(fig.s3jax_data[0]["subgoal_targets"],
                               first["subgoal_targets"][:3])


def test_cli_writes_pngs(background):
    cli, log, out = background["cli"], background["cli_log"], background["cli_out"]
    rc = cli.wait(timeout=300)
    log.seek(0)
    assert rc == 0, log.read()[-3000:]
    expected = ["fig3_learning_curves.png", "fig4_steps_to_finish_curves.png",
                "fig4_steps_to_finish_vs_c.png",
                "fig5_landing_states_run_s3-s0.png", "fig6_subgoal_trajectories_pointmaze.png"]
    assert sorted(p.name for p in out.iterdir()) == sorted(expected)
    for name in expected:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_draws_the_fig6_members_it_is_given(run_dir, tmp_path, monkeypatch, capsys):
    sys.path.insert(0, str(ROOT / "experiments"))
    try:
        import figures as cli
    finally:
        sys.path.pop(0)
    drawn = []
    real = figures.subgoal_trajectories

    def spy(*args, **kwargs):
        fig = real(*args, **kwargs)
        drawn.append([d["label"] for d in fig.s3jax_data])
        return fig

    monkeypatch.setattr(cli.figures, "subgoal_trajectories", spy)
    with pytest.raises(SystemExit):  # refused before any figure is drawn
        cli.main([str(run_dir), "--out", str(tmp_path / "bad"), "--fig6-members", "hiro-s1"])
    assert "--fig6-members: member 'hiro-s1' not in" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists() and drawn == []
    written = cli.main([str(run_dir), "--out", str(tmp_path), "--n", "3", "--dpi", "40",
                        "--fig6-members", "hrac-s1", "1"])
    assert drawn == [["s3-s1", "hrac-s1"]]  # index 1 is s3-s1; S3 drawn first
    assert tmp_path / "fig6_subgoal_trajectories_pointmaze.png" in written


def test_notebooks_are_generated_and_clean():
    """Committed notebooks = the generator's output: outputs empty, no drift."""
    sys.path.insert(0, str(ROOT / "experiments" / "notebooks"))
    try:
        import make_notebooks
    finally:
        sys.path.pop(0)
    import nbformat

    assert [p.name for p in NOTEBOOKS] == sorted(make_notebooks.NOTEBOOKS)
    for path in NOTEBOOKS:
        nb = nbformat.read(path, as_version=4)
        for cell in nb.cells:
            if cell.cell_type == "code":
                assert cell.outputs == [] and cell.execution_count is None, path.name
        assert make_notebooks.build(path.name) == nbformat.read(path, as_version=4), (
            f"{path.name} differs from make_notebooks.py; regenerate it")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes(path, background):
    """Every cell runs (nbclient raises CellExecutionError otherwise) and a figure shows."""
    nb = background["notebooks"].result(timeout=900)[path.name]
    if isinstance(nb, Exception):
        raise nb
    import nbformat

    source = nbformat.read(path, as_version=4)
    assert [c.source for c in nb.cells] == [c.source for c in source.cells]  # each ran, as written
    assert all(c.get("execution_count") for c in nb.cells if c.cell_type == "code" and c.source.strip())
    outputs = [o for c in nb.cells for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    assert any(o.output_type in ("display_data", "execute_result") and "image/png" in o.data
               for o in outputs)


def _rewrite_success(src: Path, dst: Path,
                     values: dict[tuple[int, str], tuple[float | str, float | str]],
                     env: str | None = None) -> Path:
    """A copy of the run with chosen (any-step, final-step) success per (epoch, label);
    "" leaves a cell empty, as an epoch without evaluation logs it."""
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("checkpoints", "tb", "eval"))
    rows = _csv_rows(dst)
    for r in rows:
        if (int(r["epoch"]), r["label"]) in values:
            r["eval/success_any"], r["eval/success_final"] = map(str, values[(int(r["epoch"]), r["label"])])
    _write_rows(dst, rows)
    if env is not None:
        record = json.loads((dst / "config.json").read_text())
        record["config"]["env"] = env
        record.pop("env_config", None)  # another env's fields: rebuild from the overrides
        (dst / "config.json").write_text(json.dumps(record))
    return dst


def _cells(line: str) -> list[str]:
    """The cells of a markdown table row, empty ones included."""
    return [c.strip() for c in line.strip()[1:-1].split("|")]


def test_table1_is_the_last_evaluation_mean_and_sem_beside_the_paper(run_dir, tmp_path):
    from s3jax import tables

    last = EPOCHS - 1
    chosen = {(last, "s3-s0"): (0.1, 0.0), (last, "s3-s1"): (0.3, 0.2),
              (last, "hrac-s0"): (0.5, 0.5), (last, "hrac-s1"): (0.9, 0.7),
              (last - 1, "s3-s0"): (1.0, 1.0)}  # an earlier epoch: not in the table
    run = _rewrite_success(run_dir, tmp_path / "antmaze-run", chosen, env="antmaze")
    lines = tables.table1([run]).splitlines()
    assert _cells(lines[0])[3:6] == ["S3", "HRAC", "paper S3"]  # no HIRO member: no column
    any_row, final_row = (_cells(ln) for ln in lines[2:])
    steps = int(float(_csv_rows(run)[-1]["env_steps"]))
    assert any_row[:3] == ["AntMaze", f"{steps:,}" if steps % 1000 else f"{steps // 1000:,}k",
                           "any-step"]
    # by hand: SEM = stdev / sqrt(2) = |a - b| / 2 for two seeds
    assert any_row[3:5] == ["0.200 ± 0.100", "0.700 ± 0.200"]
    assert final_row[3:5] == ["0.100 ± 0.100", "0.600 ± 0.100"]
    assert any_row[5:] == ["0.827 ± 0.024", "0.790 ± 0.067", "0.832 ± 0.039"]  # SPEC 5
    assert final_row[5:] == ["", "", ""]
    # a task the paper does not have gets no paper numbers; runs are rows, not merged
    both = tables.table1([run, run_dir]).splitlines()
    assert len(both) == 6 and _cells(both[4])[0] == "PointMaze" and _cells(both[4])[5:] == [""] * 3

    rows = [r for r in _csv_rows(run_dir) if r["member"] == "0"]
    epoch_s = statistics.median(float(r["time/epoch_s"]) for r in rows[1:])
    per_epoch = float(rows[1]["env_steps"]) - float(rows[0]["env_steps"])
    (prov,) = tables.provenance([run_dir]).splitlines()[2:]
    cells = _cells(prov)
    assert cells[:2] == ["PointMaze", "run"] and cells[5] == "4"
    assert cells[8] == f"{epoch_s:.1f}"
    assert cells[10] == f"{4 * per_epoch / epoch_s:,.0f}"
    summary = json.loads((run_dir / "summary.json").read_text())
    assert cells[6] == f"{summary['wall_s']:,.0f} (1)"
    # a row resumed over device calls: wall summed over them, the first call's compile
    resumed = _rewrite_success(run_dir, tmp_path / "resumed", {})
    summary["calls"] = [{"wall_s": 500.4, "compile_s": {"epoch": 55.0, "evaluation": 17.0}},
                        {"wall_s": 1000.0, "compile_s": {"epoch": 12.0, "evaluation": 8.0}}]
    (resumed / "summary.json").write_text(json.dumps(summary))
    cells = _cells(tables.provenance([resumed]).splitlines()[2])
    assert cells[6:8] == ["1,500 (2)", "55 / 17"]  # a summary from before compile_wall_s
    summary["calls"][0]["compile_wall_s"] = 60.2  # the two compiles overlapped
    (resumed / "summary.json").write_text(json.dumps(summary))
    assert _cells(tables.provenance([resumed]).splitlines()[2])[7] == "55 / 17; 60"
    summary["calls"][1]["refilled_buffers"] = True  # resumed from a final save without them
    (resumed / "summary.json").write_text(json.dumps(summary))
    assert _cells(tables.provenance([resumed]).splitlines()[2])[6] == (
        "1,500 (2; buffers refilled in call 2)")
    # the physics steps the Ant envs undid: PointMaze logs none; a run that logs the
    # share gets share x each epoch's env steps, summed over members and epochs
    assert cells[12] == "not logged"
    undone = _rewrite_success(run_dir, tmp_path / "undone", {})
    rows = _csv_rows(undone)
    for r in rows:
        r["env/physics_failed"] = 0.0
    rows[-1]["env/physics_failed"] = 2 / per_epoch  # the last epoch of the last member
    rows[2]["env/physics_failed"] = 3 / per_epoch
    _write_rows(undone, rows)
    assert tables.undone_steps(undone) == 5
    assert _cells(tables.provenance([undone]).splitlines()[2])[12] == "5"


def test_curve_is_every_evaluation_and_each_seeds_last_evaluations_averaged(run_dir, tmp_path):
    from s3jax import tables

    success = {"s3-s0": (0.9, 0.2, 0.4), "s3-s1": (0.9, 0.4, 1.0),
               "hrac-s0": (0.9, 0.5, 0.5), "hrac-s1": (0.9, 0.3, 0.9)}
    chosen = {(epoch, label): (v[epoch], v[epoch]) for label, v in success.items()
              for epoch in range(EPOCHS)}
    run = _rewrite_success(run_dir, tmp_path / "antmaze-curve", chosen, env="antmaze")
    lines = tables.curve([run], last=2).splitlines()
    assert _cells(lines[0]) == ["Task", "run", "env steps / member", "S3", "HRAC"]  # no flips logged
    steps = {int(r["epoch"]): int(float(r["env_steps"])) for r in _csv_rows(run)}
    assert [_cells(ln)[2] for ln in lines[2:5]] == [tables._steps(steps[e]) for e in range(EPOCHS)]
    # by hand: SEM = |a - b| / 2 for two seeds
    assert _cells(lines[4])[3:] == ["0.700 ± 0.300", "0.700 ± 0.200"]
    summary = _cells(lines[5])
    assert summary[2] == (f"mean of the last 2 evaluations per seed "
                          f"({tables._steps(steps[1])}-{tables._steps(steps[2])})")
    assert summary[3:] == ["0.500 ± 0.200", "0.550 ± 0.050"]  # seeds 0.3, 0.7 and 0.5, 0.6
    # the last one alone is Table 1's cell; more than the run has takes all it has
    assert _cells(tables.curve([run], last=1).splitlines()[5])[3:] == \
        _cells(tables.table1([run]).splitlines()[2])[3:5]
    assert "the last 3 evaluations" in tables.curve([run], last=10)
    # an epoch without evaluation is no evaluation: the last 2 are then epochs 0 and 2
    gap = _rewrite_success(run, tmp_path / "gap", {(1, label): ("", "") for label in LABELS})
    lines = tables.curve([gap], last=2).splitlines()
    assert len(lines) == 5 and _cells(lines[4])[3:] == ["0.800 ± 0.150", "0.800 ± 0.100"]
    # common: the full run is cut to the evaluations the gap run has, and summarised over them
    both = tables.curve([run, gap], last=2, common=True).split("\n\n")
    assert [ln.split("|")[3:] for ln in both[0].splitlines()] == \
        [ln.split("|")[3:] for ln in both[1].splitlines()]
    assert "0.800 ± 0.150" in both[0].splitlines()[-1]
    assert len(tables.curve([run, gap], last=2).split("\n\n")[0].splitlines()) == 6
    none = _rewrite_success(run, tmp_path / "none", {(e, label): ("", "") for e in (0, 2)
                                                      for label in LABELS})
    with pytest.raises(ValueError, match="share no evaluated env step"):
        tables.curve([gap, none], common=True)
    rows = _csv_rows(run)
    flipped = {"s3-s0": 0.5, "s3-s1": 1.0, "hrac-s0": 0.0, "hrac-s1": 0.2}
    for r in rows:
        r["eval/flipped_final"] = str(flipped[r["label"]]) if r["epoch"] == "2" else ""
    _write_rows(run, rows)
    lines = tables.curve([run], last=2).splitlines()
    assert _cells(lines[0])[-1] == "on their backs (S3 / HRAC)"
    assert _cells(lines[4])[-1] == "0.75 / 0.10" and _cells(lines[3])[-1] == "- / -"
    with pytest.raises(ValueError, match="last must be >= 1"):
        tables.curve([run], last=0)


def test_curve_and_paired_follow_another_evaluation_metric(run_dir, tmp_path):
    """``curve(metric=...)`` / ``paired(metric=...)`` (``table1.py --metric``): steps to
    finish at every evaluation and over each seed's last evaluations, as any-step success
    is followed; a metric a run never logged, or one not per evaluation, is refused."""
    from s3jax import tables

    steps_to_finish = {"s3-s0": (500, 420, 380), "s3-s1": (500, 460, 300),
                       "hrac-s0": (500, 400, 400), "hrac-s1": (500, 500, 360)}
    run = _rewrite_success(run_dir, tmp_path / "antmaze-steps", {}, env="antmaze")
    rows = _csv_rows(run)
    for r in rows:
        if r["eval/success_any"]:
            r["eval/steps_to_finish"] = str(steps_to_finish[r["label"]][int(r["epoch"])])
    _write_rows(run, rows)
    lines = tables.curve([run], last=2, metric="eval/steps_to_finish").splitlines()
    assert _cells(lines[4])[3:5] == ["340.000 ± 40.000", "380.000 ± 20.000"]
    # seeds' last two: S3 400 and 380, HRAC 400 and 430
    assert _cells(lines[5])[3:5] == ["390.000 ± 10.000", "415.000 ± 15.000"]
    assert tables.curve([run], last=2) != tables.curve([run], last=2, metric="eval/steps_to_finish")
    row = _cells(tables.paired([run], last=2, metric="eval/steps_to_finish").splitlines()[2])
    # S3 - HRAC by seed: last -20, -60; over the last two 0, -50
    assert row[2:4] == ["S3 - HRAC", "0, 1"]
    assert row[4].startswith("-40.000 ± 20.000") and row[6].startswith("-25.000 ± 25.000")
    assert row[5] == "0 / 0 / 2" and row[7] == "0 / 1 / 1"
    for r in rows:
        r["eval/steps_to_finish"] = ""
    _write_rows(run, rows)
    with pytest.raises(ValueError, match="logged no eval/steps_to_finish"):
        tables.curve([run], metric="eval/steps_to_finish")
    with pytest.raises(ValueError, match="unknown metric 'train/success_any'"):
        tables.paired([run], metric="train/success_any")


def test_paired_differences_are_taken_seed_by_seed(run_dir, tmp_path):
    """``tables.paired``: S3 - HRAC seed by seed, at the last evaluation and over each
    seed's last evaluations, with how many seeds S3 is above, level with and below; the
    same from a run split by seed and merged; a pair with no seed in common has no row."""
    from s3jax import tables

    success = {"s3-s0": (0.9, 0.2, 0.4), "s3-s1": (0.9, 0.4, 1.0),
               "hrac-s0": (0.9, 0.5, 0.5), "hrac-s1": (0.9, 0.1, 0.7)}
    chosen = {(epoch, label): (v[epoch], v[epoch]) for label, v in success.items()
              for epoch in range(EPOCHS)}
    run = _rewrite_success(run_dir, tmp_path / "antmaze-paired", chosen, env="antmaze")
    steps = {int(r["epoch"]): int(float(r["env_steps"])) for r in _csv_rows(run)}
    lines = tables.paired([run], last=2).splitlines()
    assert len(lines) == 3
    row = _cells(lines[2])
    # by hand: at the last evaluation -0.1 and +0.3; over epochs 1-2, 0.3 - 0.5 and 0.7 - 0.4
    assert row[:4] == ["AntMaze", "antmaze-paired", "S3 - HRAC", "0, 1"]
    assert row[4:] == [f"+0.100 ± 0.200 ({tables._steps(steps[2])})", "1 / 0 / 1",
                       f"+0.050 ± 0.250 (2: {tables._steps(steps[1])}-{tables._steps(steps[2])})",
                       "1 / 0 / 1"]
    level = _rewrite_success(run, tmp_path / "level", {(2, "s3-s0"): (0.5, 0.5)})
    assert _cells(tables.paired([level], last=2).splitlines()[2])[5] == "1 / 1 / 0"
    seed0 = _sub_run(run, tmp_path / "seed0", "*", seeds=(0,))
    seed1 = _sub_run(run, tmp_path / "seed1", "*", seeds=(1,))
    merged = _cells(tables.paired([seed0, seed1], last=2, merge=True).splitlines()[2])
    assert merged[1] == "seed0 + seed1" and merged[2:] == row[2:]
    s3_0 = _sub_run(run, tmp_path / "s3_0", "s3", seeds=(0,))
    hrac_1 = _sub_run(run, tmp_path / "hrac_1", "hrac", seeds=(1,))
    assert len(tables.paired([s3_0, hrac_1], merge=True).splitlines()) == 2
    with pytest.raises(ValueError, match="last must be >= 1"):
        tables.paired([run], last=0)


def _sub_run(src: Path, dst: Path, algo: str, drop_epoch: int | None = None,
             seeds: tuple[int, ...] | None = None) -> Path:
    """A copy of the run holding only ``algo``'s members (``"*"``: every algorithm's;
    ``seeds``: only those seeds'), renumbered, as a program of those members alone writes
    it (a run split by algorithm or seed); ``drop_epoch`` leaves that epoch's rows out."""
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("checkpoints", "tb", "eval"))
    record = json.loads((dst / "config.json").read_text())
    keep = [i for i, label in enumerate(record["labels"])
            if algo in ("*", label.split("-")[0])
            and (seeds is None or int(label.rsplit("-s", 1)[1]) in seeds)]
    record["labels"] = [record["labels"][i] for i in keep]
    record["hypers"] = [record["hypers"][i] for i in keep]
    (dst / "config.json").write_text(json.dumps(record))
    rows = [r for r in _csv_rows(dst) if int(r["member"]) in keep and int(r["epoch"]) != drop_epoch]
    for r in rows:
        r["member"] = str(keep.index(int(r["member"])))
    _write_rows(dst, rows)
    return dst


def test_table1_merges_a_row_split_by_algorithm_and_only_that(run_dir, tmp_path):
    from s3jax import tables

    last = EPOCHS - 1
    chosen = {(last, "s3-s0"): (0.1, 0.0), (last, "s3-s1"): (0.3, 0.2),
              (last, "hrac-s0"): (0.5, 0.5), (last, "hrac-s1"): (0.9, 0.7)}
    whole = _rewrite_success(run_dir, tmp_path / "whole", chosen, env="antmaze")
    s3 = _sub_run(whole, tmp_path / "s3", "s3")
    hrac = _sub_run(whole, tmp_path / "hrac", "hrac")
    assert _cells(tables.table1([s3]).splitlines()[0])[3:5] == ["S3", "paper S3"]
    # unmerged, each program is its own row pair; merged, they are the whole run's
    assert len(tables.table1([s3, hrac]).splitlines()) == 6
    assert tables.table1([s3, hrac], merge=True) == tables.table1([whole])
    assert tables.table1([hrac, s3], merge=True) == tables.table1([whole])
    assert len(tables.provenance([s3, hrac]).splitlines()) == 4  # a row per program
    # what is not one population split by algorithm is refused, saying why
    with pytest.raises(ValueError, match=r"member\(s\) \['s3-s0', 's3-s1'\] in both"):
        tables.table1([s3, s3], merge=True)
    # a population split by seed pools the seeds of each algorithm
    seed0 = _sub_run(whole, tmp_path / "seed0", "*", seeds=(0,))
    seed1 = _sub_run(whole, tmp_path / "seed1", "*", seeds=(1,))
    assert tables.table1([seed0, seed1], merge=True) == tables.table1([whole])
    # one draw of every algorithm, the next draw's seeds split by algorithm over two runs
    s3_1 = _sub_run(whole, tmp_path / "s3_1", "s3", seeds=(1,))
    hrac_1 = _sub_run(whole, tmp_path / "hrac_1", "hrac", seeds=(1,))
    assert tables.table1([seed0, s3_1, hrac_1], merge=True) == tables.table1([whole])
    # and one curve of the pooled seeds, the whole run's but for the run column
    pooled = tables.curve([seed0, seed1], merge=True).splitlines()
    assert [ln.split("|")[3:] for ln in pooled] == \
        [ln.split("|")[3:] for ln in tables.curve([whole]).splitlines()]
    assert _cells(pooled[2])[1] == "seed0 + seed1"
    with pytest.raises(ValueError, match="in both"):
        tables.curve([s3, seed1], merge=True)
    hrac0 = _sub_run(whole, tmp_path / "hrac0", "hrac", seeds=(0,))
    hrac1 = _sub_run(whole, tmp_path / "hrac1", "hrac", seeds=(1,))
    assert tables.table1([hrac1, s3, hrac0], merge=True) == tables.table1([whole])
    assert tables.table1([s3, hrac0, hrac1], merge=True) == tables.table1([whole])
    # HRAC from one seed alone: its cell is that seed's, SEM 0
    assert _cells(tables.table1([s3, hrac1], merge=True).splitlines()[2])[3:5] == \
        ["0.200 ± 0.100", "0.900 ± 0.000"]
    with pytest.raises(ValueError, match=r"member\(s\) \['s3-s1'\] in both"):
        tables.table1([s3, seed1], merge=True)
    record = json.loads((hrac1 / "config.json").read_text())
    beta = record["hypers"][0]["beta"]
    record["hypers"][0]["beta"] = beta + 1.0  # the same label, another arm: not pooled
    (hrac1 / "config.json").write_text(json.dumps(record))
    for order in ([hrac0, hrac1], [s3, hrac0, hrac1]):  # HRAC first in the second run
        with pytest.raises(ValueError,
                           match=rf"hrac hyper.beta: hrac0 {beta!r} vs hrac1 {beta + 1.0!r}"):
            tables.table1(order, merge=True)
    other = _sub_run(whole, tmp_path / "wider", "hrac")
    record = json.loads((other / "config.json").read_text())
    record["config"]["num_envs"] += 1
    record["config"]["total_env_steps"] *= 2  # a longer budget alone would be fine
    (other / "config.json").write_text(json.dumps(record))
    with pytest.raises(ValueError, match=r"num_envs: s3 8 vs wider 9") as err:
        tables.table1([s3, other], merge=True)
    assert "total_env_steps" not in str(err.value)
    physics = {}
    for name, ls in (("ls4", 4), ("ls10", 10)):  # as recorded by a run: its env's fields
        physics[name] = _sub_run(whole, tmp_path / name, "s3" if ls == 4 else "hrac")
        record = json.loads((physics[name] / "config.json").read_text())
        record["env_config"] = {"ls_iterations": ls, "iterations": 10}
        (physics[name] / "config.json").write_text(json.dumps(record))
    with pytest.raises(ValueError, match=r"env_config.ls_iterations: ls4 4 vs ls10 10"):
        tables.table1([physics["ls4"], physics["ls10"]], merge=True)
    shorter = _sub_run(whole, tmp_path / "shorter", "hrac", drop_epoch=last)
    with pytest.raises(ValueError, match="last evaluation at"):
        tables.table1([s3, shorter], merge=True)


def test_table1_cli_refuses_what_is_not_an_evaluated_run(run_dir, tmp_path, capsys):
    from s3jax import tables

    sys.path.insert(0, str(ROOT / "experiments"))
    try:
        import table1 as cli
    finally:
        sys.path.pop(0)
    text = cli.main([str(run_dir), "--out", str(tmp_path / "t.md")])
    assert (tmp_path / "t.md").read_text() == text and "Provenance:" in text
    assert "Failed evaluation episodes:" not in text
    with_failures = cli.main([str(run_dir), "--failures"])
    assert with_failures.startswith(text) and "Failed evaluation episodes:" in with_failures
    with_curve = cli.main([str(run_dir), "--curve", "--last", "2"])
    assert cli.main([str(run_dir), "--curve", "--last", "2", "--common"]) == with_curve  # one run
    assert with_curve.startswith(text) and "mean of the last 2 evaluations" in with_curve
    with_paired = cli.main([str(run_dir), "--paired", "--last", "2"])
    assert with_paired.startswith(text) and "Seed-paired differences (eval/success_any):" in with_paired
    by_steps = cli.main([str(run_dir), "--curve", "--last", "2", "--metric", "eval/steps_to_finish"])
    assert by_steps == (f"{text}\nEvaluations over training (eval/steps_to_finish):\n\n"
                        f"{tables.curve([run_dir], 2, metric='eval/steps_to_finish')}")
    with pytest.raises(SystemExit):
        cli.main([str(run_dir), "--metric", "eval/final_distance"])  # no --curve or --paired
    assert "--metric is the metric of --curve or --paired" in capsys.readouterr().err
    assert "| S3 - HRAC | 0, 1 |" in with_paired
    with_horizon = cli.main([str(run_dir), "--horizon"])
    assert with_horizon == f"{text}\nHorizon study (Fig. 4):\n\n{tables.horizon([run_dir])}"
    with pytest.raises(SystemExit):
        cli.main([str(run_dir), "--curve", "--last", "0"])
    assert "last must be >= 1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main([str(run_dir), "--by-member"])  # nothing to split
    assert "--by-member splits" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main([str(run_dir), str(run_dir), "--merge"])  # S3 and HRAC in both
    assert "in both" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main([str(tmp_path)])  # no config.json
    assert "not a run directory" in capsys.readouterr().err
    never = {(int(r["epoch"]), r["label"]): ("", "") for r in _csv_rows(run_dir)}
    bare = _rewrite_success(run_dir, tmp_path / "bare", never)  # no evaluation logged
    with pytest.raises(SystemExit):
        cli.main([str(bare)])
    assert "no evaluation" in capsys.readouterr().err


def test_failure_modes_count_stalled_ants_and_where_they_were_sent(run_dir, tmp_path):
    """A hand-made record (PointMaze: goal (3, 3), radius 1, 50 steps): per member one
    episode reaches the goal, one stops at (1, 0) after step 4, one keeps moving. The S3
    members' stopped agents were sent towards the goal, one of them ended on its back;
    the HRAC members' were sent away."""
    from s3jax import tables

    run = _rewrite_success(run_dir, tmp_path / "made", {})
    t, c = 50, 5
    k = np.arange(t)[:, None]
    reach = np.hstack([3 * k / (t - 1), 3 * k / (t - 1)])
    stop = np.hstack([0.25 * np.minimum(k, 4), 0 * k])  # at rest from step 4 on
    wander = np.hstack([-0.1 * k, 0 * k])
    positions = np.broadcast_to(np.stack([reach, stop, wander]), (4, 3, t, 2)).copy()
    subgoals = np.zeros((4, 3, t // c, 2))
    subgoals[:2, 1, -1] = (2.0, 3.0)  # S3: from (1, 0) straight at the goal
    subgoals[2:, 1, -1] = (-1.0, 0.0)  # HRAC: away from it
    upright = np.ones((4, 3, t))
    upright[0, 1, 30:] = -1.0  # s3-s0's stopped agent ends on its back
    (run / "eval").mkdir()
    np.savez(run / "eval" / "epoch_000002.npz", labels=np.asarray(LABELS),
             positions=positions.astype(np.float16), subgoals=subgoals, upright=upright)
    got = tables.failure_modes(run)
    assert got["s3"] == {"episodes": 6, "failed": 4, "stalled": 2, "stall_step": 4.0,
                         "stall_travel": 1.0, "towards_goal": 1.0, "flipped": 0.5,
                         "turned": 1 / 6, "turn_step": 30.0, "turn_by_block": None,
                         "entered_block_cell": None, "ended_in_chasm": None,
                         # closest approach of the stopped (from (1, 0)) and wandering
                         # (from the start (0, 0)) agents to the goal (3, 3)
                         "closest_median": pytest.approx((13 ** 0.5 + 18 ** 0.5) / 2),
                         "closest_min": pytest.approx(13 ** 0.5)}
    assert got["hrac"]["towards_goal"] == 0.0 and got["hrac"]["flipped"] == 0.0
    assert got["hrac"]["turned"] == 0.0 and np.isnan(got["hrac"]["turn_step"])
    per = tables.failure_modes(run, by_member=True)  # the same record split by seed
    assert list(per) == LABELS
    assert (per["s3-s0"]["flipped"], per["s3-s1"]["flipped"]) == (1.0, 0.0)
    assert per["s3-s0"]["failed"] + per["s3-s1"]["failed"] == got["s3"]["failed"]
    by_member = [_cells(line) for line in tables.failures([run], by_member=True).splitlines()]
    assert by_member[0][3] == "member" and [r[3] for r in by_member[2:]] == LABELS
    rows = [_cells(line) for line in tables.failures([run]).splitlines()[2:]]
    assert [r[3:] for r in rows] == [
        ["hrac", "4 / 6", "2 (50 %)", "4", "1.0", "0 %", "0 %", "0 %", "", "no block", "no block",
         "no chasm", "3.9; 3.6"],
        ["s3", "4 / 6", "2 (50 %)", "4", "1.0", "100 %", "50 %", "17 %", "30", "no block", "no block",
         "no chasm", "3.9; 3.6"],
    ]
    # In AntPush (block at (0, 8), its cell |x| < 4, 4 < y < 12): a turn at (0, 5) is by
    # the block, one at (10, 10) not; (0, 5) lies in the block's cell, (10, 10) and the
    # start (0, 0) do not.
    pushed = _rewrite_success(run_dir, tmp_path / "pushed", {}, env="antpush")
    at = np.zeros((4, 3, t, 2))
    at[0, 0], at[1, 0] = (0.0, 5.0), (10.0, 10.0)
    turns = np.ones((4, 3, t))
    turns[0, 0, 10:] = turns[1, 0, 20:] = -1.0
    (pushed / "eval").mkdir()
    np.savez(pushed / "eval" / "epoch_000002.npz", labels=np.asarray(LABELS),
             positions=at.astype(np.float16), subgoals=subgoals, upright=turns)
    s3 = tables.failure_modes(pushed)["s3"]
    assert (s3["turned"], s3["turn_step"], s3["turn_by_block"]) == (2 / 6, 15.0, 0.5)
    assert s3["entered_block_cell"] == 1 / 6
    assert tables.failure_modes(pushed)["hrac"]["entered_block_cell"] == 0.0
    assert s3["closest_min"] == pytest.approx(181 ** 0.5)  # (10, 10) from the goal (0, 19)
    assert _cells(tables.failures([pushed]).splitlines()[-1])[-6:] == [
        "33 %", "15", "50 %", "17 %", "no chasm", "19.0; 13.5"]
    # In AntFall (chasm cells x in (-4, 12), 12 < y < 20; platforms' top at z = 4): an ant
    # that ends at (0, 16) low is down in the chasm; one at (8, 16) on top of the pushed-in
    # block, or one at the start, is not. A record without heights cannot tell.
    fall = _rewrite_success(run_dir, tmp_path / "fall", {}, env="antfall")
    ends = np.zeros((4, 3, t, 3))
    ends[..., 2] = 4.5
    ends[0, 0, -1], ends[0, 1, -1] = (0.0, 16.0, 0.3), (8.0, 16.0, 4.5)
    ends[2, 2, -5:] = (11.0, 19.0, 0.3)  # hrac-s0, in the east chasm cell at its end
    (fall / "eval").mkdir()
    np.savez(fall / "eval" / "epoch_000002.npz", labels=np.asarray(LABELS),
             positions=ends.astype(np.float16), subgoals=np.zeros((4, 3, t // c, 3)),
             upright=turns)
    got = tables.failure_modes(fall)
    assert (got["s3"]["ended_in_chasm"], got["hrac"]["ended_in_chasm"]) == (1 / 6, 1 / 6)
    assert got["s3"]["entered_block_cell"] == 0.0  # (8, 16) is the chasm's, not the block's
    assert _cells(tables.failures([fall]).splitlines()[-1])[-2] == "17 %"
    np.savez(fall / "eval" / "epoch_000002.npz", labels=np.asarray(LABELS),
             positions=ends[..., :2].astype(np.float16), subgoals=subgoals, upright=turns)
    assert _cells(tables.failures([fall]).splitlines()[-1])[-2] == "not recorded"
    np.savez(run / "eval" / "epoch_000002.npz", labels=np.asarray(LABELS),
             positions=positions.astype(np.float16), subgoals=subgoals)  # an older record
    assert _cells(tables.failures([run]).splitlines()[2])[-4] == "not recorded"


def test_turn_context_sets_each_first_turn_beside_its_base_rate(run_dir, tmp_path):
    """A hand-made AntMaze record (50 steps, c = 5): per S3 member one ant stays upright
    at the start (0, 0), 4 from every wall; one stands 0.5 from the south wall and turns
    over at step 22, in the one period whose subgoal (7, 0) is beyond FAR_SUBGOAL; one
    turns over at (0, 0) at step 40, the first step of its period. The HRAC members'
    ants stay upright. Every share is then a count of steps or periods."""
    from s3jax import tables

    run = _rewrite_success(run_dir, tmp_path / "maze", {}, env="antmaze")
    t, c = 50, 5
    positions = np.zeros((4, 3, t, 2))
    positions[:2, 1, :, 1] = -3.5  # the south wall's face is at y = -4
    upright = np.ones((4, 3, t))
    upright[:2, 1, 22:] = upright[:2, 2, 40:] = -1.0
    subgoals = np.tile(np.array([1.0, 0.0]), (4, 3, t // c, 1))
    subgoals[:2, 1, 4] = (7.0, 0.0)  # period 4: steps 20-24
    (run / "eval").mkdir()
    np.savez(run / "eval" / "epoch_000002.npz", labels=np.asarray(LABELS),
             positions=positions.astype(np.float16), subgoals=subgoals, upright=upright)
    got = tables.turn_context(run)
    # upright steps: 50 + 22 + 40, the 22 by the wall; periods begun upright: 10 + 5 + 9
    assert got["s3"] == pytest.approx({
        "episodes": 6, "turned": 2 / 3, "turn_near_wall": 0.5, "upright_near_wall": 22 / 112,
        "far_periods": 1 / 24, "turn_if_far": 1.0, "turn_if_near": 1 / 23, "turns_far": 0.5})
    hrac = got["hrac"]
    assert (hrac["turned"], hrac["upright_near_wall"], hrac["far_periods"],
            hrac["turn_if_near"]) == (0.0, 0.0, 0.0, 0.0)
    per = tables.turn_context(run, by_member=True)
    assert list(per) == LABELS and per["s3-s1"]["episodes"] == 3
    assert {**per["s3-s1"], "episodes": 6} == pytest.approx(got["s3"])  # both S3 seeds alike
    assert all(np.isnan(hrac[k]) for k in ("turn_near_wall", "turn_if_far", "turns_far"))
    rows = [_cells(line) for line in tables.turns([run]).splitlines()[2:]]
    assert [r[3:] for r in rows] == [
        ["hrac", "0 %", "none", "0 %", "0.0 %", "none", "0.0 %", "none"],
        ["s3", "67 %", "50 %", "20 %", "4.2 %", "100.0 %", "4.3 %", "50 %"],
    ]
    np.savez(run / "eval" / "epoch_000002.npz", labels=np.asarray(LABELS),
             positions=positions.astype(np.float16), subgoals=subgoals)  # no up axis
    with pytest.raises(ValueError, match="up axis"):
        tables.turn_context(run)


def test_posture_dispersion_is_each_members_psi_split_by_the_ants_posture(run_dir, tmp_path):
    """A hand-made AntMaze record (50 steps, c = 5, 10 periods): per S3 member one ant
    stays upright, one is on its back from step 20 (periods 4-9), one from step 22
    (periods 5-9: period 4 began upright). The MDN predicts diag(0.1, 0.1) for a period
    begun upright, diag(0.01, 0.01) for one begun on its back, so trace Psi is 0.2 and
    0.02, logdet 2 log 0.1 and 2 log 0.01. The HRAC members' ants stay upright, their
    Psi is miss_sq: the trace plus the squared miss of the mean (0, 0) at the subgoal
    (1, 0)."""
    from s3jax import tables

    run = _rewrite_success(run_dir, tmp_path / "postures", {}, env="antmaze")
    t, c = 50, 5
    upright = np.ones((4, 3, t))
    upright[:2, 1, 20:] = upright[:2, 2, 22:] = -1.0
    on_back = upright[..., ::c] < 0
    cov = np.where(on_back[..., None, None], 0.01, 0.1) * np.eye(2)
    subgoals = np.tile(np.array([1.0, 0.0]), (4, 3, t // c, 1))
    record = dict(labels=np.asarray(LABELS), positions=np.zeros((4, 3, t, 2), np.float16),
                  subgoals=subgoals, upright=upright.astype(np.float16),
                  pred_mean=np.zeros((4, 3, t // c, 2)), pred_cov=cov)
    (run / "eval").mkdir()
    np.savez(run / "eval" / "epoch_000002.npz", **record)
    config = json.loads((run / "config.json").read_text())
    for hyper, label in zip(config["hypers"], config["labels"], strict=True):
        hyper["dispersion"] = "trace" if label.startswith("s3") else "miss_sq"
    (run / "config.json").write_text(json.dumps(config))
    got = tables.posture_dispersion(run)
    s3_hyper = config["hypers"][config["labels"].index("s3-s0")]
    beta, gamma = s3_hyper["beta"], s3_hyper["manager_discount"]
    assert beta > 0 and s3_hyper["shaping"] == "pbrs" and s3_hyper["shaping_gamma"]
    # PBRS per period, Phi = -beta Psi and 0 before the first: gamma Phi_m - Phi_{m-1}.
    # Upright throughout: -0.2 beta gamma, then 0.2 beta (1 - gamma) nine times; turned
    # over at period 4 (or 5): the period it turns pays beta (0.2 - 0.02 gamma), those
    # after 0.02 beta (1 - gamma).
    first, up, turn, down = 0.2 * beta * gamma, 0.2 * beta * (1 - gamma), \
        beta * (0.2 - 0.02 * gamma), 0.02 * beta * (1 - gamma)
    episodes = [[first] + [up] * 9, [first] + [up] * 3 + [turn] + [down] * 5,
                [first] + [up] * 4 + [turn] + [down] * 4]
    terms = np.array(episodes * 2)  # two S3 members
    assert got["s3"] == pytest.approx({
        "periods": 60, "on_back": 22 / 60, "psi_upright": 0.2, "psi_on_back": 0.02,
        "beta": beta, "beta_gap": beta * 0.18, "shaping_abs_mean": terms.mean(),
        "shaping_abs_p99": np.percentile(terms, 99)}, rel=1e-5)
    hrac = got["hrac"]
    assert (hrac["on_back"], hrac["beta"]) == (0.0, 0.0)
    assert hrac["psi_upright"] == pytest.approx(1.2) and np.isnan(hrac["psi_on_back"])
    assert hrac["shaping_abs_mean"] == hrac["shaping_abs_p99"] == 0.0  # beta 0: no term
    rows = [_cells(line) for line in tables.postures([run]).splitlines()[2:]]
    assert [r[3:] for r in rows] == [["hrac", "0 %", "1.200", "", "0", "", "0.0000; 0.000"],
                                     ["s3", "37 %", "0.200", "0.020", f"{beta:g}",
                                      f"{beta * 0.18:.3f}",
                                      f"{terms.mean():.4f}; {np.percentile(terms, 99):.3f}"]]
    config["hypers"][0]["dispersion"] = "logdet"  # s3-s0 alone: the S3 arm mixes two Psi
    (run / "config.json").write_text(json.dumps(config))
    s3 = tables.posture_dispersion(run)["s3"]
    assert s3["psi_upright"] == pytest.approx((2 * np.log(0.1) + 0.2) / 2, rel=1e-5)
    assert s3["psi_on_back"] == pytest.approx((2 * np.log(0.01) + 0.02) / 2, rel=1e-5)
    per = tables.posture_dispersion(run, by_member=True)  # each seed its own Psi
    assert per["s3-s0"]["psi_upright"] == pytest.approx(2 * np.log(0.1), rel=1e-5)
    assert per["s3-s1"]["psi_upright"] == pytest.approx(0.2, rel=1e-5)
    config["hypers"][0]["dispersion"] = "cvar"
    (run / "config.json").write_text(json.dumps(config))
    with pytest.raises(ValueError, match="components"):
        tables.posture_dispersion(run)
    del record["pred_cov"]
    np.savez(run / "eval" / "epoch_000002.npz", **record)  # a record without the moments
    with pytest.raises(ValueError, match="pred_cov"):
        tables.posture_dispersion(run)
