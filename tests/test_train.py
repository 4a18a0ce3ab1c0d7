"""The compiled training loop: no recompiles, bad input rejected, the hierarchy learns."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs_mjx.point_maze import PointMaze
from s3jax.config import TrainConfig, algorithm_hyper, stack_hypers
from s3jax.run import run_population
from s3jax.train import make_train

TINY = TrainConfig(
    env="pointmaze", algo="s3", total_env_steps=4 * 50 * 8, num_envs=8, manager_period=5,
    hidden=(32, 32), batch_size=32, worker_buffer_size=4096, manager_buffer_size=1024,
    learning_starts=100, mdn_hidden=(16,), mdn_components=2, cvar_samples=8,
    adjacency_every=800, adjacency_train_steps=5, adjacency_batch=16,
    worker_updates_per_step=0.05, manager_updates_per_step=0.25, mdn_updates_per_step=0.25,
    num_eval_episodes=8,
)


class CountingEnv(PointMaze):
    """PointMaze whose step counts how often it is *traced* (a Python side effect)."""

    traces = 0

    def step(self, state, action):
        CountingEnv.traces += 1
        return super().step(state, action)


@pytest.fixture(scope="module")
def population():
    """HIRO, HRAC and S3 from the same seed in one compiled program, 3 epochs."""
    CountingEnv.traces = 0
    trainer = make_train(TINY, env=CountingEnv())
    hypers = stack_hypers([algorithm_hyper(a) for a in ("hiro", "hrac", "s3")])
    keys = jnp.stack([jax.random.PRNGKey(0)] * 3)  # same seed: only coefficients differ
    state = trainer.init_population(keys, hypers)
    state, _ = trainer.epoch_population(state, hypers, 0)
    traces_after_first = CountingEnv.traces
    history = []
    for epoch in range(1, 3):
        state, metrics = trainer.epoch_population(state, hypers, epoch)
        history.append(metrics)
    return trainer, hypers, state, history, traces_after_first


def test_epochs_after_the_first_do_not_retrace(population):
    trainer, _, _, history, traces_after_first = population
    assert traces_after_first > 0
    assert CountingEnv.traces == traces_after_first
    assert trainer.epoch_population._cache_size() == 1
    np.testing.assert_array_equal(history[-1]["env_steps"], 3 * 50 * 8)


def test_one_seed_starts_every_algorithm_alike(population):
    """A seed's members of HIRO, HRAC and S3 start from the same networks, buffers and
    key: their coefficients are all that differ, which is what lets a table pair them by
    seed (``s3jax.tables.paired``)."""
    trainer, hypers, _, _, _ = population
    start = trainer.init_population(jnp.stack([jax.random.PRNGKey(0)] * 3), hypers)
    for leaf in jax.tree.leaves(start):
        leaf = np.asarray(leaf)
        np.testing.assert_array_equal(leaf[1:], np.broadcast_to(leaf[0], leaf[1:].shape))
    other = trainer.init_population(jnp.stack([jax.random.PRNGKey(1)] * 3), hypers)
    assert _changed(start.agent, other.agent)


def _changed(a, b) -> bool:
    return any(not np.array_equal(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b),
                                                         strict=True))


def test_the_epochs_learning_steps_are_exposed_and_each_moves_its_own_level(population):
    """``Trainer.update_worker/update_manager/update_mdn`` (what ``bench_train.py --parts``
    times) are the epoch's learning steps: each trains its own networks and no other."""
    trainer, hypers, state, _, _ = population
    ts = jax.tree.map(lambda x: x[2], state)  # the S3 member, buffers filled by 3 epochs
    hyper = jax.tree.map(lambda x: x[2], hypers)
    agent, key = ts.agent, jax.random.PRNGKey(3)

    worker, metrics = trainer.update_worker(agent, ts.worker_buffer, key, hyper, 0)
    assert _changed(agent.worker.critic_params, worker.worker.critic_params)
    assert _changed(agent.worker.actor_params, worker.worker.actor_params)  # step 0: actor too
    assert not _changed(agent.manager, worker.manager) and not _changed(agent.mdn, worker.mdn)
    assert np.isfinite(float(metrics["critic_loss"]))

    manager, _ = trainer.update_manager(agent, ts.manager_buffer, key, hyper, 0)
    assert _changed(agent.manager.critic_params, manager.manager.critic_params)
    assert not _changed(agent.worker, manager.worker) and not _changed(agent.mdn, manager.mdn)

    mdn, nll = trainer.update_mdn(agent, ts.manager_buffer, key, hyper)
    assert _changed(agent.mdn, mdn.mdn)
    assert not _changed(agent.worker, mdn.worker) and not _changed(agent.manager, mdn.manager)
    assert np.isfinite(float(nll))


