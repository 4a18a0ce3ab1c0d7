"""metrics.csv keeps every metric, also ones first logged at a later epoch."""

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
