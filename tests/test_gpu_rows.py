"""``experiments/gpu_rows.sh``, the one command behind each GPU row of docs/results.md,
run on the CPU at PointMaze size: it names runs ``TASK-NAME[-cC]``, sets c from
``TASK@C``, and packs each run into one tarball the device can return (at most 8 files
of 16 MiB): the log, metrics and records, no checkpoints or TensorBoard, and only the
last two evaluation records; ``RESUME=auto`` in a second call continues the run that has
a checkpoint, its epoch program loaded from the persistent compilation cache the first
call filled, and starts afresh one that has none; ``RESUME=1`` resumes every run."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tarfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

SWEEP = """
algos: [s3]
seeds: [0]
config:
  num_envs: 8
  manager_period: 5
  hidden: [32, 32]
  batch_size: 32
  worker_buffer_size: 4096
  manager_buffer_size: 1024
  learning_starts: 100
  mdn_hidden: [16]
  mdn_components: 2
  cvar_samples: 8
  adjacency_every: 800
  adjacency_train_steps: 5
  adjacency_batch: 16
  worker_updates_per_step: 0.05
  manager_updates_per_step: 0.25
  mdn_updates_per_step: 0.25
  num_eval_episodes: 8
  eval_every: 1
"""


@pytest.fixture(scope="module")
def first_call(tmp_path_factory):
    """One device call of a PointMaze run at c = 10 (``TASK@C``) in concurrent mode, 3
    epochs: the folder it ran in, its environment, its output folder and its stdout.
    (One run, not two side by side: each is a compile on CI's two cores; how jobs are
    named, split and resumed is checked without training by test_gpu_rows_flags.)"""
    tmp_path = tmp_path_factory.mktemp("gpu_rows")
    sweep = tmp_path / "tiny.yaml"
    sweep.write_text(SWEEP)
    (tmp_path / "experiments").symlink_to(REPO / "experiments")  # runs/ lands in tmp_path
    out = tmp_path / "out"
    out.mkdir()
    env = {**os.environ, "OUT": str(out), "WHEELS": "none", "PY": sys.executable,
           "SWEEP": str(sweep), "NAME": "t", "EXTRA": "--steps 1200",  # 3 epochs of 400
           "BUFFERS": "1",  # as the GPU rows run: a resume keeps its buffers and its program
           "FINAL_BUFFERS": "1",  # the slow test extends the finished run, buffers and all
           "MANAGER_STEPS": "1200",  # the manager buffer: the run's 120 transitions, not 1,024
           "PYTHONPATH": str(REPO), "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run(
        ["bash", str(REPO / "experiments" / "gpu_rows.sh"), "pointmaze@10", "400", "concurrent"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return tmp_path, env, out, proc.stdout


def test_gpu_rows_packs_each_run_for_the_trip_back(first_call):
    tmp_path, _, out, stdout = first_call
    returned = sorted(p.name for p in out.iterdir() if p.name != "smi.log")
    assert returned == ["pointmaze-t-c10.tgz"], stdout[-3000:]

    run = "pointmaze-t-c10"
    with tarfile.open(out / f"{run}.tgz") as tar:
        names = set(tar.getnames())
        record = json.load(tar.extractfile(f"{run}/config.json"))
        log = tar.extractfile(f"{run}/train.log").read().decode()
    assert {f"{run}/{f}" for f in ("train.log", "metrics.csv", "summary.json")} <= names
    assert not any("/checkpoints" in n or "/tb" in n for n in names), sorted(names)
    evals = sorted(n for n in names if n.startswith(f"{run}/eval/"))
    on_disk = sorted((tmp_path / "runs" / run / "eval").glob("epoch_*.npz"))
    assert len(on_disk) == 3
    assert evals == [f"{run}/eval/{p.name}" for p in on_disk[-2:]]
    assert record["config"]["manager_period"] == 10  # from TASK@C
    assert record["config"]["manager_buffer_size"] == 120  # from MANAGER_STEPS
    assert "1,200/1,200 steps" in log
    assert "epochs left" not in stdout  # a finished run needs no budget to finish
    assert (tmp_path / "runs" / run / "checkpoints").is_dir()  # saved, just not packed

    cached = sorted(p.name for p in (tmp_path / ".jax_cache").glob("jit_population_epoch-*"))
    assert len(cached) == 1  # the epoch program, in the persistent cache


@pytest.mark.slow
def test_gpu_rows_resume_auto_continues_a_saved_run_and_restarts_an_unsaved_one(first_call):
    """RESUME=auto, as a second call on a warm device: the run with a checkpoint continues
    to more steps, its epoch program from the persistent cache; a directory without one
    (a call that died before saving) is moved aside and its run starts afresh. (Slow: a
    second training call; test_gpu_rows_flags checks the flags it passes.)"""
    tmp_path, env, out, _ = first_call
    cached = sorted(p.name for p in (tmp_path / ".jax_cache").glob("jit_population_epoch-*"))
    for f in out.iterdir():
        f.unlink()
    unsaved = tmp_path / "runs" / "pointmaze-t"  # what a call that died before saving leaves
    unsaved.mkdir()
    shutil.copy(tmp_path / "runs" / "pointmaze-t-c10" / "config.json", unsaved)
    env.update(RESUME="auto", EXTRA="--steps 2000")
    proc = subprocess.run(
        ["bash", str(REPO / "experiments" / "gpu_rows.sh"), "pointmaze pointmaze@10", "400"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "pointmaze-t-c10: resuming from its checkpoint" in proc.stdout
    assert "pointmaze-t: no checkpoint; moved its directory to" in proc.stdout
    assert len(list((tmp_path / "runs").glob("pointmaze-t.unsaved-*/config.json"))) == 1
    with tarfile.open(out / "pointmaze-t-c10.tgz") as tar:
        log = tar.extractfile("pointmaze-t-c10/train.log").read().decode()
        summary = json.load(tar.extractfile("pointmaze-t-c10/summary.json"))
    assert "1,200/1,200 steps" in log and "2,000/2,000 steps" in log  # both calls' logs
    assert summary["env_steps_per_member"] == 2000 and summary["first_epoch"] == 3
    with tarfile.open(out / "pointmaze-t.tgz") as tar:
        summary = json.load(tar.extractfile("pointmaze-t/summary.json"))
    assert (summary["first_epoch"], summary["env_steps_per_member"]) == (0, 2000)
    # the resumed run's program came from the cache; only the fresh c = 5 run compiled one
    now = sorted(p.name for p in (tmp_path / ".jax_cache").glob("jit_population_epoch-*"))
    assert set(cached) < set(now) and len(now) == 2


def test_gpu_rows_flags(tmp_path):
    """What each job and RESUME value passes to sweep.py (PY=echo prints the command
    instead): ``TASK@C`` names the run ``TASK-NAME-cC`` and sets c, "sequential" splits
    the budget between the jobs and "concurrent" gives each the whole of it."""
    out = tmp_path / "out"
    out.mkdir()
    (tmp_path / "runs" / "task-t" / "checkpoints" / "latest" / "3").mkdir(parents=True)

    def call(resume: str, mode: str = "sequential", manager_steps: str = "",
             **more: str) -> dict[str, list[str]]:
        env = {**os.environ, "OUT": str(out), "WHEELS": "none", "PY": "echo", "NAME": "t",
               "RESUME": resume, "MANAGER_STEPS": manager_steps, **more}
        proc = subprocess.run(["bash", str(REPO / "experiments" / "gpu_rows.sh"),
                               "task other@10", "100", mode], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=60)
        # nothing trained, so no summary: the script says so and fails
        assert proc.returncode == 1 and "other-t-c10: no summary.json" in proc.stdout
        return {  # a run with a directory keeps its log there, appended
            "task-t": (tmp_path / "runs" / "task-t" / "train.log").read_text()
            .splitlines()[-1].split(),
            "other-t-c10": (out / "other-t-c10.log").read_text().split()}

    commands = {resume: call(resume) for resume in ("", "1", "auto")}
    assert "--resume" not in commands[""]["task-t"] + commands[""]["other-t-c10"]
    assert "--resume" in commands["1"]["task-t"] and "--resume" in commands["1"]["other-t-c10"]
    # auto: only the run with a checkpoint resumes
    assert "--resume" in commands["auto"]["task-t"]
    assert "--resume" not in commands["auto"]["other-t-c10"]
    assert commands["auto"]["task-t"][:4] == ["experiments/sweep.py", "--env", "task", "--sweep"]

    def value(command: list[str], flag: str) -> str:
        return command[command.index(flag) + 1]

    task, other = commands[""]["task-t"], commands[""]["other-t-c10"]
    assert (value(task, "--env"), value(task, "--name")) == ("task", "task-t")
    assert (value(other, "--env"), value(other, "--name")) == ("other", "other-t-c10")
    assert value(other, "--set") == "config.manager_period=10" and "--set" not in task
    assert value(task, "--time-budget-s") == value(other, "--time-budget-s") == "50"
    concurrent = call("", "concurrent")
    assert [value(c, "--time-budget-s") for c in concurrent.values()] == ["100", "100"]
    # MANAGER_STEPS reaches every job's sweep.py, which sizes the buffers
    assert "--manager-buffer-steps" not in task + other
    sized = call("", manager_steps="5000000")
    assert value(sized["task-t"], "--manager-buffer-steps") == "5000000"
    assert value(sized["other-t-c10"], "--manager-buffer-steps") == "5000000"
    # a finished run's final checkpoint leaves its buffers out unless FINAL_BUFFERS=1
    assert "--no-final-buffers" in task and "--no-final-buffers" in other
    kept = call("", FINAL_BUFFERS="1")
    assert not any("--no-final-buffers" in c for c in kept.values())


def run_probe(tmp_path: Path, fake_python: str, script: str = "gpu_physics_probe.sh",
              **env: str) -> dict[str, list[str]]:
    """Run a probe script of ``experiments/`` at CPU size with a fake python (the bash
    lines ``fake_python``) and no XLA_FLAGS but those in ``env``: the lines each
    labelled block printed, the column notes left out."""
    fake = tmp_path / "fakepy"
    fake.write_text("#!/usr/bin/env bash\n" + fake_python)
    fake.chmod(0o755)
    base = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    base.update(OUT=str(tmp_path), WHEELS="none", PY=str(fake), BATCH="8", ACTOR_STEPS="4", **env)
    proc = subprocess.run(["bash", str(REPO / "experiments" / script)],
                          cwd=REPO, env=base, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    blocks = {}
    for chunk in proc.stdout.split("== ")[1:]:
        label, *rows = chunk.strip().splitlines()
        blocks[label] = [r for r in rows if not r.startswith("(columns")]
    return blocks


def test_device_setup_puts_the_repository_on_the_path_without_wheels(tmp_path):
    """Under ``WHEELS=none`` (a later call on a warm machine, the wheels installed by the
    first) the device's python must still import s3jax from the repository, which the
    device image does not install, and the packages from SITE where an earlier call put
    them; a caller's own PYTHONPATH stays behind both."""
    site = tmp_path / "site"

    def pythonpath(**env) -> list[str]:
        env = {k: v for k, v in {**os.environ, "WHEELS": "none", "PY": "false",
                                 "SITE": str(site), **env}.items() if v is not None}
        proc = subprocess.run(["bash", "-c", 'source experiments/device_setup.sh && echo "$PYTHONPATH"'],
                              cwd=REPO, env=env, capture_output=True, text=True, timeout=60)
        assert proc.returncode == 0, proc.stderr
        return proc.stdout.strip().split(":")

    assert pythonpath(PYTHONPATH=None) == [str(REPO)]  # no wheels installed on this machine yet
    site.mkdir()
    assert pythonpath(PYTHONPATH=None) == [str(site), str(REPO)]
    assert pythonpath(PYTHONPATH="/elsewhere") == [str(site), str(REPO), "/elsewhere"]