@pytest.mark.slow  # 19-29 s in the suite: its own program, for a speed setting no sweep uses
def test_unrolled_update_scans_make_the_same_updates(population):
    """``update_unroll`` is a speed setting: unrolled 4 steps a loop trip (the periods'
    step counts, 20 and 2, are not multiples of it), each learning step moves the
    networks as the rolled scan does, up to float summation order."""
    trainer, hypers, state, _, _ = population
    unrolled = make_train(dataclasses.replace(TINY, update_unroll=4), env=PointMaze())
    ts = jax.tree.map(lambda x: x[2], state)
    hyper = jax.tree.map(lambda x: x[2], hypers)
    key = jax.random.PRNGKey(5)
    for name, buffer in (("update_worker", ts.worker_buffer),
                         ("update_manager", ts.manager_buffer)):
        rolled = getattr(trainer, name)(ts.agent, buffer, key, hyper, 0)
        fast = getattr(unrolled, name)(ts.agent, buffer, key, hyper, 0)
        assert _changed(ts.agent, rolled[0])
        for a, b in zip(jax.tree.leaves(rolled), jax.tree.leaves(fast), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)
    rolled = trainer.update_mdn(ts.agent, ts.manager_buffer, key, hyper)
    fast = unrolled.update_mdn(ts.agent, ts.manager_buffer, key, hyper)
    for a, b in zip(jax.tree.leaves(rolled), jax.tree.leaves(fast), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)


@pytest.mark.slow  # 12 s: a benchmark tool's programs, run with it on the GPU
def test_bench_parts_time_every_piece_of_the_epoch(population):
    """``experiments/bench_train.py --parts`` on the CPU: every part compiles and runs."""
    from experiments import bench_train as bench

    trainer, hypers, state, _, _ = population
    parts = bench.parts_s(trainer, state, hypers)
    assert set(parts) == {"worker", "worker sampling", "manager", "mdn", "evaluation"}
    assert all(np.isfinite(v) and v > 0 for v in parts.values()), parts


def test_bench_parts_table_never_prints_a_negative_rest():
    """Parts timed apart can sum past the fused epoch (the H100 AntFall profile of
    2026-12-15: 38.3 s of parts in a 32.7 s epoch); the table then says the rest is not
    measurable instead of printing -5.59 s, and prints the rest where it is positive."""
    from experiments import bench_train as bench

    row = {"env": "antfall", "P": 15, "N": 256, "utd": 0.1, "epoch_s": 32.72,
           "env_only_s": 19.65, "parts": {"worker": 10.23, "worker sampling": 0.21,
                                          "manager": 7.58, "mdn": 0.85, "evaluation": 6.41}}
    over = "\n".join(bench.parts_table(row, 50))
    assert "-5.59" not in over and "not measurable" in over and "38.31 s" in over
    row["epoch_s"] = 40.0
    under = "\n".join(bench.parts_table(row, 50))
    assert "not measurable" not in under and "| 1.69 | 4% |" in under


