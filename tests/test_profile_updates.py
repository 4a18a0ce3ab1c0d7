"""``experiments/profile_updates.py``: the trace arithmetic, and a CPU run of every part."""

from __future__ import annotations

from pathlib import Path

import pytest

from experiments import profile_updates as prof

ALGOS = Path(__file__).resolve().parents[1] / "experiments" / "sweeps" / "algos.yaml"


def test_busy_time_is_the_union_of_overlapping_kernels():
    events = [{"ts": 0.0, "dur": 10.0}, {"ts": 5.0, "dur": 10.0},  # overlap: 0-15
              {"ts": 12.0, "dur": 1.0},                              # inside it
              {"ts": 20.0, "dur": 5.0}]                              # a gap of 5, then 5
    assert prof.busy_us(events) == pytest.approx(20.0)
    assert prof.busy_us([]) == 0.0


def test_kernel_families_drop_only_numeric_suffixes():
    assert prof.kernel_family("loop_add_fusion.12") == "loop_add_fusion"
    assert prof.kernel_family("input_reduce_fusion_3.1") == "input_reduce_fusion"
    assert prof.kernel_family("sm90_xmma_gemm_f32f32_tf32f32") == "sm90_xmma_gemm_f32f32_tf32f32"


@pytest.mark.slow  # 40-90 s on a 2-core CPU (one part alone costs 33 s: the trainer's build)
def test_every_part_is_timed_at_every_unroll_and_traced(tmp_path):
    out = tmp_path / "p.md"
    text = prof.main(["--env", "pointmaze", "--sweep", str(ALGOS), "--set", "seeds=[0]",
                      "--set", "config.num_envs=4", "--set", "config.hidden=[16, 16]",
                      "--variants", "update_unroll=1;update_unroll=2,correction_samples=4",
                      "--periods", "2", "--repeats", "1", "--trace",
                      "--top", "3", "--out", str(out)])
    assert out.read_text() == text
    rows = [r.split("|")[1:3] for r in text.splitlines()
            if r.startswith("| ") and r.split("|")[3].strip().isdigit()]
    variants = ("update_unroll=1", "update_unroll=2, correction_samples=4")
    assert [(p.strip(), v.strip()) for p, v in rows] == [
        (p, v) for v in variants for p in ("worker", "manager", "mdn")]
    for part in ("worker", "manager", "mdn"):
        for v in variants:
            assert f"**{part}**, {v}: one traced call" in text
    assert text.count("device events per gradient step") == 6
    assert text.count("| kernel | count per step |") == 3  # kernels listed for the first


def test_bad_arguments_are_refused_before_anything_is_built():
    with pytest.raises(SystemExit):
        prof.main(["--sweep", str(ALGOS), "--parts", "critic"])
    with pytest.raises(SystemExit):
        prof.main(["--sweep", str(ALGOS), "--variants", "update_unroll=0"])
    with pytest.raises(SystemExit):
        prof.main(["--sweep", str(ALGOS), "--variants", "unrol=4"])