def test_gpu_physics_probe_runs_each_variant_with_its_settings(tmp_path):
    """``experiments/gpu_physics_probe.sh``, the next device call's measurement: every
    physics variant reaches bench_envs.py with its overrides (and the command-buffer
    variant with its XLA flag, after any flags already set), every worker variant reaches
    bench_actor_turn.py with its members, batch and matmul precision. A fake python
    echoes each command as the table row the script keeps."""
    blocks = {label: " ".join(rows) for label, rows in run_probe(
        tmp_path,
        'echo "| antfall | XLA_FLAGS=$XLA_FLAGS | P=${JAX_DEFAULT_MATMUL_PRECISION:-} | $* |"\n'
        'echo "| static True (no cond) | $* | P=${JAX_DEFAULT_MATMUL_PRECISION:-} | XLA_FLAGS=$XLA_FLAGS |"\n',
        XLA_FLAGS="--mine").items()}
    physics = {k: v for k, v in blocks.items() if k.startswith("physics")}
    assert len(physics) == 6 and all("--batch-sizes 8" in v for v in physics.values())
    assert "--override" not in physics["physics, euler 10/10 (default)"]
    assert "--override ls_iterations=4" in physics["physics, euler 10/4"]
    assert "--override integrator=rk4 --override ls_iterations=4" in physics["physics, rk4 10/4"]
    assert "iterations=4 --override ls_iterations=8" in physics["physics, rk4 4/8"]
    loops = physics["physics, euler 10/10, device-side while loops"]
    assert "XLA_FLAGS=--mine --xla_gpu_enable_command_buffer=+WHILE,+CONDITIONAL" in loops
    assert all("XLA_FLAGS=--mine" in v for v in physics.values())
    worker = {k: v for k, v in blocks.items() if k.startswith("worker")}
    assert len(worker) == 5 and all("--steps 4" in v for v in worker.values())
    assert "--members 1 --batch 640" in worker["worker steps, 1 member x 640"]
    assert "--members 15 --batch 128" in worker["worker steps, 15 members x 128"]
    assert "P=bfloat16" in worker["worker steps, 15 x 640, bfloat16 matmuls"]
    assert "command_buffer" in worker["worker steps, 15 x 640, device-side while loops"]


