"""Checkpoints end to end through ``run_population`` (the path ``make train RESUME=`` takes).

One configuration and one 2-member population (``tests/_subprocess_run.py``) serve
every test; a persistent compilation cache in the module's temporary directory lets
each further ``run_population`` call, and the subprocesses, reuse the first compile.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import _subprocess_run as helper  # tests/ is on sys.path (pytest's default import mode)
import jax
import numpy as np
import orbax.checkpoint as ocp
import pytest

import s3jax
from s3jax.checkpoint import RunCheckpointer, read_record
from s3jax.config import stack_hypers
from s3jax.run import NonFiniteError, run_population
from s3jax.sharding import shard_population

HELPER = Path(helper.__file__)
CONFIG, HYPERS, SEEDS, LABELS = helper.CONFIG, helper.HYPERS, helper.SEEDS, helper.LABELS
STEPS = helper.STEPS_PER_EPOCH
EPOCHS = CONFIG.total_env_steps // STEPS  # 3


# ----------------------------------------------------------------------------- helpers
@pytest.fixture(scope="module", autouse=True)
def compile_cache(tmp_path_factory):
    """A persistent compilation cache for this module (and its subprocesses) only."""
    from jax.experimental.compilation_cache import compilation_cache as cc

    path = tmp_path_factory.mktemp("jax_cache")
    names = ("jax_compilation_cache_dir", "jax_persistent_cache_min_compile_time_secs",
             "jax_persistent_cache_min_entry_size_bytes")
    old = {n: getattr(jax.config, n) for n in names}
    for n, v in zip(names, (str(path), 0, 0), strict=True):
        jax.config.update(n, v)
    cc.reset_cache()
    yield path
    for n, v in old.items():
        jax.config.update(n, v)
    cc.reset_cache()


def subprocess_env(cache: Path, devices: int | None = None) -> dict:
    env = dict(os.environ, JAX_COMPILATION_CACHE_DIR=str(cache),
               JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
               JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0", JAX_PLATFORMS="cpu")
    if devices is not None:  # XLA flags are part of the cache key: only touch them here
        flags = [f for f in env.get("XLA_FLAGS", "").split()
                 if not f.startswith("--xla_force_host_platform_device_count")]
        env["XLA_FLAGS"] = " ".join([*flags, f"--xla_force_host_platform_device_count={devices}"])
    return env


def train(run_dir: Path, config=CONFIG, hypers=HYPERS, seeds=SEEDS, labels=LABELS,
          quiet=True, **kw):
    return run_population(config, hypers, seeds, labels, run_dir=run_dir, quiet=quiet,
                          tensorboard=False, **kw)


def snapshot(result) -> SimpleNamespace:
    """Host copies of a run's final state (every leaf: agent, buffers, key, counters)."""
    return SimpleNamespace(
        result=result, run_dir=result.run_dir, state=helper.flat_leaves(result.state),
        abstract=jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=x.sharding),
                              result.state),
        history=result.history,
    )


def assert_same_state(got: dict, want: dict) -> None:
    assert got.keys() == want.keys()
    assert any(".agent" in k for k in want) and any("worker_buffer" in k for k in want)
    for k in want:
        np.testing.assert_array_equal(got[k], want[k], err_msg=k)


def assert_same_metrics(got: list[dict], want: list[dict]) -> None:
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        assert g.keys() == w.keys()
        for k in w:
            if k not in helper.TIMING:
                np.testing.assert_array_equal(g[k], w[k], err_msg=k)


def csv_rows(run_dir: Path) -> list[dict]:
    with open(run_dir / "metrics.csv", newline="") as f:
        return [{k: v for k, v in row.items() if k not in helper.TIMING}
                for row in csv.DictReader(f)]


