"""Sweep files: members, labels, refusals of what one program cannot batch."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from s3jax.config import TrainConfig
from s3jax.sweep import (
    Population,
    check_fits,
    estimate_bytes,
    load_sweep,
    parse_sweep,
    size_manager_buffers,
)

BASE = TrainConfig(env="pointmaze", num_envs=4, manager_period=5, worker_buffer_size=1000,
                   manager_buffer_size=100, batch_size=16, hidden=(8,), mdn_hidden=(8,),
                   total_env_steps=1000, adjacency_batch=16)


def test_members_are_the_product_of_algos_hypers_and_seeds():
    [pop] = parse_sweep({"algos": ["hrac", "s3"], "seeds": [0, 1],
                         "hyper": {"beta": [0.1, 1.0], "tau": 0.01}}, BASE)
    assert len(pop.labels) == 8
    assert pop.labels[0] == "hrac-beta0.1-s0" and pop.labels[-1] == "s3-beta1-s1"
    s3 = [h for h, lab in zip(pop.hypers, pop.labels, strict=True) if lab.startswith("s3-beta1")]
    assert all(h.beta == 1.0 and h.tau == 0.01 and h.adjacency_coef == 20.0 for h in s3)
    hrac = [h for h, lab in zip(pop.hypers, pop.labels, strict=True) if lab.startswith("hrac")]
    # the sweep's beta overrides the preset's 0 for HRAC members too: labels say so
    assert {h.beta for h in hrac} == {0.1, 1.0}


def test_algo_hyper_sets_one_algorithms_fields_over_its_preset_and_tags_its_labels():
    [pop] = parse_sweep({"algos": ["hiro", "hrac", "s3"], "seeds": [0],
                         "hyper": {"tau": 0.01, "beta": 0.2, "shaping": ["pbrs", "penalty"]},
                         "algo_hyper": {"s3": {"beta": 5.0}, "hiro": {"tau": 0.02}}}, BASE)
    by = dict(zip(pop.labels, pop.hypers, strict=True))
    assert list(by) == ["hiro-tau0.02-shapingpbrs-s0", "hiro-tau0.02-shapingpenalty-s0",
                        "hrac-shapingpbrs-s0", "hrac-shapingpenalty-s0",
                        "s3-beta5-shapingpbrs-s0", "s3-beta5-shapingpenalty-s0"]
    s3 = by["s3-beta5-shapingpenalty-s0"]
    assert (s3.beta, s3.tau, s3.shaping, s3.adjacency_coef) == (5.0, 0.01, "penalty", 20.0)
    hiro = by["hiro-tau0.02-shapingpbrs-s0"]
    assert (hiro.beta, hiro.tau, hiro.adjacency_coef) == (0.2, 0.02, 0.0)  # hyper's beta
    assert by["hrac-shapingpbrs-s0"].beta == 0.2
    [plain] = parse_sweep({"algos": ["hrac", "s3"], "seeds": [1],
                           "algo_hyper": {"s3": {"beta": 5.0}}}, BASE)
    assert plain.labels == ["hrac-s1", "s3-beta5-s1"]
    assert [h.beta for h in plain.hypers] == [0.0, 5.0]
    for bad, match in [({"hrac": {"beta": 1.0}}, "not one of the sweep's algos"),
                       ({"s3": {"betta": 1.0}}, "unknown hyperparameter"),
                       ({"s3": {"beta": [1.0, 5.0]}}, "swept"),
                       ({"s3": {"shaping": "penalty"}}, "swept"),
                       ({"s3": 5.0}, "maps an algorithm")]:
        with pytest.raises(ValueError, match=match):
            parse_sweep({"algos": ["s3"], "hyper": {"shaping": ["pbrs", "penalty"]},
                         "algo_hyper": bad}, BASE)


def test_structural_settings_cannot_vary_but_c_splits_programs():
    with pytest.raises(ValueError, match="structural setting 'num_envs'"):
        parse_sweep({"config": {"num_envs": [4, 8]}}, BASE)
    pops = parse_sweep({"config": {"manager_period": [5, 10]}}, BASE)
    assert [p.config.manager_period for p in pops] == [5, 10]
    with pytest.raises(ValueError, match="unknown hyperparameter"):
        parse_sweep({"hyper": {"betta": [1]}}, BASE)
    with pytest.raises(ValueError, match="unknown algorithm"):
        parse_sweep({"algos": ["sac"]}, BASE)
    with pytest.raises(ValueError, match="unknown sweep key"):
        parse_sweep({"seed": [1]}, BASE)


def test_manager_buffers_are_cut_to_what_a_run_stores_never_above_their_size():
    """ceil(steps / c) transitions per program, capped by the configured size."""
    pops = parse_sweep({"config": {"manager_period": [5, 10, 100],
                                   "manager_buffer_size": 150_000}}, BASE)
    sized = size_manager_buffers(pops, 5_000_001)
    assert [p.config.manager_buffer_size for p in sized] == [150_000, 150_000, 50_001]
    assert [p.config.manager_period for p in sized] == [5, 10, 100]
    assert [p.labels for p in sized] == [p.labels for p in pops]
    assert pops[2].config.manager_buffer_size == 150_000  # the inputs are left as they were
    with pytest.raises(ValueError, match=">= 1"):
        size_manager_buffers(pops, 0)


class _TinyDevice:
    device_kind = "tiny test device"

    def memory_stats(self):
        return {"bytes_limit": 1000}


def test_memory_estimate_scales_with_members_and_refuses_what_cannot_fit():
    [one] = parse_sweep({"seeds": [0]}, BASE)
    [three] = parse_sweep({"seeds": [0, 1, 2]}, BASE)
    a, b = estimate_bytes(one), estimate_bytes(three)
    assert b["state"] == 3 * a["state"] and a["state"] > 0
    big = Population(dataclasses.replace(BASE, worker_buffer_size=4000), one.hypers,
                     one.seeds, one.labels)
    assert estimate_bytes(big)["state"] > a["state"]
    with pytest.raises(MemoryError, match="GiB too much"):
        check_fits(three, device=_TinyDevice())


def test_command_line_overrides_replace_sweep_entries():
    from s3jax.sweep import apply_overrides

    spec = {"algos": ["s3"], "seeds": [0, 1, 2], "config": {"manager_period": [5, 10], "num_envs": 4}}
    out = apply_overrides(spec, ["config.manager_period=10", "seeds=[7]", "hyper.beta=[0.5, 1]"])
    assert out == {"algos": ["s3"], "seeds": [7], "hyper": {"beta": [0.5, 1]},
                   "config": {"manager_period": 10, "num_envs": 4}}
    assert apply_overrides(spec, ["algo_hyper.s3={beta: 5.0}"])["algo_hyper"] == {
        "s3": {"beta": 5.0}}
    assert spec["config"]["manager_period"] == [5, 10]  # the file's spec is not mutated
    [pop] = parse_sweep(out, BASE)
    assert pop.config.manager_period == 10 and pop.labels == ["s3-beta0.5-s7", "s3-beta1-s7"]
    for bad in ("config=3", "seeds", "hyperbeta=1", "config.=1", "algo=[s3]", "algo_hyper={}"):
        with pytest.raises(ValueError, match="override"):
            apply_overrides(spec, [bad])


def test_env_overrides_from_yaml_become_hashable_and_survive_the_config_record():
    from s3jax.checkpoint import config_from_record, config_record

    grid = [[1, 1, 1], [1, 0, 1], [1, 1, 1]]
    [pop] = parse_sweep({"config": {"env_overrides": {"grid": grid, "start": [1, 1]}}}, BASE)
    overrides = dict(pop.config.env_overrides)
    assert overrides == {"grid": ((1, 1, 1), (1, 0, 1), (1, 1, 1)), "start": (1, 1)}
    hash(pop.config)
    record = json.loads(json.dumps(config_record(pop.config, pop.hypers, pop.labels)))
    assert config_from_record(record)[0] == pop.config
    with pytest.raises(ValueError, match="mapping"):
        parse_sweep({"config": {"env_overrides": [["grid", grid]]}}, BASE)


SWEEPS = sorted((Path(__file__).parent.parent / "experiments" / "sweeps").glob("*.yaml"))


@pytest.mark.parametrize("path", SWEEPS, ids=lambda p: p.stem)
def test_every_shipped_sweep_file_loads_and_its_gpu_programs_fit_an_h100(path):
    """A typo in a sweep file would otherwise surface only on the GPU, after the wheels
    installed: each file loads for the tasks it is meant for, every population's config
    passes validation against the env's episode length, its env overrides build, and
    each GPU file's programs fit the 80 GB of the smaller card the device lends."""
    import envs_mjx

    envs = ["pointmaze"] if "pointmaze" in path.stem else ["antmaze", "antpush", "antfall"]
    for env_name in envs:
        populations = load_sweep(path, TrainConfig(env=env_name))
        assert populations and all(pop.labels for pop in populations)
        for pop in populations:
            env = envs_mjx.make(env_name, **dict(pop.config.env_overrides))
            pop.config.validate(env.episode_length)
    if path.stem.endswith("_gpu"):
        biggest = max(load_sweep(path, TrainConfig(env="antpush")),
                      key=lambda pop: len(pop.labels) * pop.config.num_envs)
        assert estimate_bytes(biggest)["total"] < 70 * 2**30