def test_gpu_physics_probe_hands_xla_a_flag_string_it_can_parse(tmp_path):
    """With no XLA_FLAGS of the caller's, each variant gets either no flags or flags that
    start with "--": XLA aborts on any other string, reading it as a file name (a
    leading space cost five of the probe's six physics rows on 2026-12-17). A variant
    that prints no table row reports its last line instead of nothing."""
    blocks = run_probe(
        tmp_path,
        'case "$XLA_FLAGS" in ""|--*) ;; *) echo "F parse_flags: could not open \\"$XLA_FLAGS\\""; exit 1;; esac\n'
        'case "$*" in *rk4*4*8*) echo "the last line"; exit 1;; esac\n'
        'echo "| antfall | XLA_FLAGS=$XLA_FLAGS |"; echo "| static True (no cond) | ok |"\n')
    assert len(blocks) == 11
    failed = {k for k, v in blocks.items() if v and v[0].startswith("failed")}
    assert failed == {"physics, rk4 4/8"}, blocks
    assert blocks["physics, rk4 4/8"] == ["failed: the last line"]
    assert blocks["physics, euler 10/10 (default)"][0] == "| antfall | XLA_FLAGS= |"
    assert blocks["physics, euler 10/10, device-side while loops"][0] == (
        "| antfall | XLA_FLAGS=--xla_gpu_enable_command_buffer=+WHILE,+CONDITIONAL |")
    assert all(v for v in blocks.values())