def test_three_algorithms_differ_only_by_coefficients(population):
    """Same seed, same program: S3's shaping is non-zero only where beta > 0."""
    _, _, state, history, _ = population
    shaping = np.asarray(history[-1]["s3/shaping"])
    assert shaping[0] == 0 and shaping[1] == 0 and shaping[2] != 0
    size = np.asarray(history[-1]["s3/shaping_abs"])  # the mean of |term|, not of the term
    assert size[0] == 0 and size[1] == 0 and size[2] > abs(shaping[2])
    w = np.asarray(jax.tree.leaves(state.agent.manager.critic_params)[0])
    assert not np.allclose(w[1], w[2])  # HRAC vs S3: rewards differ, so critics do
    assert np.all(np.asarray(history[-1]["health/params_finite"]) == 1)
    assert np.all(np.asarray(history[-1]["learning"]) == 1)
    assert "train/flipped_final" not in history[-1]  # a point mass has no back to land on


def test_hiros_unused_mdn_and_embedding_cannot_reach_it(population):
    """HIRO fits an MDN and an adjacency embedding it never uses (beta = 0, coef = 0): a
    HIRO member whose two are NaN trains its manager and worker bit for bit as one whose
    two are healthy, in the same compiled program; an HRAC member, which uses its
    embedding, is poisoned by it (so the test would see a leak)."""
    trainer, hypers, state, _, _ = population
    pick = jnp.array([0, 0, 1])  # HIRO, HIRO poisoned, HRAC poisoned; one seed, one key
    ts = jax.tree.map(lambda x: x[pick], state)
    hyper = jax.tree.map(lambda x: x[pick], hypers)

    def poison(tree):
        return jax.tree.map(lambda p: p.at[1:].set(jnp.nan), tree)

    agent = ts.agent.replace(
        mdn=ts.agent.mdn.replace(params=poison(ts.agent.mdn.params)),
        adjacency=ts.agent.adjacency.replace(params=poison(ts.agent.adjacency.params)),
    )
    before = jax.tree.map(np.asarray, agent)
    out, metrics = trainer.epoch_population(ts.replace(agent=agent), hyper, 3)
    assert trainer.epoch_population._cache_size() == 1  # the fixture's program, no retrace
    for part in ("manager", "worker"):
        trained = [np.asarray(x) for x in jax.tree.leaves(getattr(out.agent, part))]
        for leaf in trained:
            np.testing.assert_array_equal(leaf[1], leaf[0])
        first = (jax.tree.map(lambda x: x[0], getattr(m, part)) for m in (before, out.agent))
        assert _changed(*first)  # and the epoch did train them
    assert np.isnan(np.asarray(metrics["s3/dispersion"])[1])  # the MDN was NaN indeed
    hrac_actor = [np.asarray(x)[2] for x in jax.tree.leaves(out.agent.manager.actor_params)]
    assert not all(np.isfinite(x).all() for x in hrac_actor)
    assert np.asarray(metrics["health/params_finite"]).tolist() == [1, 0, 0]


def test_a_member_trains_alike_alone_or_in_a_population(population):
    """No member's training reads another's: S3 seed 0 trained alone for the fixture's
    three epochs matches the population's S3 member to float rounding (XLA's batched
    kernels round differently by batch shape, so not bitwise). A leak across the member
    axis (a mean or a sample over it) would move it by far more."""
    trainer, hypers, state, history, _ = population
    one = stack_hypers([algorithm_hyper("s3")])
    alone = trainer.init_population(jnp.stack([jax.random.PRNGKey(0)]), one)
    for epoch in range(3):
        alone, metrics = trainer.epoch_population(alone, one, epoch)
    for mine, theirs in zip(jax.tree.leaves(alone.agent), jax.tree.leaves(state.agent),
                            strict=True):
        np.testing.assert_allclose(np.asarray(mine)[0], np.asarray(theirs)[2],
                                   rtol=1e-4, atol=1e-5)
    for name in ("env_steps", "train/success_any", "mdn/nll", "s3/shaping"):
        np.testing.assert_allclose(np.asarray(metrics[name])[0],
                                   np.asarray(history[-1][name])[2], rtol=1e-4, atol=1e-5)