def copy_run(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


# ----------------------------------------------------------------------------- runs
@pytest.fixture(scope="module", autouse=True)
def two_device_run(compile_cache, tmp_path_factory):
    """The population on 2 forced host devices, in a subprocess started first: its
    compile overlaps the in-process one. Yields a function waiting for its results."""
    out = tmp_path_factory.mktemp("two_devices")
    log = open(out / "log.txt", "w")  # noqa: SIM115
    proc = subprocess.Popen(
        [sys.executable, str(HELPER), "run", str(out / "run"), str(out / "out.npz")],
        env=subprocess_env(compile_cache, devices=2), stdout=log, stderr=subprocess.STDOUT,
    )

    def wait():
        rc = proc.wait(timeout=600)
        log.flush()
        assert rc == 0, (out / "log.txt").read_text()[-3000:]
        return out / "run", dict(np.load(out / "out.npz"))

    yield wait
    if proc.poll() is None:
        proc.kill()
        proc.wait()
    log.close()


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    """The uninterrupted run: EPOCHS epochs, a checkpoint after each."""
    return snapshot(train(tmp_path_factory.mktemp("full") / "run"))


@pytest.fixture(scope="module")
def stopped(full, tmp_path_factory):
    """The same run stopped after its first epoch (checkpoint of epoch 0 on disk)."""
    return snapshot(train(tmp_path_factory.mktemp("stopped") / "run", max_epochs=1))


@pytest.fixture(scope="module")
def resumed(stopped, tmp_path_factory):
    """``stopped`` resumed to its end, with ``final_buffers`` off: the last save (epoch
    2) leaves the replay buffers out, the earlier ones keep them."""
    run_dir = copy_run(stopped.run_dir, tmp_path_factory.mktemp("resumed") / "run")
    return snapshot(train(run_dir, resume=True, final_buffers=False))


# ----------------------------------------------------------------------------- 1. exact resume
def test_resume_is_bit_exact(full, stopped, resumed):
    assert [int(h["env_steps"][0]) for h in full.history] == [STEPS * (e + 1) for e in range(EPOCHS)]
    assert len(stopped.history) == 1
    run_dir = resumed.run_dir
    assert [int(h["env_steps"][0]) for h in resumed.history] == [STEPS * 2, STEPS * 3]
    assert_same_state(resumed.state, full.state)
    assert_same_metrics(resumed.history, full.history[1:])
    assert_same_metrics(stopped.history, full.history[:1])
    assert csv_rows(run_dir) == csv_rows(full.run_dir)
    assert [r["epoch"] for r in csv_rows(run_dir)] == ["0", "0", "1", "1", "2", "2"]
    # Not trivially equal: the run learned between the checkpoint and the end.
    k = next(k for k in full.state if "worker" in k and "actor_params" in k)
    assert not np.array_equal(stopped.state[k], full.state[k])


def test_resume_with_buffers_never_builds_the_initial_state(full, stopped, tmp_path, monkeypatch):
    """A resume whose checkpoint holds the buffers restores into the state's shapes
    alone: the initial state (its zeroed buffers are GBs in a Table 1 run) is never
    built beside the restored one, which doubled a resumed call's peak device memory
    (8.02 GiB against the first call's 4.64, AntFall's 10 members on an H100,
    2026-12-25). A fresh run builds it once. (A resume without saved buffers builds it
    too, for its restore keeps the initial state's buffers:
    ``test_a_run_resumed_without_its_buffers_warms_up_again``.)"""
    import s3jax.run as run_module

    concrete: list[bool] = []
    make_train = run_module.make_train

    def counting_make_train(config):
        trainer = make_train(config)

        def init_population(keys, hyper):
            concrete.append(not isinstance(keys, jax.core.Tracer))
            return trainer.init_population(keys, hyper)

        return dataclasses.replace(trainer, init_population=init_population)

    monkeypatch.setattr(run_module, "make_train", counting_make_train)
    run_dir = copy_run(stopped.run_dir, tmp_path / "run")
    resumed = train(run_dir, resume=True, max_epochs=1)
    assert concrete and not any(concrete)  # traced for its shapes, never run
    assert [int(h["env_steps"][0]) for h in resumed.history] == [STEPS * 2]
    assert RunCheckpointer(run_dir).holds_buffers(1)
    concrete.clear()
    train(tmp_path / "fresh", max_epochs=1)
    assert concrete.count(True) == 1


def test_time_budget_stops_evaluates_checkpoints_and_resumes(full, tmp_path, capsys):
    """A budget too small for a second epoch: epoch 0 is evaluated and saved although
    neither falls on its schedule, summary.json says why, and resuming finishes the run.
    Half an epoch more in ``total_env_steps`` is not trained, and the run says so."""
    config = dataclasses.replace(CONFIG, eval_every=10,
                                 total_env_steps=CONFIG.total_env_steps + STEPS // 2)
    run_dir = tmp_path / "run"
    cut = train(run_dir, config=config, checkpoint_every=10, time_budget_s=1e-3, quiet=False)
    out = capsys.readouterr().out
    assert f"training {EPOCHS} epochs, {EPOCHS * STEPS:,} env steps per member" in out
    assert len(cut.history) == 1 and "eval/success_any" in cut.history[0]
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["planned_env_steps_per_member"] == EPOCHS * STEPS
    assert summary["stopped"] == "time_budget"
    assert (summary["last_epoch"], summary["env_steps_per_member"]) == (0, STEPS)
    assert set(summary["final_eval"]["eval/success_any"]) == set(LABELS)
    assert summary["checkpoint_saves"] == 1 and summary["median_save_s"] > 0
    assert summary["to_finish"]["epochs"] == EPOCHS - 1 and summary["to_finish"]["budget_s"] > 0
    assert (f"{EPOCHS - 1} epochs left; resuming them needs a time budget of about "
            f"{summary['to_finish']['budget_s']} s") in out
    ckpt = RunCheckpointer(run_dir)
    assert ckpt.latest_epoch() == 0
    ckpt.close()
    resumed = train(run_dir, config=config, checkpoint_every=10, resume=True)
    assert len(resumed.history) == EPOCHS - 1
    assert_same_state(helper.flat_leaves(resumed.state), full.state)
    summary = json.loads((run_dir / "summary.json").read_text())
    assert (summary["stopped"], summary["last_epoch"]) == ("completed", EPOCHS - 1)
    assert summary["to_finish"] is None
    # both calls are kept: a row trained over several device calls keeps its wall-clock
    calls = summary["calls"]
    assert [(c["stopped"], c["first_epoch"], c["last_epoch"]) for c in calls] == [
        ("time_budget", 0, 0), ("completed", 1, EPOCHS - 1)]
    assert calls[1]["wall_s"] == summary["wall_s"]
    assert summary["wall_s_all_calls"] == pytest.approx(sum(c["wall_s"] for c in calls))
    assert summary["wall_s_all_calls"] > summary["wall_s"]


def test_a_summary_from_before_calls_counts_as_one_call():
    """A run resumed from a summary written before ``calls`` existed keeps that call."""
    from s3jax.run import _CALL_FIELDS, _previous_calls

    old = {"date": "2026-12-14T04:40:23+00:00", "wall_s": 551.7, "first_epoch": 0,
           "last_epoch": 14, "stopped": "time_budget", "final_eval": {"x": 1}}
    (call,) = _previous_calls(old)
    assert set(call) == set(_CALL_FIELDS) and call["wall_s"] == 551.7
    assert call["checkpoint_saves"] is None  # absent then: unknown, not zero
    two = [call, {**call, "first_epoch": 15}]
    assert _previous_calls({"calls": two, "wall_s": 1.0}) == two


def test_time_budget_estimate_does_not_count_compile_as_epoch_time():
    """The regression that stopped three GPU runs after one epoch: a 100 s compile and a
    10 s epoch, 120 s into a 300 s budget, leave room for more epochs."""
    from s3jax.run import _Clock

    clock = _Clock(300.0, start=time.time() - 120.0, compile={"epoch": 100.0}, epochs=[10.0])
    assert not clock.must_stop()  # 120 + epoch 10 + evaluation ~10 + saves 10 < 300
    clock = _Clock(300.0, start=time.time() - 285.0, compile={"epoch": 100.0}, epochs=[10.0])
    assert clock.must_stop()
    # once an evaluation is timed, it replaces the epoch as its estimate
    clock = _Clock(300.0, start=time.time() - 275.0, epochs=[10.0, 11.0, 9.0], evals=[5.0],
                   saves=[2.0])
    assert not clock.must_stop()  # 275 + 10 + 5 + 4 < 300
    assert not _Clock(None, start=0.0, epochs=[1e9]).must_stop()


def test_budget_to_finish_is_the_calls_overhead_plus_the_work_left():
    """The AntPush call of 2026-12-24 that stopped one epoch short (H200): 417.6 s of
    wall, 18 epochs of 17.8 s, 5 evaluations of 5.3 s, one save of 9.8 s, so 60.9 s of
    start, restore and compile. The epoch left, its evaluation and its save, with the
    last epoch's margin of one save more: 60.9 + 17.8 + 5.3 + 2 x 9.8. (The call that
    finished it ran 88.4 s: the estimate errs on the safe side.)"""
    from s3jax.run import _Clock

    clock = _Clock(440.0, epochs=[17.8] * 18, evals=[5.3] * 5, saves=[9.8])
    assert clock.budget_to_finish(417.6, 1, 1, 1) == pytest.approx(60.9 + 17.8 + 5.3 + 19.6)
    # nothing left but the overhead and the margin; more epochs add at the medians
    assert clock.budget_to_finish(417.6, 0, 0, 0) == pytest.approx(60.9 + 9.8)
    assert (clock.budget_to_finish(417.6, 10, 3, 1) - clock.budget_to_finish(417.6, 1, 1, 1)
            == pytest.approx(9 * 17.8 + 2 * 5.3))
    # before a save or evaluation is timed, the same priors as must_stop's
    fresh = _Clock(100.0, epochs=[10.0], save_prior_s=7.0)
    assert fresh.budget_to_finish(30.0, 2, 1, 1) == pytest.approx(20.0 + 2 * 10 + 10 + 2 * 7)


def test_time_budget_counts_a_large_checkpoint_before_timing_one():
    """The 5M AntMaze calls budgeted 5 s for their first save and wrote 20.7 s (the
    first ran 7 s past its budget): a save not yet timed is now estimated from its size,
    or from the run's last call."""
    from s3jax.run import SAVE_S_PER_GIB, _Clock, save_time_prior

    twelve_gib = 12 * 2**30  # what that run's evaluated saves wrote (latest and best)
    assert save_time_prior(twelve_gib) == pytest.approx(12 * SAVE_S_PER_GIB)
    assert save_time_prior(2**20) == 5.0  # small checkpoints keep the 5 s floor
    assert save_time_prior(twelve_gib, previous_s=30.0) == 30.0  # the last call's median wins
    # 400 s in, 10 s epochs and evaluations: room for 5 s saves, not for 21 s ones
    clock = _Clock(450.0, start=time.time() - 400.0, epochs=[10.0], evals=[10.0])
    assert not clock.must_stop()
    clock.save_prior_s = save_time_prior(twelve_gib)
    assert clock.must_stop()
    clock.saves.append(2.0)  # once this call timed a save, that is the estimate
    assert not clock.must_stop()


def test_checkpoint_payload_bytes_are_what_a_save_writes(full, tmp_path):
    """The size the save estimate uses: every leaf with buffers, the rest without; what
    orbax writes is no larger (it compresses), so the estimate errs on the safe side."""
    state = full.result.state
    every = sum(x.nbytes for x in jax.tree.leaves(state))
    buffers = sum(x.nbytes for x in jax.tree.leaves((state.worker_buffer, state.manager_buffer)))
    with_buffers = RunCheckpointer(tmp_path / "a", save_buffers=True)
    without = RunCheckpointer(tmp_path / "b", save_buffers=False)
    assert with_buffers.payload_bytes(state) == every
    assert without.payload_bytes(state) == every - buffers > 0
    assert with_buffers.payload_bytes(state, best=True) == every - buffers  # never buffers
    written = {}
    for name, ckpt in (("a", with_buffers), ("b", without)):
        ckpt.save(0, state)
        ckpt.close()
        written[name] = sum(f.stat().st_size for f in
                            (tmp_path / name / "checkpoints" / "latest").rglob("*") if f.is_file())
    # each no larger than its estimate, + orbax's metadata files (not b < a: the bytes of
    # one state vary by a tenth from write to write, more than the tiny buffers add)
    assert written["a"] <= every + 2**20 and written["b"] <= every - buffers + 2**20


def test_compile_is_timed_apart_from_the_epochs(full):
    """``summary.json`` splits compile from run time: both programs are compiled before
    the first epoch, so the first epoch costs about what later ones do. ``full`` is the
    module's first run (the file's first test asks for it), so its programs were
    compiled into the module's empty cache, not loaded from it."""
    summary = json.loads((full.run_dir / "summary.json").read_text())
    compile_s = summary["compile_s"]
    assert set(compile_s) == {"epoch", "evaluation"}
    # a tiny CPU epoch is far cheaper than its compile, and the first no longer carries it
    assert summary["first_epoch_s"] < 0.5 * compile_s["epoch"]
    assert summary["first_epoch_s"] < 3 * summary["median_epoch_s"] + 1.0
    # the two compiles overlap: together they take at least the longer, at most the sum
    wall = summary["compile_wall_s"]
    assert max(compile_s.values()) <= wall + 0.01 <= sum(compile_s.values()) + 0.5
    assert summary["calls"][-1]["compile_wall_s"] == wall
    # provenance of the float32 matmul arithmetic (JAX's default allows TF32 on GPUs)
    assert summary["matmul_precision"] == str(jax.config.jax_default_matmul_precision)
    # the physics' own settings (an Ant env's matmul_precision among them) are the run's
    # config.json env_config, every field of the env's config
    import envs_mjx

    env_config = read_record(full.run_dir)["env_config"]
    assert set(env_config) == {f.name for f in dataclasses.fields(
        envs_mjx.config_of(CONFIG.env, **dict(CONFIG.env_overrides)))}
    assert summary["xla_flags"] == os.environ.get("XLA_FLAGS", "")


# ----------------------------------------------------------------------------- 2. killed in a save
def test_kill_during_save_keeps_previous_checkpoint(full, stopped, tmp_path, compile_cache):
    """SIGKILL inside orbax's commit of epoch 1: epoch 0 stays the latest, and resumes."""
    run_dir = copy_run(stopped.run_dir, tmp_path / "run")
    marker = tmp_path / "in_commit"
    with open(tmp_path / "log.txt", "w") as log:
        proc = subprocess.Popen(
            [sys.executable, str(HELPER), "hang-in-save", str(run_dir), str(marker)],
            env=subprocess_env(compile_cache), stdout=log, stderr=subprocess.STDOUT,
        )
        deadline = time.time() + 240
        while not marker.exists() and proc.poll() is None and time.time() < deadline:
            time.sleep(0.2)
        alive = proc.poll() is None
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    assert alive and marker.exists(), (tmp_path / "log.txt").read_text()[-3000:]
    assert proc.returncode == -signal.SIGKILL

    latest = run_dir / "checkpoints" / "latest"
    leftovers = list(latest.glob("1.orbax-checkpoint-tmp*"))
    assert leftovers and not (latest / "1").exists()  # epoch 1 written, never committed
    # The killed process logged epoch 1 before saving it.
    assert [r["epoch"] for r in csv_rows(run_dir)] == ["0", "0", "1", "1"]

    ckpt = RunCheckpointer(run_dir)
    assert ckpt.latest_epoch() == 0
    epoch, state = ckpt.restore(stopped.abstract)
    ckpt.close()
    assert epoch == 0
    assert_same_state(helper.flat_leaves(state), stopped.state)

    # Resume, with a longer budget (allowed: total_env_steps is not part of the program),
    # for the 2 epochs the uninterrupted run had left: the same numbers, bit for bit.
    longer = dataclasses.replace(CONFIG, total_env_steps=(EPOCHS + 1) * STEPS)
    resumed = train(run_dir, config=longer, resume=True, max_epochs=EPOCHS - 1)
    assert [int(h["env_steps"][0]) for h in resumed.history] == [STEPS * 2, STEPS * 3]
    assert_same_state(helper.flat_leaves(resumed.state), full.state)
    assert_same_metrics(resumed.history, full.history[1:])
    assert csv_rows(run_dir) == csv_rows(full.run_dir)  # epoch 1's row once, not twice
    assert read_record(run_dir)["config"]["total_env_steps"] == (EPOCHS + 1) * STEPS
    assert RunCheckpointer(run_dir).latest_epoch() == EPOCHS - 1


# ----------------------------------------------------------------------------- 3. compatibility
@pytest.mark.parametrize(
    "change, message",
    [
        ({"config": dataclasses.replace(CONFIG, num_envs=4)}, "num_envs: saved 8 vs now 4"),
        ({"config": dataclasses.replace(CONFIG, env="antmaze")},
         "env: saved 'pointmaze' vs now 'antmaze'"),
        ({"hypers": [HYPERS[0], dataclasses.replace(HYPERS[1], beta=0.5)]},
         r"hyper\[1\]\.beta: saved 0\.0 vs now 0\.5"),
        ({"seeds": [0, 2]}, r"seeds: saved \[0, 1\] vs now \[0, 2\]"),
        ({"labels": ["a", "b"]}, "members"),
        ({"save_buffers": False}, "save_buffers"),
    ],
)
def test_resume_of_another_configuration_is_refused(stopped, change, message):
    before = (stopped.run_dir / "config.json").read_bytes()
    t0 = time.time()
    with pytest.raises(ValueError, match="refusing to resume") as err:
        train(stopped.run_dir, resume=True, **change)
    assert err.match(message)
    assert time.time() - t0 < 5  # refused before anything is built or compiled
    assert (stopped.run_dir / "config.json").read_bytes() == before
    assert RunCheckpointer(stopped.run_dir).latest_epoch() == 0


def test_a_speed_setting_may_change_on_resume():
    """``update_unroll`` changes how the update scans loop, not what they compute: a run
    may resume under another value, and records from before the field resume too."""
    from s3jax.checkpoint import check_compatible, config_record

    saved = config_record(CONFIG, HYPERS, ["a", "b"])
    check_compatible(saved, config_record(dataclasses.replace(CONFIG, update_unroll=8),
                                          HYPERS, ["a", "b"]))
    del saved["config"]["update_unroll"]  # a run recorded before the field existed
    check_compatible(saved, config_record(CONFIG, HYPERS, ["a", "b"]))
    # fields added since (at their defaults) do not block an older run's resume
    del saved["config"]["mdn_target"]
    for h in saved["hypers"]:
        del h["shaping"]
    check_compatible(saved, config_record(CONFIG, HYPERS, ["a", "b"]))
    with pytest.raises(ValueError, match="mdn_target: saved 'goal' vs now 'state'"):
        check_compatible(saved, config_record(dataclasses.replace(CONFIG, mdn_target="state"),
                                              HYPERS, ["a", "b"]))
    with pytest.raises(ValueError, match=r"hyper\[0\]\.shaping: saved 'pbrs' vs now 'penalty'"):
        check_compatible(saved, config_record(
            CONFIG, [dataclasses.replace(HYPERS[0], shaping="penalty"), HYPERS[1]], ["a", "b"]))
    with pytest.raises(ValueError, match="num_envs"):
        check_compatible(saved, config_record(dataclasses.replace(CONFIG, num_envs=4),
                                              HYPERS, ["a", "b"]))


def test_the_env_config_a_run_trained_with_is_kept_and_checked(stopped, tmp_path):
    """config.json keeps the env's whole config, defaults included (``env_config``): a
    run saved under a default that has changed since (here the point's speed, as the
    physics' matmul precision changed on 2026-12-17) is refused before anything is
    built, and ``s3jax.load`` rebuilds the env the run trained with."""
    import envs_mjx

    run_dir = copy_run(stopped.run_dir, tmp_path / "run")
    record = json.loads((run_dir / "config.json").read_text())
    now = envs_mjx.config_of(CONFIG.env, **dict(CONFIG.env_overrides))
    assert record["env_config"] == json.loads(json.dumps(dataclasses.asdict(now)))
    record["env_config"]["speed"] = now.speed / 2
    (run_dir / "config.json").write_text(json.dumps(record))
    assert s3jax.load(run_dir, member=1).trainer.env.config.speed == now.speed / 2
    t0 = time.time()
    with pytest.raises(ValueError, match=rf"env_config.speed: saved {now.speed / 2} vs now {now.speed}"):
        train(run_dir, resume=True)
    assert time.time() - t0 < 5


def test_a_record_from_before_a_physics_field_compares_and_rebuilds_as_it_ran():
    """A field added to the Ant envs' config since a run was recorded reads, for that
    run, as the physics it ran (``ENV_FIELDS_SINCE``): a record without ``margins`` ran
    margin 0.01 on every geom, one without ``capsule_frames`` MJX's own frames, so it is
    refused under today's defaults, resumes under the old values, and rebuilds its env
    with them. A record of 2026-12-22 has margins and not capsule_frames. PointMaze has
    neither field."""
    import envs_mjx
    from s3jax.checkpoint import recorded_env_config, recorded_env_overrides, setting_diffs
    from s3jax.config import TrainConfig

    config = json.loads(json.dumps(dataclasses.asdict(TrainConfig(env="antfall")), default=list))
    now = json.loads(json.dumps(dataclasses.asdict(envs_mjx.config_of("antfall")), default=list))
    new = ("margins", "capsule_frames")
    before = {"config": config, "env_config": {k: v for k, v in now.items() if k not in new}}
    assert {k: recorded_env_config(before)[k] for k in new} == {"margins": "every_geom",
                                                                 "capsule_frames": "mjx"}
    assert dict(recorded_env_overrides(before))["margins"] == "every_geom"
    assert dict(recorded_env_overrides(before))["capsule_frames"] == "mjx"
    assert setting_diffs(before, {"config": config, "env_config": now}) == [
        "env_config.capsule_frames: saved 'mjx' vs now 'c'",
        "env_config.margins: saved 'every_geom' vs now 'floor'"]
    assert setting_diffs(before, {"config": config, "env_config": {
        **now, "margins": "every_geom", "capsule_frames": "mjx"}}) == []
    between = {"config": config, "env_config": {k: v for k, v in now.items() if k != "capsule_frames"}}
    assert recorded_env_config(between)["margins"] == "floor"
    assert setting_diffs(between, {"config": config, "env_config": now}) == [
        "env_config.capsule_frames: saved 'mjx' vs now 'c'"]
    point = json.loads(json.dumps(dataclasses.asdict(TrainConfig(env="pointmaze")), default=list))
    assert not set(new) & set(recorded_env_config({"config": point, "env_config": {}}))


# ----------------------------------------------------------------------------- 4. NaN / inf
def test_divergence_stops_with_nonfinite_error(stopped, tmp_path):
    """adjacency_lr 1e30 blows the embedding up when it is first trained (end of epoch 1)."""
    run_dir = tmp_path / "run"
    hypers = [HYPERS[0], dataclasses.replace(HYPERS[1], adjacency_lr=1e30)]
    with pytest.raises(NonFiniteError, match=r"non-finite value in '([^']+)' at epoch 1") as err:
        train(run_dir, hypers=hypers)
    name = err.value.args[0].split("'")[1]
    assert name.startswith("adjacency/") or name == "parameters", name
    assert f"(members {LABELS[1]}" in err.value.args[0]
    record = json.loads((run_dir / "nonfinite.json").read_text())
    assert record["epoch"] == 1 and name in record["nonfinite"]
    assert all(members == [LABELS[1]] for members in record["nonfinite"].values()), record
    assert all(isinstance(v[LABELS[0]], float) for v in record["metrics"].values())
    assert set(record["metrics"]) >= {"env_steps", "worker/critic_loss", "adjacency/loss"}
    summary = json.loads((run_dir / "summary.json").read_text())
    assert (summary["stopped"], summary["last_epoch"], summary["epochs_run"]) == ("nonfinite", 0, 2)
    assert summary["calls"][-1]["stopped"] == "nonfinite"
    ckpt = RunCheckpointer(run_dir)
    assert ckpt.latest_epoch() == 0
    epoch, state = ckpt.restore(stopped.abstract)
    ckpt.close()
    assert epoch == 0
    assert all(np.all(np.isfinite(x)) for x in jax.tree.leaves(state.agent)
               if np.issubdtype(x.dtype, np.floating))
    loaded = s3jax.load(run_dir, member=1)
    assert loaded.epoch == 0
    leaves = jax.tree.leaves(loaded.state.agent)
    assert all(np.all(np.isfinite(x)) for x in leaves if np.issubdtype(x.dtype, np.floating))
    assert [r["epoch"] for r in csv_rows(run_dir)] == ["0", "0"]


# ----------------------------------------------------------------------------- 5. s3jax.load
def test_load_selects_members_by_index_and_label(full):
    env = full.result.trainer.env
    by_index = s3jax.load(full.run_dir, member=1)
    by_label = s3jax.load(full.run_dir, member="hrac-s1")
    first = s3jax.load(full.run_dir, member="s3-s0")
    assert (by_index.label, by_index.epoch, by_index.hyper) == ("hrac-s1", EPOCHS - 1, HYPERS[1])
    assert first.label == "s3-s0" and first.hyper == HYPERS[0]
    obs = jax.random.normal(jax.random.PRNGKey(3), (5, env.observation_size))
    goal = jax.random.normal(jax.random.PRNGKey(4), (5, env.goal_dims))
    outputs = {}
    for name, run in (("index", by_index), ("label", by_label), ("first", first)):
        subgoal = run.manager(obs, goal)
        action = run.worker(obs, subgoal)
        mix = run.mdn(obs, subgoal)
        assert subgoal.shape == (5, env.goal_dims)
        assert action.shape == (5, env.action_size)
        assert np.all(np.abs(np.asarray(action)) <= env.action_limit)
        assert mix.means.shape == (5, CONFIG.mdn_components, env.goal_dims)
        outputs[name] = [np.asarray(x) for x in (subgoal, action, *mix)]
    for a, b in zip(outputs["index"], outputs["label"], strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(outputs["index"][1], outputs["first"][1])
    # The loaded member is the saved one: its parameters equal the run's final state.
    for k, v in helper.flat_leaves(by_index.state.agent).items():
        np.testing.assert_array_equal(v, full.state[".agent" + k][1], err_msg=k)


def test_load_of_an_epoch_not_kept_names_the_kept_ones(full):
    with pytest.raises(FileNotFoundError, match=r"no checkpoint of epoch 7 .*kept epochs: 0, 1, 2"):
        s3jax.load(full.run_dir, epoch=7)


def test_best_checkpoints_hold_no_buffers_and_load_alike(full):
    """The best manager keeps everything but the replay buffers (it is read to act and
    plot, never to resume, and buffers are GBs): its epoch loads the same member as the
    latest checkpoint of that epoch, a concrete template keeps its own buffers, and
    asking a best checkpoint for buffers is refused."""
    ckpt = RunCheckpointer(full.run_dir)
    epoch = ckpt.best.best_step()
    assert epoch in ckpt.latest.all_steps()
    saved = {name: ocp.PyTreeCheckpointer().metadata(
        full.run_dir / "checkpoints" / name / str(epoch) / "default").item_metadata.tree
        for name in ("best", "latest")}
    assert saved["best"]["worker_buffer"] is None
    assert saved["latest"]["worker_buffer"] is not None
    restored_epoch, abstract = ckpt.restore(full.abstract, best=True)
    assert restored_epoch == epoch
    assert abstract.worker_buffer is None and abstract.manager_buffer is None
    _, concrete = ckpt.restore(full.result.state, best=True)
    assert concrete.worker_buffer is full.result.state.worker_buffer
    with pytest.raises(ValueError, match="best checkpoints never do"):
        ckpt.restore(full.abstract, best=True, buffers=True)
    ckpt.close()
    best = s3jax.load(full.run_dir, member=1, best=True)
    latest = s3jax.load(full.run_dir, member=1, epoch=epoch)
    assert best.epoch == latest.epoch == epoch
    got, want = helper.flat_leaves(best.state), helper.flat_leaves(latest.state)
    assert got.keys() == want.keys() and any("actor_params" in k for k in want)
    for k in want:
        np.testing.assert_array_equal(got[k], want[k], err_msg=k)


def test_resuming_a_complete_run_trains_nothing_and_keeps_its_record(full, tmp_path, capsys):
    run_dir = copy_run(full.run_dir, tmp_path / "run")
    files = ("summary.json", "metrics.csv", "config.json")
    before = {name: (run_dir / name).read_bytes() for name in files}
    result = train(run_dir, resume=True, quiet=False)
    assert result.history == []
    assert result.trainer.epoch_population._cache_size() == 0  # nothing compiled
    assert "is complete: 3 of 3 epochs" in capsys.readouterr().out
    assert {name: (run_dir / name).read_bytes() for name in files} == before
    for k, v in helper.flat_leaves(result.state.agent).items():
        np.testing.assert_array_equal(v, full.state[".agent" + k], err_msg=k)


def saved_arrays(step_dir: Path) -> set[tuple[str, ...]]:
    """The key paths of the arrays one checkpoint holds, from orbax's metadata. (Not its
    bytes on disk: those of the same state vary by a tenth from one write to the next.)"""
    tree = ocp.PyTreeCheckpointer().metadata(step_dir / "default").item_metadata.tree
    return {tuple(str(getattr(k, "key", k)) for k in path)
            for path, _ in jax.tree_util.tree_flatten_with_path(tree)[0]}


def test_a_finished_runs_final_save_may_leave_its_buffers_out(full, resumed, capsys,
                                                             monkeypatch):
    """The run trains as before (``test_resume_is_bit_exact``); only its final checkpoint
    lacks the buffers, which a restore asked for names; resuming it at its length
    restores the rest and trains nothing."""
    run = resumed
    ckpt = RunCheckpointer(run.run_dir)
    kept = sorted(ckpt.latest.all_steps())
    assert kept == [0, 1, 2]
    reads = []
    read = ocp.PyTreeCheckpointer.metadata
    monkeypatch.setattr(ocp.PyTreeCheckpointer, "metadata",
                        lambda self, path: reads.append(path) or read(self, path))
    assert [ckpt.holds_buffers(e) for e in kept] == [True, True, False]
    assert len(reads) == 3
    assert [ckpt.holds_buffers(e) for e in kept] == [True, True, False]
    assert len(reads) == 3  # each checkpoint's metadata read once (a resume asks twice)
    monkeypatch.undo()
    reference = RunCheckpointer(full.run_dir)
    assert [reference.holds_buffers(e) for e in kept] == [True] * 3
    reference.close()
    latest = run.run_dir / "checkpoints" / "latest"
    saved = {e: saved_arrays(latest / str(e)) for e in (1, 2)}
    buffers = {p for p in saved[1] if p[0] in ("worker_buffer", "manager_buffer")}
    assert buffers and saved[2] == saved[1] - buffers  # the buffers' arrays, nothing else
    with pytest.raises(ValueError, match="epoch 2 holds no replay buffers"):
        ckpt.restore(full.abstract, buffers=True)
    _, restored = ckpt.restore(full.abstract)
    assert restored.worker_buffer is None and restored.manager_buffer is None
    _, with_buffers = ckpt.restore(full.abstract, epoch=1)  # an earlier save keeps them
    assert with_buffers.worker_buffer is not None
    ckpt.close()
    again = train(run.run_dir, resume=True, quiet=False)
    assert again.history == [] and "is complete: 3 of 3 epochs" in capsys.readouterr().out
    for k, v in helper.flat_leaves(again.state.agent).items():
        np.testing.assert_array_equal(v, full.state[".agent" + k], err_msg=k)


@pytest.mark.slow  # 30-50 s: the extended run's epoch is its own program (it refills)
def test_extending_a_run_saved_without_final_buffers_refills_them(full, resumed, tmp_path, capsys):
    """One epoch more from a final checkpoint without buffers: the run says so, refills
    them (no update samples a buffer below its warm-up size, as in a fresh run's first
    epoch) and its summary's call records it."""
    run_dir = copy_run(resumed.run_dir, tmp_path / "run")
    config = dataclasses.replace(CONFIG, total_env_steps=CONFIG.total_env_steps + STEPS)
    extended = train(run_dir, config=config, resume=True, quiet=False)
    assert "epoch 2's checkpoint holds no replay buffers" in capsys.readouterr().out
    fresh_share = np.asarray(full.history[0]["learning"])
    assert np.all(fresh_share < 1)
    np.testing.assert_array_equal(extended.history[0]["learning"], fresh_share)
    calls = json.loads((run_dir / "summary.json").read_text())["calls"]
    assert [c["refilled_buffers"] for c in calls] == [False, False, True]


@pytest.mark.slow  # 30-50 s: the resumed run's epoch is its own program
def test_a_run_resumed_without_its_buffers_warms_up_again(full, tmp_path):
    """Without buffers in the checkpoint a resumed run refills them: no update samples a
    buffer below its warm-up size, as epoch 0 of a fresh run does not."""
    run_dir = tmp_path / "run"
    first = train(run_dir, max_epochs=1, save_buffers=False)
    resumed = train(run_dir, resume=True, max_epochs=1, save_buffers=False)
    fresh_share = np.asarray(first.history[0]["learning"])
    assert np.all(fresh_share < 1) and np.all(fresh_share > 0)
    np.testing.assert_array_equal(resumed.history[0]["learning"], fresh_share)
    np.testing.assert_array_equal(full.history[1]["learning"], 1.0)  # with its buffers


def test_repeated_member_labels_are_refused(tmp_path):
    with pytest.raises(ValueError, match="labels must be unique"):
        train(tmp_path / "run", hypers=HYPERS[:1] * 2, seeds=[0, 0], labels=["s3-s0"] * 2)


@pytest.mark.parametrize("member", [2, -1, "s3-s9", 1.5, True])
def test_load_rejects_a_bad_member(full, member):
    with pytest.raises(ValueError, match=r"not in this run; members .*0: s3-s0, 1: hrac-s1"):
        s3jax.load(full.run_dir, member=member)


# ----------------------------------------------------------------------------- 6. sharding
def test_two_device_population_matches_one_device(full, two_device_run):
    """The 2 members sharded over 2 (forced host) devices give the 1-device numbers.

    The 1-device reference is ``full``: the same population through the same
    ``run_population`` in this (1-device) process.
    """
    assert jax.device_count() == 1
    run_dir, two = two_device_run()
    assert two["fact/device_count"] == 2
    # Every leaf of the trained state is NamedSharding(mesh, P("member")), one member a device.
    assert two["fact/state_leaves_sharded"] == two["fact/state_leaves"] == len(full.state)
    for fact in ("two_sharded", "three_on_one_device", "extra_epoch_sharded",
                 "extra_epoch_finite", "restored_sharded", "restored_equal"):
        assert two[f"fact/{fact}"], fact
    assert two["fact/not_donated"] == 0  # the jitted epoch consumed the sharded state
    # Integers (RNG keys, counters, buffer indices) match exactly: each member got its own
    # key stream and data. Floats match to float32 roundoff, not bitwise: the 2-device
    # program is compiled separately (one member per device instead of a batch of two),
    # so matmuls round differently (~1e-7 relative in epoch 0); the closed learning loop
    # (actions -> states -> buffers -> updates) then amplifies that to ~2e-4 relative
    # by epoch 2. A member mix-up or a wrong key would differ at O(1).
    pairs = {f"metric/{e}/{k}": v for e, h in enumerate(full.history) for k, v in h.items()
             if k not in helper.TIMING}
    pairs.update({"state" + k: v for k, v in full.state.items()})
    worst = {}
    for k, want in pairs.items():
        got = two[k]
        if not np.issubdtype(want.dtype, np.floating):
            np.testing.assert_array_equal(got, want, err_msg=k)
            continue
        scale = np.maximum(np.abs(want), np.max(np.abs(want), initial=0) * 1e-3 + 1e-30)
        worst[k] = float(np.max(np.abs(got.astype(np.float64) - want) / scale, initial=0))
    first = {k: w for k, w in worst.items() if k.startswith("metric/0/")}
    print(f"relative difference: epoch 0 metrics {max(first.values()):.2g}, "
          f"all {max(worst.values()):.2g}; bitwise equal {sum(w == 0 for w in worst.values())}"
          f" of {len(worst)} float arrays")
    assert max(first.values()) <= 1e-6, sorted(first.items(), key=lambda kv: -kv[1])[:5]
    assert max(worst.values()) <= 1e-3, sorted(worst.items(), key=lambda kv: -kv[1])[:5]
    # On 1 device the donated epoch consumes its input too (state restored from disk).
    ckpt = RunCheckpointer(full.run_dir)
    _, state = ckpt.restore(full.abstract)
    ckpt.close()
    after, metrics = full.result.trainer.epoch_population(
        state, shard_population(stack_hypers(HYPERS)), EPOCHS)
    assert [jax.tree_util.keystr(p) for p, x in jax.tree_util.tree_leaves_with_path(state)
            if not x.is_deleted()] == []
    assert np.all(np.asarray(metrics["health/params_finite"]) == 1)
    # A checkpoint written from 2 devices loads on this 1-device process.
    loaded = s3jax.load(run_dir, member=1)
    for k, v in helper.flat_leaves(loaded.state.agent).items():
        np.testing.assert_array_equal(v, two["state.agent" + k][1], err_msg=k)
