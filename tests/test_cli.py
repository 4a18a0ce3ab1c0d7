"""The command line rejects bad input with a clear message before compiling anything."""

from __future__ import annotations

import time

import pytest

from s3jax.cli import main


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--algo", "ppo"], "unknown algorithm"),
        (["--env", "antmaz"], "unknown env"),
        (["--env", "pointmaze", "--config.num-envs", "-4"], "num_envs must be >= 1"),
        (["--env", "pointmaze", "--config.manager-period", "0"], "manager_period"),
        (["--env", "pointmaze", "--config.batch-size", "999999"], "larger than"),
        (["--env", "pointmaze", "--hyper.dispersion", "entropy"], "unknown dispersion"),
        (["--env", "pointmaze", "--hyper.manager-discount", "1.5"], "manager_discount"),
        (["--resume", "runs/does-not-exist"], "not a run directory"),
    ],
)
def test_bad_values_fail_fast_with_a_message(argv, message, capsys):
    t0 = time.time()
    assert main(argv) == 2
    assert message in capsys.readouterr().err
    assert time.time() - t0 < 10  # nothing was compiled


def test_unknown_field_is_refused_by_the_parser():
    with pytest.raises(SystemExit) as e:
        main(["--config.num-envz", "4"])
    assert e.value.code == 2