def test_gpu_triton_probe_pairs_rows_with_and_without_triton_gemms(tmp_path):
    """``experiments/gpu_triton_probe.sh``: each physics row reaches bench_envs.py with
    its integrator and line search, the Triton rows with the flag after the caller's own
    XLA flags, the others with the caller's alone, and every row's whole output lands in
    ``$OUT/probe.log``. A fake python echoes each command as the table row it keeps."""
    fake = 'echo "| antfall | XLA_FLAGS=[$XLA_FLAGS] | $* |"; echo "noise"\n'
    blocks = {label: " ".join(rows) for label, rows in run_probe(
        tmp_path, fake, "gpu_triton_probe.sh", XLA_FLAGS="--mine").items()}
    triton = "--mine --xla_gpu_triton_gemm_any=True"
    assert sorted(blocks) == sorted([
        "euler 10/4, XLA_FLAGS=--mine", f"euler 10/4, XLA_FLAGS={triton}",
        "rk4 10/10, XLA_FLAGS=--mine", f"rk4 10/4, XLA_FLAGS={triton}",
        f"euler 10/10, XLA_FLAGS={triton}"])
    assert all("--batch-sizes 8" in v and "noise" not in v for v in blocks.values())
    assert "[--mine] " in blocks["euler 10/4, XLA_FLAGS=--mine"]
    assert blocks["euler 10/4, XLA_FLAGS=--mine"].endswith("--override ls_iterations=4 |")
    assert f"[{triton}]" in blocks[f"euler 10/4, XLA_FLAGS={triton}"]
    assert blocks["rk4 10/10, XLA_FLAGS=--mine"].endswith("--override integrator=rk4 |")
    assert "--override integrator=rk4 --override ls_iterations=4" in blocks[f"rk4 10/4, XLA_FLAGS={triton}"]
    assert "--override" not in blocks[f"euler 10/10, XLA_FLAGS={triton}"]
    log = (tmp_path / "probe.log").read_text().splitlines()
    assert len(log) == 10 and log.count("noise") == 5
    bare = run_probe(tmp_path, fake, "gpu_triton_probe.sh")  # no flags of the caller's
    assert " ".join(bare["euler 10/4"]).startswith("| antfall | XLA_FLAGS=[] |")
    assert "XLA_FLAGS=[--xla_gpu_triton_gemm_any=True]" in " ".join(
        bare["euler 10/4, XLA_FLAGS=--xla_gpu_triton_gemm_any=True"])


