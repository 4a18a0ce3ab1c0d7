"""``experiments/bench_checkpoint.py``: noise-filled buffers and one row per operation."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from experiments import bench_checkpoint as bench
from s3jax.config import TrainConfig, algorithm_hyper, stack_hypers
from s3jax.train import make_train

ALGOS = Path(__file__).resolve().parents[1] / "experiments" / "sweeps" / "algos.yaml"
SMALL = TrainConfig(env="pointmaze", num_envs=4, worker_buffer_size=512,
                    manager_buffer_size=256, learning_starts=64, batch_size=16,
                    adjacency_batch=16, hidden=(16, 16), mdn_hidden=(16,))


def test_noisy_buffers_fill_every_float_buffer_leaf_and_nothing_else():
    trainer = make_train(SMALL)
    state = trainer.init_population(jnp.stack([jax.random.PRNGKey(0)] * 2),
                                    stack_hypers([algorithm_hyper("s3")] * 2))
    noisy = bench.noisy_buffers(state, jax.random.PRNGKey(1))
    floats = [x for x in jax.tree.leaves((noisy.worker_buffer, noisy.manager_buffer))
              if jnp.issubdtype(x.dtype, jnp.floating)]
    assert floats and all(np.unique(np.asarray(x)).size > x.size // 2 for x in floats)
    for a, b in zip(jax.tree.leaves(state.agent), jax.tree.leaves(noisy.agent), strict=True):
        np.testing.assert_array_equal(a, b)


def test_bench_checkpoint_prints_every_operation_and_cleans_up(tmp_path):
    out, where = tmp_path / "t.md", tmp_path / "ckpt"
    text = bench.main(["--env", "pointmaze", "--sweep", str(ALGOS), "--set", "seeds=[0]",
                       "--set", "config.num_envs=4", "--set", "config.worker_buffer_size=512",
                       "--set", "config.manager_buffer_size=256",
                       "--set", "config.learning_starts=64", "--dir", str(where),
                       "--out", str(out)])
    assert out.read_text() == text
    rows = [r.split("|") for r in text.splitlines() if r.startswith("| ") and r[2].isalpha()]
    names = [r[1].strip() for r in rows[1:]]
    assert len(names) == 4 and names[0].startswith("evaluated save: latest with buffers")
    assert all(float(r[3]) >= 0 for r in rows[1:])
    assert list(where.iterdir()) == []  # each trial's checkpoints removed
