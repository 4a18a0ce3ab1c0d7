"""``experiments/bench_envs.py``: what its ``--out`` file keeps when a probe calls it once
per setting (2026-12-24: written afresh each call, the file kept only the last row)."""

from __future__ import annotations

import sys

from experiments import bench_envs


def test_out_collects_each_calls_table_with_its_settings(tmp_path, monkeypatch):
    """Two calls with one ``--out`` leave both tables, each under a header naming its
    overrides and XLA_FLAGS; the timing itself is stubbed (``run``), not what is tested."""
    def fake_run(names, batches, steps, repeats, overrides):
        rate = 100.0 * (1 + len(overrides))
        return [{"env": names[0], "batch": batches[0], "oom": False, "control": rate,
                 "physics": 5 * rate, "call_s": 0.5, "compile_s": 1.0}]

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
    assert lines.index(headers[0]) < lines.index(rows[0]) < lines.index(headers[1]) < lines.index(rows[1])


def test_the_yardstick_runs_first_so_a_cut_run_has_printed_it(monkeypatch):
    """The probes give a bench a timeout; Brax's ant goes first so that its row, the
    ratio's denominator, is printed even when the tasks after it are cut off."""
    seen = []

    def fake_run(names, batches, steps, repeats, overrides):
        seen.append(names)
        return [{"env": name, "batch": batches[0], "oom": False, "control": 1.0,
                 "physics": 5.0, "call_s": 0.5, "compile_s": 1.0} for name in names]

    monkeypatch.setattr(bench_envs, "run", fake_run)
    monkeypatch.setattr(sys, "argv", ["bench_envs", "--envs", "antmaze,antfall", "--batch-sizes", "8"])
    bench_envs.main()
    monkeypatch.setattr(sys, "argv", ["bench_envs", "--envs", "antfall", "--no-yardstick"])
    bench_envs.main()
    assert seen == [[bench_envs.YARDSTICK, "antmaze", "antfall"], ["antfall"]]