def test_gpu_precision_probe_runs_each_check_with_its_settings(tmp_path):
    """``experiments/gpu_precision_probe.sh``, the TF32 question's device call: each task's
    behaviour check runs the four precision variants through MJX at the probe's size, and
    each cost row reaches bench_envs.py with its integrator, line search and precision.
    A fake python echoes each command as the table row the script keeps."""
    blocks = {label: " ".join(rows) for label, rows in run_probe(
        tmp_path, 'echo "| antfall | $* |"\n', "gpu_precision_probe.sh", ROLLOUTS="2", STEPS="3").items()}
    assert sorted(blocks) == sorted([
        "behaviour, antfall", "behaviour, antpush", "physics, euler 10/4, default precision",
        "physics, euler 10/4, highest", "physics, rk4 10/4, default precision", "physics, rk4 10/4, highest"])
    from experiments.envs_physics_check import VARIANTS

    for task in ("antfall", "antpush"):
        row = blocks[f"behaviour, {task}"]
        assert f"--backend mjx --env {task} --steps 3 --batch 2" in row
        variants = row.split("--variants ")[1].rstrip(" |").split(";")
        assert len(variants) == 4 and set(variants) <= set(VARIANTS)
        assert variants[0] == "euler, iterations 10 ls 10"
    assert "--override ls_iterations=4 --override matmul_precision=default" in (
        blocks["physics, rk4 10/4, default precision"])
    assert "--override integrator=rk4 --override ls_iterations=4 --override matmul_precision=highest" in (
        blocks["physics, rk4 10/4, highest"])
    assert all("--batch-sizes 8" in v for k, v in blocks.items() if k.startswith("physics"))


def test_gpu_profile_updates_times_every_variant_then_triton_gemms(tmp_path):
    """``experiments/gpu_profile_updates.sh``: profile_updates.py on the AntPush row's
    population, every default variant traced, then the worker and manager steps again
    under XLA's Triton GEMMs. A fake python echoes each command as a table row."""
    blocks = {label: " ".join(rows) for label, rows in run_probe(
        tmp_path, 'echo "| $* | XLA_FLAGS=${XLA_FLAGS:-} |"\n', "gpu_profile_updates.sh").items()}
    assert sorted(blocks) == ["XLA_FLAGS=--xla_gpu_triton_gemm_any=True", "updates, each variant"]
    first = blocks["updates, each variant"]
    assert "--env antpush --sweep experiments/sweeps/table1_fast_blocks_ls4_gpu.yaml" in first
    assert "--variants update_unroll=1;update_unroll=4;update_unroll=16 --trace" in first
    assert f"--out {tmp_path}/profile_updates.md | XLA_FLAGS= |" in first
    triton = blocks["XLA_FLAGS=--xla_gpu_triton_gemm_any=True"]
    assert "--parts worker,manager" in triton and "XLA_FLAGS=--xla_gpu_triton_gemm_any=True" in triton


