"""TD3: targets, losses, noise clipping, soft updates, weight decay, learning, vmap."""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from s3jax.td3 import (
    TD3Batch,
    TD3Hyper,
    TD3Networks,
    actor_loss,
    critic_loss,
    explore,
    target_action,
    td3_target,
    td3_update,
)

NETS = TD3Networks(obs_size=3, action_size=2, action_scale=(2.0, 0.5), hidden=(16, 16))
# one compiled update shared by the tests (nets and penalty_fn static; update_actor traced)
UPDATE = jax.jit(td3_update, static_argnums=(0, 6))
TARGET = jax.jit(td3_target, static_argnums=0)
INIT = jax.jit(NETS.init)


def _batch(key: jax.Array, n: int = 32, nets: TD3Networks = NETS) -> TD3Batch:
    k = jax.random.split(key, 5)
    return TD3Batch(
        obs=jax.random.normal(k[0], (n, nets.obs_size)),
        action=jax.random.uniform(k[1], (n, nets.action_size), minval=-1, maxval=1) * nets.scale,
        reward=jax.random.normal(k[2], (n,)),
        next_obs=jax.random.normal(k[3], (n, nets.obs_size)),
        terminal=(jax.random.uniform(k[4], (n,)) < 0.3).astype(jnp.float32),
    )


def _constant_params(params, last_bias: dict):
    """All weights zero; the output bias of each named submodule set (known constant outputs)."""
    params = jax.tree.map(jnp.zeros_like, params)
    inner = dict(params["params"])
    for name, bias in last_bias.items():
        layers = dict(inner[name])
        last = sorted(layers)[-1]
        layers[last] = {**layers[last], "bias": jnp.asarray(bias, jnp.float32)}
        inner[name] = layers
    return {"params": inner}


def _close(a, b, **kw):
    jax.tree.map(lambda x, y: np.testing.assert_allclose(x, y, **kw), a, b)


def test_default_hyper_matches_spec():
    hp = TD3Hyper.default(discount=0.95)
    assert float(hp.actor_lr) == np.float32(1e-4) and float(hp.critic_lr) == np.float32(1e-3)
    assert float(hp.critic_weight_decay) == np.float32(1e-4) and float(hp.tau) == np.float32(0.005)
    assert float(hp.discount) == np.float32(0.95)
    assert (float(hp.policy_noise), float(hp.noise_clip)) == (np.float32(0.2), 0.5)
    assert float(hp.exploration_noise) == 1.0
    assert float(TD3Hyper.default(tau=0.1).tau) == np.float32(0.1)


def test_target_on_hand_made_batch():
    state = INIT(jax.random.key(0))
    hp = TD3Hyper.default(discount=0.9)
    batch = TD3Batch(
        obs=jnp.zeros((4, 3)),
        action=jnp.zeros((4, 2)),
        reward=jnp.array([1.0, 2.0, -1.0, 0.5]),
        next_obs=jnp.ones((4, 3)),
        terminal=jnp.array([0.0, 1.0, 0.0, 1.0]),
    )
    for b1, b2 in [(3.0, -2.0), (-1.0, 4.0)]:
        critic = _constant_params(state.critic_params, {"q1": [b1], "q2": [b2]})
        y = td3_target(
            NETS, state.replace(target_critic_params=critic), batch, jax.random.key(1), hp
        )
        expected = batch.reward + 0.9 * (1 - batch.terminal) * min(b1, b2)
        np.testing.assert_allclose(y, expected, rtol=1e-6)


def test_huber_critic_loss_by_hand():
    state = INIT(jax.random.key(0))
    critic = _constant_params(state.critic_params, {"q1": [0.5], "q2": [3.0]})
    batch = _batch(jax.random.key(1), n=3)
    y = jnp.array([0.0, 1.0, 4.0])
    loss, q_mean = critic_loss(critic, NETS, batch, y)
    # q1 - y = [0.5, -0.5, -3.5] -> [0.125, 0.125, 3.0]; q2 - y = [3, 2, -1] -> [2.5, 1.5, 0.5]
    np.testing.assert_allclose(loss, 3.25 / 3 + 4.5 / 3, rtol=1e-6)
    np.testing.assert_allclose(q_mean, 0.5)