def test_the_manager_reward_carries_each_periods_potential():
    """The epoch stores r~_k = 0.1 r_ext + gamma Phi_k - Phi_{k-1} with Phi_k the MDN's
    dispersion at period k's own (s_k, g_k), Phi_{-1} = 0 at every episode start, and
    the terminal flag on the last period. Learning is off (the buffers "started" far
    ahead, as after a resume without them), so the MDN is the initial one and, from one
    seed, HRAC's stored reward is the extrinsic part of every member's."""
    config = dataclasses.replace(TINY, episodes_per_epoch=2)
    trainer = make_train(config)
    beta = 0.5
    hypers = [algorithm_hyper("hrac"), algorithm_hyper("s3", beta=beta),
              algorithm_hyper("s3", beta=beta, shaping_gamma=False),
              algorithm_hyper("s3", beta=beta, shaping="penalty")]
    stacked = stack_hypers(hypers)
    state = trainer.init_population(jnp.stack([jax.random.PRNGKey(3)] * 4), stacked)
    mdn_before = jax.tree.map(np.asarray, state.agent.mdn.params)
    state, metrics = trainer.epoch_population(state, stacked, 0, 10**9)
    assert np.all(np.asarray(metrics["learning"]) == 0)
    periods, n = trainer.env.episode_length // config.manager_period, config.num_envs
    rows = 2 * periods * n
    data = jax.tree.map(lambda x: np.asarray(x[:, :rows]), state.manager_buffer.data)
    np.testing.assert_array_equal(data.obs[0], data.obs[3])  # same trajectories

    params = jax.tree.map(lambda x: x[1], mdn_before)
    from s3jax import coarse_dynamics as cd
    psi = cd.dispersion_trace(cd.predictive_moments(
        trainer.mdn.apply(params, cd.mdn_input(data.obs[1], data.subgoal[1])))[1])
    phi = (-beta * np.asarray(psi)).reshape(2, periods, n)
    phi_prev = np.concatenate([np.zeros((2, 1, n)), phi[:, :-1]], axis=1)
    extrinsic = data.reward[0].reshape(2, periods, n)
    gamma = hypers[1].manager_discount
    expected = {1: extrinsic + gamma * phi - phi_prev, 2: extrinsic + phi - phi_prev,
                3: extrinsic + phi}
    for member, want in expected.items():
        np.testing.assert_allclose(data.reward[member].reshape(2, periods, n), want,
                                   rtol=1e-4, atol=1e-5, err_msg=hypers[member].shaping)
    terminal = data.terminal[1].reshape(2, periods, n)
    np.testing.assert_array_equal(terminal[:, -1], 1.0)
    np.testing.assert_array_equal(terminal[:, :-1], 0.0)


