"""The run loop's bookkeeping: metrics.csv keeps every metric, also ones first logged at a
later epoch, rewritten atomically; evaluation keys follow the seed."""

from __future__ import annotations

import csv

import numpy as np

from s3jax.logger import RunLogger


def test_columns_first_seen_later_are_kept(tmp_path):
    log = RunLogger(tmp_path, ["a-s0", "b-s1"], total_steps=200, tensorboard=False, quiet=True)
    log.log(0, {"env_steps": np.array([100, 100]), "loss": np.array([1.0, 2.0])}, 10.0)
    log.log(1, {"env_steps": np.array([200, 200]), "loss": np.array([0.5, 1.5]),
                "eval/success_any": np.array([0.25, 0.75])}, 10.0)
    log.close()
    with open(tmp_path / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["label"] for r in rows] == ["a-s0", "b-s1", "a-s0", "b-s1"]
    assert [r["eval/success_any"] for r in rows] == ["", "", "0.25", "0.75"]
    assert [float(r["loss"]) for r in rows] == [1.0, 2.0, 0.5, 1.5]


def test_evaluation_keys_follow_the_seed_not_the_member_position():
    from s3jax.run import evaluation_keys

    alone, among = evaluation_keys([3], 5), evaluation_keys([1, 3], 5)
    np.testing.assert_array_equal(alone[0], among[1])
    assert not np.array_equal(among[0], among[1])
    assert not np.array_equal(evaluation_keys([3], 6)[0], alone[0])  # a new draw each epoch


def test_a_rewrite_goes_through_a_temporary_file(tmp_path, monkeypatch):
    from pathlib import Path

    from s3jax.logger import replace_text

    path = tmp_path / "metrics.csv"
    path.write_text("old\n")
    written = []
    real = Path.write_text
    monkeypatch.setattr(Path, "write_text",
                        lambda self, text, *a, **k: (written.append(self.name),
                                                     real(self, text, *a, **k))[1])
    replace_text(path, "new\n")
    assert written == [".metrics.csv.tmp"]  # never the log itself
    assert path.read_text() == "new\n" and sorted(p.name for p in tmp_path.iterdir()) == [
        "metrics.csv"]