def test_target_policy_noise_is_clipped():
    state = INIT(jax.random.key(0))
    hp = TD3Hyper.default(policy_noise=5.0, noise_clip=0.3)
    obs = jax.random.normal(jax.random.key(1), (2000, 3))
    clean = NETS.act(state.actor_params, obs)
    noisy = target_action(NETS, state.actor_params, obs, jax.random.key(2), hp)
    assert jnp.all(jnp.abs(noisy - clean) <= 0.3 + 1e-6)
    assert jnp.all(jnp.abs(noisy) <= NETS.scale)
    # the clip is active (large noise) and the deviation reaches it where bounds allow
    interior = jnp.abs(clean[:, 0]) < 1.5
    np.testing.assert_allclose(jnp.abs(noisy - clean)[interior, 0].max(), 0.3, rtol=1e-5)
    # policy at the boundary: the bound wins over the noise
    edge = _constant_params(state.actor_params, {"MLP_0": [10.0, -10.0]})
    at_edge = target_action(NETS, edge, obs, jax.random.key(3), hp)
    assert jnp.all(at_edge[:, 0] <= 2.0) and jnp.all(at_edge[:, 0] >= 2.0 - 0.3 - 1e-6)
    assert jnp.all(at_edge[:, 1] >= -0.5) and jnp.all(at_edge[:, 1] <= -0.5 + 0.3 + 1e-6)


def test_explore_clips_to_bounds():
    a = jnp.zeros((5000, 2))
    noisy = explore(jax.random.key(0), a, 1.0, NETS.action_scale)
    assert jnp.all(jnp.abs(noisy) <= NETS.scale)
    assert jnp.mean(jnp.abs(noisy[:, 1]) == 0.5) > 0.5  # sigma 1 vs bound 0.5: mostly clipped
    np.testing.assert_allclose(jnp.std(noisy[:, 0]), 0.96, atol=0.03)  # N(0,1) clipped at 2


def test_soft_update_by_exactly_tau_and_frozen_without_actor_update():
    hp = TD3Hyper.default(tau=0.1, actor_lr=1e-2)
    state = INIT(jax.random.key(0))
    old = INIT(jax.random.key(5))  # targets that differ from the online nets
    state = state.replace(
        target_actor_params=old.actor_params, target_critic_params=old.critic_params
    )
    batch = _batch(jax.random.key(1))
    new, metrics = UPDATE(NETS, state, batch, jax.random.key(2), hp, jnp.asarray(True))
    assert set(metrics) == {"critic_loss", "actor_loss", "q_mean", "target_mean"}
    expect_actor = jax.tree.map(
        lambda o, t: 0.1 * o + 0.9 * t, new.actor_params, state.target_actor_params
    )
    expect_critic = jax.tree.map(
        lambda o, t: 0.1 * o + 0.9 * t, new.critic_params, state.target_critic_params
    )
    _close(new.target_actor_params, expect_actor, rtol=1e-6, atol=1e-7)
    _close(new.target_critic_params, expect_critic, rtol=1e-6, atol=1e-7)
    assert not np.allclose(
        jax.tree.leaves(new.actor_params)[0], jax.tree.leaves(state.actor_params)[0]
    )
    assert int(new.step) == 1

    frozen, _ = UPDATE(NETS, state, batch, jax.random.key(2), hp, jnp.asarray(False))
    _close(frozen.target_actor_params, state.target_actor_params, rtol=0, atol=0)
    _close(frozen.target_critic_params, state.target_critic_params, rtol=0, atol=0)
    _close(frozen.actor_params, state.actor_params, rtol=0, atol=0)
    _close(frozen.critic_params, new.critic_params, rtol=0, atol=0)  # critic steps either way