def test_a_full_state_mdn_learns_the_whole_displacement():
    """``mdn_target='state'``: the trainer's MDN predicts s_{t+c} - s_t in every dimension
    (SPEC 4's option), fitted from the manager buffer by the trainer's own update, here
    a fixed shift plus N(0, 0.2^2) noise in each dimension."""
    config = dataclasses.replace(TINY, mdn_target="state", mdn_hidden=(32,), mdn_components=1,
                                 mdn_updates_per_step=40.0)
    trainer = make_train(config)
    hyper = algorithm_hyper("s3")
    from s3jax.config import hyper_arrays
    from s3jax.replay import replay_add
    from s3jax.train import ManagerItem
    ha = hyper_arrays(hyper)
    ts = jax.jit(trainer.init)(jax.random.PRNGKey(0), ha)
    obs_size, gd = trainer.env.observation_size, trainer.env.goal_dims
    rng = np.random.default_rng(0)
    obs = jnp.asarray(rng.normal(size=(512, obs_size)), jnp.float32)
    shift = jnp.linspace(-1.0, 1.0, obs_size)
    items = ManagerItem(
        obs=obs, goal=jnp.zeros((512, gd)), subgoal=jnp.zeros((512, gd)), reward=jnp.zeros(512),
        next_obs=obs + shift + 0.2 * jnp.asarray(rng.normal(size=(512, obs_size)), jnp.float32),
        terminal=jnp.zeros(512),
        obs_seq=jnp.zeros((512, config.manager_period, obs_size)),
        action_seq=jnp.zeros((512, config.manager_period, trainer.env.action_size)),
    )
    buffer = replay_add(ts.manager_buffer, items)
    update = jax.jit(trainer.update_mdn)
    agent = ts.agent
    for i in range(25):  # 25 x 320 Adam steps
        agent, nll = update(agent, buffer, jax.random.PRNGKey(i), ha)
    from s3jax import coarse_dynamics as cd
    out = trainer.mdn.apply(agent.mdn.params, cd.mdn_input(obs, jnp.zeros((512, gd))))
    mean, cov = cd.predictive_moments(out)
    assert mean.shape == (512, obs_size)
    np.testing.assert_allclose(mean.mean(0), shift, atol=0.05)
    assert float(np.median(np.abs(np.asarray(mean) - np.asarray(shift)))) < 0.1
    total_variance = np.asarray(jnp.trace(cov, axis1=-2, axis2=-1))
    np.testing.assert_allclose(np.median(total_variance), obs_size * 0.2**2, rtol=0.5)


def test_evaluation_protocols(population):
    trainer, hypers, state, _, _ = population
    keys = jnp.stack([jax.random.PRNGKey(1)] * 3)
    metrics, traj = trainer.evaluate_population(state, keys, hypers)
    any_step = np.asarray(metrics["eval/success_any"])
    final = np.asarray(metrics["eval/success_final"])
    assert np.all((0.0 <= final) & (final <= any_step) & (any_step <= 1.0))
    steps = np.asarray(metrics["eval/steps_to_finish"])
    assert np.all((steps >= 1) & (steps <= 50))
    assert traj["positions"].shape == (3, TINY.num_eval_episodes, 50, 2)
    assert traj["subgoal_targets"].shape == (3, TINY.num_eval_episodes, 10, 2)
    assert "upright" not in traj and "eval/flipped_final" not in metrics  # a point mass


@pytest.mark.parametrize(
    "change, message",
    [
        ({"manager_period": 0}, "manager_period"),
        ({"manager_period": 7}, "divide"),
        ({"num_envs": -1}, "num_envs"),
        ({"batch_size": 10_000}, "larger than"),
        ({"worker_batch_size": 10_000}, "larger than worker_buffer_size"),
        ({"worker_batch_size": 0}, "worker_batch_size"),
        ({"update_unroll": 0}, "update_unroll"),
        ({"algo": "ppo"}, "unknown algorithm"),
        ({"time_limit": "sometimes"}, "time_limit"),
        ({"mdn_target": "velocity"}, "unknown mdn_target"),
    ],
)
def test_bad_config_is_rejected_before_compilation(change, message):
    with pytest.raises(ValueError, match=message):
        make_train(dataclasses.replace(TINY, **change), env=PointMaze())


def test_worker_batch_size_sets_only_the_worker_minibatch(monkeypatch):
    """``worker_batch_size`` (fewer, larger worker steps) reaches the worker's sampler
    and nothing else; unset, every level samples ``batch_size``."""
    import s3jax.train as train_module

    sizes = []
    real = train_module.replay_sample
    monkeypatch.setattr(train_module, "replay_sample",
                        lambda buffer, key, n: sizes.append((buffer.data.__class__.__name__, n))
                        or real(buffer, key, n))
    for worker_batch, expect in ((None, 32), (96, 96)):
        sizes.clear()
        config = dataclasses.replace(TINY, worker_batch_size=worker_batch)
        trainer = make_train(config, env=PointMaze())
        hyper = stack_hypers([algorithm_hyper("s3")])
        state = jax.eval_shape(trainer.init_population, jax.random.PRNGKey(0)[None], hyper)
        jax.eval_shape(trainer.epoch_population, state, hyper, 0)  # traces, runs nothing
        by_item = dict(sizes)
        assert by_item.pop("TD3Batch") == expect, sizes
        assert set(by_item.values()) == {32}, sizes  # manager and MDN keep batch_size


