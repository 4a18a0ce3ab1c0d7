"""Helper for tests/test_checkpoint.py, run as a subprocess (``sys.executable``).

Holds the ONE configuration and population those tests use, so the test process and
its subprocesses build the same compiled program (they share a persistent
compilation cache through ``JAX_COMPILATION_CACHE_DIR``).

Modes::

    python tests/_subprocess_run.py run RUN_DIR OUT.npz
        train the population through ``run_population`` on however many devices
        ``XLA_FLAGS`` gives; write metrics, final parameters and sharding facts to OUT.
    python tests/_subprocess_run.py hang-in-save RUN_DIR MARKER
        resume RUN_DIR for one epoch, but stop inside orbax's commit (the data of the
        new step written to its ``*.orbax-checkpoint-tmp-*`` directory, not yet renamed)
        after touching MARKER, waiting there to be SIGKILLed.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from test_train import TINY  # noqa: E402  (tests/ is this script's directory)

from s3jax.config import algorithm_hyper  # noqa: E402

# The shared tiny config, for 3 epochs of 50 steps x 8 envs; learning starts in epoch 0,
# the adjacency embedding is retrained at the end of epoch 1 (800 states).
CONFIG = dataclasses.replace(TINY, total_env_steps=3 * 50 * 8, num_eval_episodes=4)
STEPS_PER_EPOCH = 50 * 8
HYPERS = [algorithm_hyper("s3"), algorithm_hyper("hrac")]
SEEDS = [0, 1]
LABELS = ["s3-s0", "hrac-s1"]
# Wall-clock columns, the only ones that may differ between equal runs.
TIMING = ("steps_per_s", "time/epoch_s", "time/eval_s")


def flat_leaves(tree) -> dict[str, np.ndarray]:
    import jax

    return {
        jax.tree_util.keystr(path): np.asarray(leaf)
        for path, leaf in jax.tree_util.tree_leaves_with_path(tree)
    }


def _run(run_dir: Path, out: Path) -> None:
    import jax
    from jax.sharding import NamedSharding, PartitionSpec

    from s3jax.config import stack_hypers
    from s3jax.run import run_population
    from s3jax.sharding import population_mesh, shard_population

    n = jax.device_count()
    result = run_population(CONFIG, HYPERS, SEEDS, LABELS, run_dir=run_dir, quiet=True,
                            tensorboard=False)
    mesh = population_mesh()
    want = NamedSharding(mesh, PartitionSpec("member"))

    def sharded(x) -> bool:
        return (x.sharding.is_equivalent_to(want, x.ndim) and len(x.sharding.device_set) == n
                and all(s.data.shape[0] == x.shape[0] // n for s in x.addressable_shards))

    leaves = jax.tree.leaves(result.state)
    facts = {
        "device_count": n,
        "state_leaves": len(leaves),
        "state_leaves_sharded": sum(sharded(x) for x in leaves),
    }
    # Resumed when complete, the run restores its final checkpoint (buffers included)
    # into the abstract, sharded state and trains nothing: placed as trained, equal.
    restored = run_population(CONFIG, HYPERS, SEEDS, LABELS, run_dir=run_dir, quiet=True,
                              tensorboard=False, resume=True)
    restored_leaves = jax.tree.leaves(restored.state)
    facts["restored_sharded"] = (not restored.history
                                 and all(sharded(x) for x in restored_leaves))
    facts["restored_equal"] = all(
        np.array_equal(np.asarray(a), np.asarray(b))
        for a, b in zip(restored_leaves, leaves, strict=True))
    # shard_population on its own: divisible -> NamedSharding over "member"; not -> one device.
    two = shard_population(np.zeros((2, 3), np.float32))
    three = shard_population(np.zeros((3, 3), np.float32))
    facts["two_sharded"] = sharded(two)
    facts["three_on_one_device"] = len(three.sharding.device_set) == 1
    arrays = {f"fact/{k}": np.asarray(v) for k, v in facts.items()}
    for e, h in enumerate(result.history):
        arrays.update({f"metric/{e}/{k}": v for k, v in h.items() if k not in TIMING})
    arrays.update({f"state{k}": v for k, v in flat_leaves(result.state).items()})
    # One more epoch straight through the jitted, donated epoch on the sharded state.
    hyper = shard_population(stack_hypers(HYPERS))
    before = result.state
    after, metrics = result.trainer.epoch_population(before, hyper, result.trainer.num_epochs)
    extra = {
        "not_donated": sum(not x.is_deleted() for x in jax.tree.leaves(before)),
        "extra_epoch_sharded": all(sharded(x) for x in jax.tree.leaves(after)),
        "extra_epoch_finite": bool(np.all(np.asarray(metrics["health/params_finite"]) == 1)),
    }
    arrays.update({f"fact/{k}": np.asarray(v) for k, v in extra.items()})
    np.savez(out, **arrays)


def _hang_in_save(run_dir: Path, marker: Path) -> None:
    from orbax.checkpoint._src.path import async_path

    from s3jax.run import run_population

    rename = async_path.rename

    async def hang(src, dst, *args, **kwargs):
        if ".orbax-checkpoint-tmp" not in str(src):
            return await rename(src, dst, *args, **kwargs)
        marker.write_text(f"in orbax commit of {src}")
        while True:
            time.sleep(1)

    async_path.rename = hang  # orbax's atomic commit: rename tmp dir -> step dir
    run_population(CONFIG, HYPERS, SEEDS, LABELS, run_dir=run_dir, resume=True, max_epochs=1,
                   quiet=True, tensorboard=False)
    raise SystemExit("the save returned: it should have hung")


if __name__ == "__main__":
    mode, run_dir, path = sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3])
    {"run": _run, "hang-in-save": _hang_in_save}[mode](run_dir, path)
