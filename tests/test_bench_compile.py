"""``experiments/bench_compile.py``: both modes trace and compile every program afresh."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import pytest

from experiments import bench_compile as bench

ALGOS = Path(__file__).resolve().parents[1] / "experiments" / "sweeps" / "algos.yaml"


def test_each_mode_retraces_and_times_every_program():
    traces = []

    def epoch(x):
        traces.append("epoch")
        return jnp.tanh(x @ x).sum()

    def evaluation(x):
        traces.append("evaluation")
        return jnp.sin(x).mean()

    x = jnp.ones((32, 32))
    progs = {"epoch": (jax.jit(epoch), (x,)), "evaluation": (jax.jit(evaluation), (x,))}
    seq = bench.sequential_s(progs)
    assert sorted(traces) == ["epoch", "evaluation"]
    assert seq["wall"] == pytest.approx(seq["epoch"] + seq["evaluation"])
    par = bench.overlapped_s(progs)
    assert sorted(traces) == ["epoch", "epoch", "evaluation", "evaluation"]  # no cache hit
    assert max(par["epoch"], par["evaluation"]) <= par["wall"] + 0.01
    assert par["wall"] <= par["epoch"] + par["evaluation"] + 0.5


@pytest.mark.slow
def test_bench_compile_prints_a_row_per_mode_and_trial(tmp_path):
    out = tmp_path / "t.md"
    text = bench.main(["--env", "pointmaze", "--sweep", str(ALGOS),
                       "--set", "seeds=[0]", "--set", "config.num_envs=4",
                       "--set", "config.num_eval_episodes=4", "--out", str(out)])
    assert out.read_text() == text
    assert jax.config.jax_enable_compilation_cache  # restored for the tests after it
    rows = [r for r in text.splitlines() if r.startswith("| ") and r[2].isalpha()][1:]
    assert [r.split("|")[1].strip() for r in rows] == ["one after the other", "overlapped"]
    for r in rows:
        epoch, evaluation, wall = (float(c) for c in r.split("|")[3:6])
        assert 0 < max(epoch, evaluation) <= wall + 0.01