def test_a_resumed_sweep_keeps_its_saved_length_unless_steps_are_given(tmp_path, monkeypatch):
    """``experiments/sweep.py --resume`` without ``--steps`` continues to the saved run's
    length, not to TrainConfig's 5M default (run_population is stubbed: no training);
    the buffer flags reach it too."""
    from experiments import sweep as script
    from s3jax.checkpoint import config_record

    spec = tmp_path / "tiny.yaml"
    spec.write_text("algos: [s3]\nseeds: [0]\nconfig: {num_envs: 4, manager_period: 5}\n")
    monkeypatch.chdir(tmp_path)
    run_dir = tmp_path / "runs" / "tiny"
    run_dir.mkdir(parents=True)
    saved = dataclasses.replace(TrainConfig(env="pointmaze"), num_envs=4, manager_period=5,
                                total_env_steps=600)
    (run_dir / "config.json").write_text(json.dumps(config_record(saved, [], []), default=list))
    asked = []
    monkeypatch.setattr(script, "run_population",
                        lambda config, *a, **k: asked.append(
                            (config.total_env_steps, k["save_buffers"], k["final_buffers"])))
    monkeypatch.setattr(script, "check_fits", lambda pop: {"total": 0})
    argv = ["--env", "pointmaze", "--sweep", str(spec), "--name", "tiny", "--resume"]
    assert script.main(argv) == 0
    assert script.main([*argv, "--steps", "1200", "--no-final-buffers"]) == 0
    assert script.main([*argv, "--no-buffers"]) == 0
    assert asked == [(600, True, True), (1200, True, False), (600, False, True)]
