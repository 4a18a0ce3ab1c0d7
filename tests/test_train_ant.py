"""Smoke: HIRO, HRAC and S3 on the MJX Ant tasks, as one compiled program.

CI evaluates a 3-member population on AntMaze: the hierarchy's rollout through MJX
with the Ant-only records (the torso's up axis, the contact count). Training epochs on
each Ant task are ``slow``: the epoch program's compile alone is about a minute of
CI's two cores (2-core CPU, 2026-12-20: compile ~57 s, epoch 8.5 s, evaluation's
compile ~33 s), and the PointMaze tests cover the same updates (``make test-slow``
runs all of it)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from s3jax.config import TrainConfig, algorithm_hyper, stack_hypers
from s3jax.train import make_train

TINY_ANT = dict(
    total_env_steps=2 * 500 * 1, num_envs=1, hidden=(16, 16), batch_size=16,
    worker_buffer_size=2048, manager_buffer_size=256, learning_starts=200, mdn_hidden=(8,),
    mdn_components=2, cvar_samples=4, adjacency_every=1000, adjacency_train_steps=2,
    adjacency_batch=8, worker_updates_per_step=0.01, manager_updates_per_step=0.5,
    mdn_updates_per_step=0.5, num_eval_episodes=1,
)


def _population(env: str):
    trainer = make_train(TrainConfig(env=env, **TINY_ANT))
    hypers = stack_hypers([algorithm_hyper(a) for a in ("hiro", "hrac", "s3")])
    state = trainer.init_population(jnp.stack([jax.random.PRNGKey(i) for i in range(3)]), hypers)
    return trainer, hypers, state


def _check_evaluation(trainer, hypers, state) -> None:
    """Evaluation reports how many ants end on their back, from the per-step record,
    and whether a physics step filled the env's contact cap (it must not: README)."""
    keys = jnp.stack([jax.random.PRNGKey(7)] * 3)
    ev, traj = trainer.evaluate_population(state, keys, hypers)
    upright = np.asarray(traj["upright"])
    assert upright.shape == (3, TINY_ANT["num_eval_episodes"], 500)
    assert np.all(np.abs(upright) <= 1 + 1e-5) and np.all(upright[:, :, 0] > 0.5)
    np.testing.assert_allclose(ev["eval/flipped_final"], (upright[:, :, -1] < 0).mean(1))
    assert np.all(ev["eval/at_contact_cap"] == 0)
    assert np.all(ev["eval/physics_failed"] == 0)  # no step needed undoing
    assert np.all(ev["eval/max_contacts"] >= 3) and np.all(ev["eval/max_contacts"] < 16)
    positions = np.asarray(traj["positions"])
    assert positions.shape == (3, TINY_ANT["num_eval_episodes"], 500, trainer.env.goal_dims)
    assert np.all(np.isfinite(positions)) and np.all(np.isfinite(ev["eval/success_any"]))


@pytest.mark.parametrize(
    "env",
    ["antmaze", pytest.param("antpush", marks=pytest.mark.slow),
     pytest.param("antfall", marks=pytest.mark.slow)],
)
def test_three_algorithms_evaluate_on_ant(env):
    """The untrained population's evaluation: the manager's subgoals, the worker's
    actions and MJX's steps in one program, with the Ant-only records."""
    _check_evaluation(*_population(env))


@pytest.mark.slow
@pytest.mark.parametrize("env", ["antmaze", "antpush", "antfall"])
def test_three_algorithms_train_on_ant_without_recompiling(env):
    trainer, hypers, state = _population(env)
    for epoch in range(trainer.num_epochs):
        state, metrics = trainer.epoch_population(state, hypers, epoch)
    assert trainer.epoch_population._cache_size() == 1  # epoch 2 reused the program
    np.testing.assert_array_equal(metrics["env_steps"], 2 * 500 * 1)
    assert np.all(metrics["learning"] == 1)
    assert np.all(metrics["health/params_finite"] == 1)
    for key in ("worker/critic_loss", "manager/critic_loss", "mdn/nll", "s3/dispersion"):
        assert np.all(np.isfinite(metrics[key])), key
    shaping = np.asarray(metrics["s3/shaping"])
    assert shaping[0] == 0 and shaping[1] == 0 and shaping[2] != 0
    assert np.all(metrics["adjacency/visited_cells"] > 1)  # the ants moved across cells
    # training reports the share of the envs' ants on their back at the episode's end
    flipped = np.asarray(metrics["train/flipped_final"]) * TINY_ANT["num_envs"]
    np.testing.assert_allclose(flipped, np.round(flipped), atol=1e-5)
    assert np.all((flipped >= 0) & (flipped <= TINY_ANT["num_envs"]))
    assert np.all(metrics["env/at_contact_cap"] == 0)
    assert np.all(metrics["env/physics_failed"] == 0)
    _check_evaluation(trainer, hypers, state)
