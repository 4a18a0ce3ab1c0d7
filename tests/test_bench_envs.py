"""``experiments/bench_envs.py``: what its ``--out`` file keeps when a probe calls it once
per setting (2026-12-24: written afresh each call, the file kept only the last row), and
when a call is cut short (2026-12-24: a yardstick call cut at its timeout brought back
nothing, the table being written only at the end)."""

from __future__ import annotations

import sys

import pytest

from experiments import bench_envs


def test_out_collects_each_calls_table_with_its_settings(tmp_path, monkeypatch):
    """Two calls with one ``--out`` leave both tables, each under a header naming its
    overrides and XLA_FLAGS; the timing itself is stubbed (``run``), not what is tested."""
    def fake_run(names, batches, steps, repeats, overrides, ant_solver=None, on_row=None):
        rate = 100.0 * (1 + len(overrides))
        row = {"env": names[0], "batch": batches[0], "oom": False, "control": rate,
               "physics": 5 * rate, "call_s": 0.5, "compile_s": 1.0}
        on_row(row, [row])
        return [row]

    monkeypatch.setattr(bench_envs, "run", fake_run)
    out = tmp_path / "physics.md"
    args = ["bench_envs", "--envs", "antfall", "--batch-sizes", "8", "--no-yardstick", "--out", str(out)]
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    monkeypatch.setattr(sys, "argv", args + ["--override", "ls_iterations=4"])
    bench_envs.main()
    monkeypatch.setenv("XLA_FLAGS", "--xla_gpu_triton_gemm_any=True")
    monkeypatch.setattr(sys, "argv", args)
    bench_envs.main()
    lines = out.read_text().splitlines()
    headers = [line for line in lines if "control steps per call" in line]
    rows = [line for line in lines if line.startswith("| antfall")]
    assert len(headers) == 2 and len(rows) == 2
    assert headers[0].endswith("overrides {'ls_iterations': 4}")
    assert headers[1].endswith("overrides none, XLA_FLAGS --xla_gpu_triton_gemm_any=True")
    assert rows[0].startswith("| antfall | 8 | 200 | 1,000 |")
    assert rows[1].startswith("| antfall | 8 | 100 | 500 |")
    assert rows[0].endswith("| no yardstick |")  # not a ratio of nan
    assert lines.index(headers[0]) < lines.index(rows[0]) < lines.index(headers[1]) < lines.index(rows[1])


def test_a_cut_run_leaves_the_rows_it_measured_in_out(tmp_path, monkeypatch):
    """Killed after the yardstick's row and one task's (here: the bench raising in the
    next row, as a timeout's signal would), ``--out`` already holds the header and both
    rows, the task's ratio against the ant included; nothing of the row never measured."""
    def rows_then_cut(env, n_frames, limit, batch, steps, repeats):
        if env.name == "antfall":
            raise KeyboardInterrupt
        rate = 400.0 if env.name == bench_envs.YARDSTICK else 100.0
        return {"compile_s": 1.0, "call_s": 0.5, "control": rate, "physics": 5 * rate}

    class Named:
        def __init__(self, name):
            self.name = name

    monkeypatch.setattr(bench_envs, "make_env", lambda name, overrides, ant_solver=None: (Named(name), 5, 1.0))
    monkeypatch.setattr(bench_envs, "bench_one", rows_then_cut)
    out = tmp_path / "yardstick.md"
    monkeypatch.setattr(sys, "argv", ["bench_envs", "--envs", "antmaze,antfall", "--batch-sizes", "8",
                                      "--out", str(out)])
    with pytest.raises(KeyboardInterrupt):
        bench_envs.main()
    lines = out.read_text().splitlines()
    assert any("control steps per call" in line for line in lines)
    assert [line for line in lines if line.startswith("| ") and "batch" not in line] == [
        f"| {bench_envs.YARDSTICK} | 8 | 400 | 2,000 | 0.500 | 1.0 | 1.00 |",
        "| antmaze | 8 | 100 | 500 | 0.500 | 1.0 | 0.25 |",
    ]


def test_the_yardstick_runs_first_so_a_cut_run_has_printed_it(monkeypatch):
    """The probes give a bench a timeout; Brax's ant goes first so that its row, the
    ratio's denominator, is printed even when the tasks after it are cut off."""
    seen = []

    def fake_run(names, batches, steps, repeats, overrides, ant_solver=None, on_row=None):
        seen.append(names)
        return [{"env": name, "batch": batches[0], "oom": False, "control": 1.0,
                 "physics": 5.0, "call_s": 0.5, "compile_s": 1.0} for name in names]

    monkeypatch.setattr(bench_envs, "run", fake_run)
    monkeypatch.setattr(sys, "argv", ["bench_envs", "--envs", "antmaze,antfall", "--batch-sizes", "8"])
    bench_envs.main()
    monkeypatch.setattr(sys, "argv", ["bench_envs", "--envs", "antfall", "--no-yardstick"])
    bench_envs.main()
    assert seen == [[bench_envs.YARDSTICK, "antmaze", "antfall"], ["antfall"]]


def test_ant_solver_gives_the_yardstick_the_tasks_solver_and_only_it():
    """``--ant-solver I/L`` replaces Brax's 1 Newton iteration and 4 line-search steps
    in the ant's model; a task built beside it keeps its own solver caps."""
    ant, _, _ = bench_envs.make_env(bench_envs.YARDSTICK, {})
    assert (int(ant.sys.opt.iterations), int(ant.sys.opt.ls_iterations)) == (1, 4)
    ant, _, _ = bench_envs.make_env(bench_envs.YARDSTICK, {}, ant_solver=(10, 10))
    assert (int(ant.sys.opt.iterations), int(ant.sys.opt.ls_iterations)) == (10, 10)
    task, _, _ = bench_envs.make_env("antmaze", {"ls_iterations": 4}, ant_solver=(7, 7))
    assert (task.mj_model.opt.iterations, task.mj_model.opt.ls_iterations) == (10, 4)


def test_the_header_names_the_ants_solver_and_bad_input_is_refused(monkeypatch, capsys):
    """The yardstick alone (``--envs ""``) at another solver says so in its header; a
    malformed solver, a solver for a yardstick left out, an unknown env or nothing to
    bench stop before anything is built or compiled."""
    calls = []

    def fake_run(names, batches, steps, repeats, overrides, ant_solver=None, on_row=None):
        calls.append((names, ant_solver))
        return [{"env": names[0], "batch": batches[0], "oom": False, "control": 1.0,
                 "physics": 5.0, "call_s": 0.5, "compile_s": 1.0}]

    monkeypatch.setattr(bench_envs, "run", fake_run)
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    monkeypatch.setattr(sys, "argv", ["bench_envs", "--envs", "", "--ant-solver", "10/10",
                                      "--batch-sizes", "8"])
    bench_envs.main()
    assert calls == [([bench_envs.YARDSTICK], (10, 10))]
    assert "overrides none, the ant's solver 10/10" in capsys.readouterr().out
    for argv, message in ((["--ant-solver", "10"], "ITERATIONS/LS_ITERATIONS"),
                          (["--ant-solver", "0/4"], "must be positive"),
                          (["--no-yardstick", "--ant-solver", "10/10"], "--no-yardstick leaves it out"),
                          (["--envs", "antmaze,antmase"], "unknown envs ['antmase']"),
                          (["--envs", "", "--no-yardstick"], "nothing to bench")):
        monkeypatch.setattr(sys, "argv", ["bench_envs", *argv])
        with pytest.raises(SystemExit):
            bench_envs.main()
        assert message in capsys.readouterr().err
    assert len(calls) == 1