def test_actor_delay_alone_adds_conditionals_to_the_epoch():
    """Without an actor delay the worker and manager update scans carry no ``cond``.

    A delay of 2 (HIRO's original) adds exactly one per update scan, worker and manager;
    the remaining ones (learning gate, adjacency retraining, ...) are the same in both.
    """
    hyper = stack_hypers([algorithm_hyper("s3")])

    def conds(delay: int) -> int:
        trainer = make_train(dataclasses.replace(TINY, actor_delay=delay), env=PointMaze())
        state = jax.eval_shape(trainer.init_population, jax.random.PRNGKey(0)[None], hyper)
        jaxpr = jax.make_jaxpr(trainer.epoch_population, static_argnums=2)(state, hyper, 0)
        return str(jaxpr).count(" cond[")

    assert conds(2) == conds(1) + 2


def test_bad_hyper_and_env_are_rejected():
    with pytest.raises(ValueError, match="dispersion"):
        algorithm_hyper("s3", dispersion="entropy")
    with pytest.raises(ValueError, match="unknown hyperparameter"):
        algorithm_hyper("s3", betta=1.0)
    with pytest.raises(ValueError, match="unknown shaping"):
        algorithm_hyper("s3", shaping="lookahead")
    with pytest.raises(ValueError, match="antmaze"):
        make_train(dataclasses.replace(TINY, env="antmaz"))


def test_hierarchy_learns_pointmaze(tmp_path):
    """S3 on PointMaze reaches the goal far more often than an untrained policy: seeds
    0-2 scored any-step success 0 untrained and 1.0 from the first epoch of 3,200 steps
    on (measured 2026-12-17; 4 epochs keep the CPU suite short). One checkpoint, the
    last: a save took 1.25 s of the test's 46 (2-core CPU, 2026-12-20)."""
    config = dataclasses.replace(
        TINY, total_env_steps=4 * 50 * 16 * 4, num_envs=16, episodes_per_epoch=4, hidden=(64, 64),
        batch_size=64, worker_updates_per_step=0.25, manager_updates_per_step=1.0,
        learning_starts=500, adjacency_every=20_000, num_eval_episodes=32, eval_every=1,
    )
    hypers = [algorithm_hyper("s3")]
    result = run_population(config, hypers, [0], ["s3-s0"], run_dir=tmp_path / "run",
                            quiet=True, tensorboard=False, checkpoint_every=4)
    first = result.history[0]
    evals = [h["eval/success_any"][0] for h in result.history if "eval/success_any" in h]
    assert len(evals) == 4
    assert max(evals[-2:]) >= 0.6, evals
    assert (tmp_path / "run" / "metrics.csv").exists()
    assert "worker/critic_loss" in first


def test_whole_run_is_one_program_over_seeds():
    """PureJaxRL style: ``jit(vmap(train))`` trains several seeds end to end."""
    config = dataclasses.replace(TINY, total_env_steps=2 * 50 * 8)
    trainer = make_train(config, env=PointMaze())
    hyper = stack_hypers([algorithm_hyper("s3")] * 2)
    keys = jnp.stack([jax.random.PRNGKey(0), jax.random.PRNGKey(1)])
    state, metrics = jax.jit(jax.vmap(trainer.train))(keys, hyper)
    np.testing.assert_array_equal(metrics["env_steps"], [[400, 800], [400, 800]])
    assert np.all(np.asarray(metrics["health/params_finite"]) == 1)
    w = np.asarray(jax.tree.leaves(state.agent.worker.actor_params)[0])
    assert not np.allclose(w[0], w[1])  # the two seeds trained differently