def test_static_actor_turn_matches_traced_and_leaves_no_conditional():
    """A Python-bool ``update_actor`` takes the same step as the traced one, without a cond.

    XLA does not fold a traced predicate such as ``i % 1 == 0``; a static ``True`` (HRAC's
    actor step every update) must trace only its branch so no conditional is left in the
    scan step.
    """
    hp = TD3Hyper.default(actor_lr=1e-2)
    state = INIT(jax.random.key(0))
    batch = _batch(jax.random.key(1))
    key = jax.random.key(2)
    for turn in (True, False):
        static = jax.jit(lambda s, b, k, h, t=turn: td3_update(NETS, s, b, k, h, t))
        traced, _ = UPDATE(NETS, state, batch, key, hp, jnp.asarray(turn))
        got, metrics = static(state, batch, key, hp)
        _close(got, traced, rtol=1e-6, atol=1e-7)
        assert np.isfinite(float(metrics["actor_loss"]))
        jaxpr = str(jax.make_jaxpr(static)(state, batch, key, hp))
        assert " cond[" not in jaxpr
    traced_jaxpr = jax.make_jaxpr(
        lambda s, b, k, h, t: td3_update(NETS, s, b, k, h, t)
    )(state, batch, key, hp, jnp.asarray(True))
    assert " cond[" in str(traced_jaxpr)


def test_critic_weight_decay_is_l2_in_gradient():
    lr, wd, b1, b2, eps = 1e-2, 0.5, 0.9, 0.999, 1e-8
    hp = TD3Hyper.default(critic_lr=lr, critic_weight_decay=wd)
    state = INIT(jax.random.key(0))
    batch = _batch(jax.random.key(1))
    key = jax.random.key(2)
    y = TARGET(NETS, state, batch, key, hp)  # targets do not move without actor updates

    p = state.critic_params
    m = jax.tree.map(jnp.zeros_like, p)
    v = jax.tree.map(jnp.zeros_like, p)
    decoupled = p
    s = state
    for t in (1, 2):
        s, _ = UPDATE(NETS, s, batch, key, hp, jnp.asarray(False))
        g = jax.grad(lambda q: critic_loss(q, NETS, batch, y)[0])(p)
        g = jax.tree.map(lambda gi, pi: gi + wd * pi, g, p)
        m = jax.tree.map(lambda mi, gi: b1 * mi + (1 - b1) * gi, m, g)
        v = jax.tree.map(lambda vi, gi: b2 * vi + (1 - b2) * gi**2, v, g)
        p = jax.tree.map(
            lambda pi, mi, vi, t=t: (
                pi - lr * (mi / (1 - b1**t)) / (jnp.sqrt(vi / (1 - b2**t)) + eps)
            ),
            p,
            m,
            v,
        )
        _close(s.critic_params, p, rtol=1e-5, atol=1e-6)
    # and it is not AdamW: decoupled decay gives a different point
    adamw = optax.adamw(lr, weight_decay=wd)
    opt = adamw.init(decoupled)
    for _ in range(2):
        g = jax.grad(lambda q: critic_loss(q, NETS, batch, y)[0])(decoupled)
        upd, opt = adamw.update(g, opt, decoupled)
        decoupled = optax.apply_updates(decoupled, upd)
    diff = jax.tree.map(lambda a, b: jnp.abs(a - b).max(), s.critic_params, decoupled)
    assert max(jax.tree.leaves(diff)) > 1e-4


def test_actor_loss_adds_penalty():
    state = INIT(jax.random.key(0))
    obs = jax.random.normal(jax.random.key(1), (16, 3))

    def penalty(o, a):
        return 3.0 * jnp.mean(a**2)

    action = NETS.act(state.actor_params, obs)
    q1, _ = NETS.q(state.critic_params, obs, action)
    loss = actor_loss(state.actor_params, NETS, state.critic_params, obs, penalty)
    np.testing.assert_allclose(loss, -q1.mean() + 3.0 * jnp.mean(action**2), rtol=1e-6)
    # a dominant penalty drives the policy towards zero through td3_update
    hp = TD3Hyper.default(actor_lr=1e-2)
    batch = _batch(jax.random.key(2), n=16)._replace(obs=obs)

    def big_penalty(o, a):
        return 100.0 * penalty(o, a)

    s = state
    for _ in range(20):
        s, _ = UPDATE(NETS, s, batch, jax.random.key(3), hp, jnp.asarray(True), big_penalty)
    assert jnp.mean(NETS.act(s.actor_params, obs) ** 2) < 0.1 * jnp.mean(action**2)


