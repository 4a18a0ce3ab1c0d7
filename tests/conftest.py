"""Suite-wide: XLA's CPU backend compiles without its expensive LLVM optimisations.

Most of this suite's time is XLA compiling small programs that then run for a second
or two, so a cheaper compile buys more than faster code would. The flags change how
XLA:CPU optimises machine code, not which operations a program runs. They are set
before JAX starts its backend and are inherited by the subprocesses some tests launch,
so runs a test compares (a resumed run and its uninterrupted twin, a cached program and its
first compile) are built the same way. Measured on the 2-core development CPU,
2026-12-16: the whole suite 7:45 against 8:33-8:51 without (13 min of CPU time
against 16). An ``XLA_FLAGS`` already in the environment is kept, after these.
"""

from __future__ import annotations

import os

_FLAGS = "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true"

if _FLAGS not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{_FLAGS} {os.environ.get('XLA_FLAGS', '')}".strip()