def test_gpu_planning_probe_reaches_each_bench_with_its_settings(tmp_path):
    """``experiments/gpu_planning_probe.sh``, the call for what planning lacks: the two
    AntFall epochs reach bench_train.py with their members and physics, the checkpoint
    step bench_checkpoint.py with its seeds, the three physics rows bench_envs.py at
    the 5 x 256 envs of one algorithm's members with their overrides (RK4's with the
    longer timeout its compile needs), and the yardstick bench_envs.py twice at its own
    batch: Brax's ant beside the tasks, then the ant alone at the tasks' solver; the
    benches' other lines are left out. A fake python echoes each command as a line each
    step's filter keeps."""
    fake = 'echo "| antfall | $* |"; echo "antfall $* physics steps/s"; echo "noise"\n'
    blocks = {label: " ".join(rows) for label, rows in run_probe(
        tmp_path, fake, "gpu_planning_probe.sh").items()}
    physics = "4. AntFall physics, 1280 envs, "
    brax = "5. yardstick, 8192 envs, the ant's own solver beside the tasks (at most 200 s)"
    alone = "5. yardstick, 8192 envs, the ant alone at solver 10/10 (at most 100 s)"
    assert sorted(blocks) == sorted([
        "1. AntFall epoch, 15 members, line search 4",
        "2. checkpoint writes and reads, AntMaze, seeds [0,1,2,3,4] of each algorithm",
        "3. AntFall epoch, 5 members, RK4, line search 4",
        physics + "integrator=rk4 (at most 160 s)", physics + "substeps=20 (at most 80 s)",
        physics + "euler as the envs step (at most 80 s)", brax, alone])
    assert not any("noise" in v for v in blocks.values())
    epoch = blocks["1. AntFall epoch, 15 members, line search 4"]
    assert "bench_train.py --envs antfall --num-envs 256 --worker-utd 0.1" in epoch
    assert "--members 15 --set env_overrides={ls_iterations: 4}" in epoch
    rk4_epoch = blocks["3. AntFall epoch, 5 members, RK4, line search 4"]
    assert "--members 5 --set env_overrides={integrator: rk4, ls_iterations: 4}" in rk4_epoch
    assert "bench_checkpoint.py --env antmaze" in blocks[
        "2. checkpoint writes and reads, AntMaze, seeds [0,1,2,3,4] of each algorithm"]
    rows = {k[len(physics):k.index(" (at most")]: v for k, v in blocks.items() if k.startswith(physics)}
    for overrides, row in rows.items():
        assert row.startswith("| antfall | experiments/bench_envs.py --envs antfall --batch-sizes 1280 ")
        assert "--no-yardstick" in row and row.endswith(f"--out {tmp_path}/physics_1280.md |")
        assert row.count("--override") == (overrides != "euler as the envs step")
    assert "--override integrator=rk4 " in rows["integrator=rk4"]
    assert "--override substeps=20 " in rows["substeps=20"]
    assert "bench_envs.py --batch-sizes 8192 --steps 20" in blocks[brax]
    assert "--no-yardstick" not in blocks[brax] and "--envs" not in blocks[brax]
    assert "bench_envs.py --batch-sizes 8192 --envs  --ant-solver 10/10 --steps 20" in blocks[alone]
    assert all(f"--out {tmp_path}/yardstick.md |" in b for b in (blocks[brax], blocks[alone]))


def test_gpu_planning_probe_runs_the_rows_asked_for_and_refuses_a_typo(tmp_path):
    """PHYSICS_ROWS and ANT_SOLVERS pick step 4's rows and step 5's passes (the next
    call: RK4 with its same-call baseline, the ant at two solvers); a value that is
    neither a row nor a solver stops the probe before anything runs."""
    fake = 'echo "| antfall | $* |"; echo "antfall $* physics steps/s"\n'
    blocks = run_probe(tmp_path, fake, "gpu_planning_probe.sh", T1="1", T2="1", T3="1",
                       PHYSICS_ROWS="integrator=rk4 euler", ANT_SOLVERS="4/8")
    assert [k for k in blocks if k.startswith(("4.", "5."))] == [
        "4. AntFall physics, 1280 envs, integrator=rk4 (at most 160 s)",
        "4. AntFall physics, 1280 envs, euler as the envs step (at most 80 s)",
        "5. yardstick, 8192 envs, the ant alone at solver 4/8 (at most 100 s)"]
    assert "--ant-solver 4/8 " in " ".join(blocks["5. yardstick, 8192 envs, the ant alone at solver 4/8 (at most 100 s)"])
    for name, value in (("PHYSICS_ROWS", "rk4"), ("ANT_SOLVERS", "10")):
        proc = subprocess.run(["bash", str(REPO / "experiments" / "gpu_planning_probe.sh")],
                              cwd=REPO, env={**os.environ, "OUT": str(tmp_path), "WHEELS": "none",
                                             "PY": "false", name: value},
                              capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2 and f"{name}: '{value}'" in proc.stderr
        assert proc.stdout == ""