def test_learns_one_step_bandit():
    """r = -(a - 0.5 s)^2, terminal everywhere: Q -> r and pi(s) -> 0.5 s."""
    nets = TD3Networks(obs_size=1, action_size=1, action_scale=(1.0,), hidden=(32, 32))
    hp = TD3Hyper.default(actor_lr=1e-3)

    def reward(s, a):
        return -((a[..., 0] - 0.5 * s[..., 0]) ** 2)

    def step(state, key):
        k1, k2, k3 = jax.random.split(key, 3)
        obs = jax.random.uniform(k1, (128, 1), minval=-1, maxval=1)
        action = jax.random.uniform(k2, (128, 1), minval=-1, maxval=1)
        batch = TD3Batch(obs, action, reward(obs, action), obs, jnp.ones(128))
        return td3_update(nets, state, batch, k3, hp, True)

    @jax.jit
    def train(key):
        k_init, k_steps = jax.random.split(key)
        return jax.lax.scan(step, nets.init(k_init), jax.random.split(k_steps, 600))

    state, metrics = train(jax.random.key(0))
    s, a = jnp.meshgrid(jnp.linspace(-0.9, 0.9, 9), jnp.linspace(-0.9, 0.9, 9))
    s, a = s.reshape(-1, 1), a.reshape(-1, 1)
    q1, q2 = nets.q(state.critic_params, s, a)
    assert jnp.mean(jnp.abs(q1 - reward(s, a))) < 0.05
    assert jnp.mean(jnp.abs(q2 - reward(s, a))) < 0.05
    pi = nets.act(state.actor_params, s)
    assert jnp.mean(jnp.abs(pi[:, 0] - 0.5 * s[:, 0])) < 0.1
    assert jnp.max(jnp.abs(pi[:, 0] - 0.5 * s[:, 0])) < 0.2
    assert metrics["critic_loss"][-50:].mean() < 0.1 * metrics["critic_loss"][:50].mean()


def test_vmap_over_hyperparameters_matches_unvmapped():
    hps = [
        TD3Hyper.default(),
        TD3Hyper.default(discount=0.5, actor_lr=1e-2, tau=0.2, critic_weight_decay=0.0),
        TD3Hyper.default(critic_lr=1e-2, policy_noise=1.0, noise_clip=0.1),
    ]
    state = INIT(jax.random.key(0))
    batch = _batch(jax.random.key(1))

    def run(hp):
        def body(s, key):
            return td3_update(NETS, s, batch, key, hp, s.step % 2 == 0)

        return jax.lax.scan(body, state, jax.random.split(jax.random.key(2), 3))

    stacked = jax.tree.map(lambda *x: jnp.stack(x), *hps)
    vm_state, vm_metrics = jax.jit(jax.vmap(run))(stacked)
    run_jit = jax.jit(run)
    for i, hp in enumerate(hps):
        s, metrics = run_jit(hp)
        _close(
            jax.tree.map(lambda x, i=i: x[i], (vm_state, vm_metrics)),
            (s, metrics),
            rtol=1e-5,
            atol=1e-6,
        )
    flat = jnp.concatenate([x.reshape(3, -1) for x in jax.tree.leaves(vm_state.critic_params)], 1)
    for i, j in [(0, 1), (0, 2), (1, 2)]:
        assert jnp.abs(flat[i] - flat[j]).max() > 1e-3


@pytest.mark.slow  # 12-20 s: a benchmark tool's two programs, run with it on the GPU
def test_bench_actor_turn_times_both_variants(monkeypatch, capsys):
    """``experiments/bench_actor_turn.py`` runs both programs and prints a row for each
    (its ``main``, in this process: a second interpreter would compete with the other
    test worker for the CPU)."""
    import sys

    from experiments import bench_actor_turn

    monkeypatch.setattr(sys, "argv", [
        "bench_actor_turn.py", "--env", "pointmaze", "--members", "2", "--batch", "16",
        "--steps", "4", "--repeats", "1"])
    bench_actor_turn.main()
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith("| ") and "(" in line]
    assert [r.split("|")[1].strip() for r in rows] == [
        "traced (i % 1) == 0 (cond)", "static True (no cond)"
    ], out
    for r in rows:
        assert float(r.split("|")[3]) > 0, out
