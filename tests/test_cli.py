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


# ----------------------------------------------------------------------------- --resume
@pytest.fixture
def saved_run(tmp_path):
    """A run directory's record (no training needed: ``--resume`` reads it first)."""
    import dataclasses
    import json

    from s3jax.checkpoint import config_record
    from s3jax.config import TrainConfig, algorithm_hyper

    config = TrainConfig(env="pointmaze", num_envs=4, total_env_steps=600, manager_period=5)
    record = config_record(config, [algorithm_hyper("hrac")] * 2, ["hrac-s3", "hrac-s4"])
    record.update(seeds=[3, 4], save_buffers=False)
    (tmp_path / "config.json").write_text(json.dumps(record, default=list))
    return tmp_path, dataclasses.replace(config, algo="s3")


def _resume(argv):
    import tyro

    from s3jax.cli import TrainArgs, build, resume_settings

    args = tyro.cli(TrainArgs, args=argv)
    return resume_settings(args, build(args)[0])


def test_resume_continues_the_saved_run_with_only_resumable_changes(saved_run, capsys):
    run_dir, _ = saved_run
    config, hypers, seeds, labels, save_buffers = _resume(["--resume", str(run_dir)])
    assert (config.env, config.num_envs, config.total_env_steps) == ("pointmaze", 4, 600)
    assert (seeds, labels, save_buffers) == ([3, 4], ["hrac-s3", "hrac-s4"], False)
    assert hypers[0].beta == 0.0 and hypers[0].adjacency_coef == 20.0
    config, *_ = _resume(["--resume", str(run_dir), "--steps", "1200",
                          "--config.eval-every", "3", "--env", "antmaze"])
    assert (config.total_env_steps, config.eval_every, config.env) == (1200, 3, "pointmaze")
    assert "--env antmaze ignored" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["--config.num-envs", "32"], "config.num_envs: saved 4 vs now 32"),
    (["--hyper.beta", "9"], r"hyper.beta: saved \[0.0\] vs now 9.0"),
    (["--env-override", "ls_iterations=4"], "config.env_overrides"),
])
def test_resume_refuses_flags_that_change_the_saved_run(saved_run, argv, message, capsys):
    run_dir, _ = saved_run
    with pytest.raises(ValueError, match="refusing to resume") as err:
        _resume(["--resume", str(run_dir), *argv])
    assert err.match(message)
    assert main(["--resume", str(run_dir), *argv]) == 2  # the CLI reports it, before compiling
    assert "refusing to resume" in capsys.readouterr().err


def test_env_overrides_from_the_command_line():
    import tyro

    from s3jax.cli import TrainArgs, build

    args = tyro.cli(TrainArgs, args=["--env", "antpush", "--env-override", "ls_iterations=4",
                                     "integrator=rk4"])
    assert build(args)[0].env_overrides == (("integrator", "rk4"), ("ls_iterations", 4))
    with pytest.raises(ValueError, match="KEY=VALUE"):
        build(tyro.cli(TrainArgs, args=["--env-override", "ls_iterations"]))
