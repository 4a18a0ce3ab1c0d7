"""Suite-wide: XLA's CPU backend compiles without its expensive LLVM optimisations, and
the heaviest test modules are scheduled first (MODULE_SECONDS, below).

Most of this suite's time is XLA compiling small programs that then run for a second or
two, so a cheaper compile buys more than faster code would; the few programs that run
for thousands of steps ask for the optimisations back (``OPTIMISED``). The flags change
how XLA:CPU optimises machine code, not which operations a program runs. They are set
before JAX starts its backend and are inherited by the subprocesses some tests launch,
so runs a test compares (a resumed run and its uninterrupted twin, a cached program and
its first compile) are built the same way. Measured on the 2-core development CPU,
2026-12-16: the whole suite 7:45 against 8:33-8:51 without (13 min of CPU time against
16). An ``XLA_FLAGS`` already in the environment is kept, after these.
"""

from __future__ import annotations

import os

_FLAGS = "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true"

if _FLAGS not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{_FLAGS} {os.environ.get('XLA_FLAGS', '')}".strip()

# XLA's default optimisations, for the few programs a test runs for thousands of steps
# (``jax.jit(f, compiler_options=OPTIMISED)`` overrides the flags above for that program
# alone). An MJX AntPush step on 4 envs: 55 ms unoptimised against 7 ms, for 26 s of
# compile against 20 s (2-core development CPU, 2026-12-17).
OPTIMISED = {"xla_backend_optimization_level": 3, "xla_llvm_disable_expensive_passes": False}


# Seconds each module took in the suite (2-core development CPU, 2026-12-19, `make test`
# with `--durations=0`; test_profile_updates.py's long test is `slow` since, and
# test_train_ant.py's training tests are from 2026-12-20, after which it took 56 s). Their
# order is what matters: `make test` runs modules whole on 2 workers (`--dist loadfile`,
# `--no-loadscope-reorder`), heaviest first, so no long module starts last while the
# other worker idles (xdist's own order, by number of tests, put the one-test Ant
# training module last); modules not listed follow in file order.
MODULE_SECONDS = {
    "test_train.py": 230, "test_checkpoint.py": 193, "test_envs.py": 183,
    "test_train_ant.py": 50, "test_figures.py": 119, "test_gpu_rows.py": 64,
    "test_td3.py": 61, "test_coarse_dynamics.py": 53, "test_sweep.py": 50,
}


def pytest_collection_modifyitems(session, config, items):
    """Order the collected tests by module, heaviest module first (MODULE_SECONDS)."""
    weight = {name: -seconds for name, seconds in MODULE_SECONDS.items()}
    items.sort(key=lambda item: weight.get(item.path.name, 0))  # stable: file order within
