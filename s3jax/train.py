"""The compiled training loop: ``make_train(config) -> Trainer``.

One *epoch* is ``episodes_per_epoch`` episodes of ``num_envs`` environments stepping in
lockstep, compiled as one ``lax.scan`` (episodes) of ``lax.scan`` (manager periods) of
``lax.scan`` (the c worker steps), with every learning update inside the scan:

    for each manager period (c env steps, N envs):
        manager picks a subgoal g_t (TD3 actor + noise);          SPEC 3
        c worker steps: a = pi_lo(s, g) + noise, env.step, g <- h(s, g, s');
        S3: Phi_t = -beta * Psi(MDN(. | s_{t-c}, g_{t-c})),
            r~ = 0.1 * sum r_ext + gamma * Phi_t - Phi_{t-c};      paper Alg. 1
        insert c*N worker and N manager transitions (ring buffers, O(batch) writes);
        worker, manager (off-policy corrected, adjacency-penalised) and MDN updates.
    at each episode end: HRAC's adjacency matrix from the N trajectories, and the
    embedding retrained each time ``adjacency_every`` more states were collected.

Episodes are aligned with epochs (every env resets at the start of each episode with
fresh noise and a fresh goal), so the train state holds no environment state and a
checkpoint between epochs captures everything. All functions here are for ONE
population member; :class:`Trainer` vmaps them over the member axis, so seeds and
:class:`~s3jax.config.Hyper` coefficients (hence the three algorithms) batch into
one compiled program. Predicates that are equal across members (warm-up, adjacency
retraining) are computed from unbatched counters so they stay real branches.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from flax import struct

import envs_mjx
from s3jax import adjacency as adj
from s3jax import coarse_dynamics as cd
from s3jax import hierarchy as hi
from s3jax.config import Hyper, HyperArrays, TrainConfig, hyper_arrays
from s3jax.replay import ReplayBuffer, replay_add, replay_init, replay_sample
from s3jax.td3 import TD3Batch, TD3Hyper, TD3Networks, TD3State, explore, td3_update


class Agent(struct.PyTreeNode):
    """Everything that learns."""

    manager: TD3State
    worker: TD3State
    mdn: cd.MDNState
    adjacency: adj.AdjacencyState


class ManagerItem(NamedTuple):
    """One manager transition, with what the off-policy correction needs."""

    obs: jnp.ndarray  # s_t [obs]
    goal: jnp.ndarray  # task goal [gd]
    subgoal: jnp.ndarray  # g_t as executed [gd]
    reward: jnp.ndarray  # 0.1 * sum of c task rewards + S3 shaping
    next_obs: jnp.ndarray  # s_{t+c}
    terminal: jnp.ndarray
    obs_seq: jnp.ndarray  # s_t .. s_{t+c-1} [c, obs]
    action_seq: jnp.ndarray  # a_t .. a_{t+c-1} [c, act]


class TrainState(struct.PyTreeNode):
    agent: Agent
    worker_buffer: ReplayBuffer
    manager_buffer: ReplayBuffer
    key: jnp.ndarray
    env_steps: jnp.ndarray  # per member, int32


def _td3_hyper(h: HyperArrays, level: str) -> TD3Hyper:
    return TD3Hyper(
        actor_lr=getattr(h, f"{level}_actor_lr"),
        critic_lr=getattr(h, f"{level}_critic_lr"),
        critic_weight_decay=h.critic_weight_decay,
        tau=h.tau,
        discount=getattr(h, f"{level}_discount"),
        policy_noise=h.policy_noise,
        noise_clip=h.noise_clip,
        exploration_noise=getattr(h, f"{level}_noise"),
    )


def _tree_where(pred, a, b):
    return jax.tree.map(lambda x, y: jnp.where(pred, x, y), a, b)


@dataclasses.dataclass(frozen=True)
class Trainer:
    """The compiled pieces of one configuration (built by :func:`make_train`).

    Single-member functions: ``init``, ``epoch``, ``evaluate``, ``train``, and the three
    learning steps the epoch runs once per manager period (each its configured count of
    gradient steps, sampling included), exposed for profiling and tests:
    ``update_worker(agent, buffer, key, hyper, update_index)``,
    ``update_manager(agent, buffer, key, hyper, update_index)`` (off-policy correction
    included) and ``update_mdn(agent, buffer, key, hyper)``.
    Population functions (leading member axis on state and hyper, jitted, state
    donated): ``init_population``, ``epoch_population(state, hyper, epoch_index
    [, buffer_start_step])``, ``evaluate_population``.
    """

    config: TrainConfig
    env: Any
    manager_nets: TD3Networks
    worker_nets: TD3Networks
    mdn: cd.MDN
    grid: adj.AdjacencyGrid
    init: Callable
    epoch: Callable
    evaluate: Callable
    train: Callable
    init_population: Callable
    epoch_population: Callable
    evaluate_population: Callable
    update_worker: Callable
    update_manager: Callable
    update_mdn: Callable

    @property
    def steps_per_epoch(self) -> int:
        return self.config.steps_per_epoch(self.env.episode_length)

    @property
    def num_epochs(self) -> int:
        return self.config.num_epochs(self.env.episode_length)


def make_env(config: TrainConfig):
    return envs_mjx.make(config.env, **dict(config.env_overrides))


def make_train(config: TrainConfig, env=None) -> Trainer:
    """Build the pure functions of a run; validates the config before tracing."""
    config.validate()
    env = env if env is not None else make_env(config)
    config.validate(episode_length=env.episode_length)
    c, n = config.manager_period, config.num_envs
    T = env.episode_length
    periods = T // c
    gd = env.goal_dims
    obs_size, act_size = env.observation_size, env.action_size
    subgoal_scale = hi.subgoal_scale(gd)
    manager_nets = TD3Networks(
        obs_size=obs_size + gd, action_size=gd, action_scale=tuple(float(s) for s in subgoal_scale),
        hidden=config.hidden,
    )
    worker_nets = TD3Networks(
        obs_size=obs_size + gd, action_size=act_size,
        action_scale=(float(env.action_limit),) * act_size, hidden=config.hidden,
    )
    mdn_dims = gd if config.mdn_target == "goal" else obs_size
    mdn = cd.MDN(num_components=config.mdn_components, out_dim=mdn_dims,
                 hidden=config.mdn_hidden)
    low, high = env.world_bounds
    grid = adj.AdjacencyGrid(
        low=tuple(float(x) for x in low[:2]), high=tuple(float(x) for x in high[:2]),
        cell=config.adjacency_cell,
    )
    embed = adj.Embedding().apply
    n_lo = config.worker_updates_per_period()
    n_hi = config.manager_updates_per_period()
    n_mdn = config.mdn_updates_per_period()
    steps_per_episode = T * n
    truncation = config.time_limit == "truncation"
    # A contact-capped env (envs_mjx PhysicsConfig.max_contacts) reports how often a step
    # filled the cap, the one case in which the cap can have dropped a contact.
    contact_cap = getattr(getattr(env, "config", None), "max_contacts", None)

    def init(key: jnp.ndarray, hyper: HyperArrays) -> TrainState:
        del hyper  # initial state does not depend on coefficients
        k_m, k_w, k_mdn, k_adj, key = jax.random.split(key, 5)
        agent = Agent(
            manager=manager_nets.init(k_m),
            worker=worker_nets.init(k_w),
            mdn=cd.init_mdn(k_mdn, mdn, obs_size + gd),
            adjacency=adj.init_adjacency(k_adj, grid),
        )
        worker_item = TD3Batch(
            obs=jnp.zeros(obs_size + gd), action=jnp.zeros(act_size), reward=jnp.zeros(()),
            next_obs=jnp.zeros(obs_size + gd), terminal=jnp.zeros(()),
        )
        manager_item = ManagerItem(
            obs=jnp.zeros(obs_size), goal=jnp.zeros(gd), subgoal=jnp.zeros(gd),
            reward=jnp.zeros(()), next_obs=jnp.zeros(obs_size), terminal=jnp.zeros(()),
            obs_seq=jnp.zeros((c, obs_size)), action_seq=jnp.zeros((c, act_size)),
        )
        return TrainState(
            agent=agent,
            worker_buffer=replay_init(worker_item, config.worker_buffer_size),
            manager_buffer=replay_init(manager_item, config.manager_buffer_size),
            key=key,
            env_steps=jnp.zeros((), jnp.int32),
        )

    # ------------------------------------------------------------------ learning steps
    def actor_turn(i: jax.Array) -> jax.Array | bool:
        """Whether gradient step ``i`` also steps the actor: static ``True`` without a delay."""
        return config.actor_delay == 1 or (i % config.actor_delay) == 0

    def manager_penalty(agent: Agent, hyper: HyperArrays):
        def penalty(obs, subgoal):
            return adj.adjacency_penalty(
                agent.adjacency.params, embed, obs[..., :2], subgoal[..., :2],
                coef=hyper.adjacency_coef, margin=hyper.adjacency_margin,
            )
        return penalty

    def update_worker(agent: Agent, buffer, key, hyper, update_index):
        hp = _td3_hyper(hyper, "worker")

        def one(state, xs):
            k, i = xs
            k_s, k_u = jax.random.split(k)
            batch = replay_sample(buffer, k_s, config.worker_batch())
            state, metrics = td3_update(
                worker_nets, state, batch, k_u, hp, update_actor=actor_turn(i)
            )
            return state, metrics

        keys = jax.random.split(key, n_lo)
        idx = update_index + jnp.arange(n_lo)
        state, metrics = jax.lax.scan(
            one, agent.worker, (keys, idx), unroll=config.update_unroll
        )
        return agent.replace(worker=state), jax.tree.map(jnp.mean, metrics)

    def update_manager(agent: Agent, buffer, key, hyper, update_index):
        hp = _td3_hyper(hyper, "manager")
        penalty = manager_penalty(agent, hyper)
        worker_policy = lambda o: worker_nets.act(agent.worker.actor_params, o)  # noqa: E731

        def one(state, xs):
            k, i = xs
            k_s, k_c, k_u = jax.random.split(k, 3)
            item: ManagerItem = replay_sample(buffer, k_s, config.batch_size)
            subgoal = item.subgoal
            if config.off_policy_correction:
                subgoal = hi.off_policy_correction(
                    k_c, worker_policy, item.obs_seq, item.action_seq, item.next_obs,
                    item.subgoal, subgoal_scale, gd, num_samples=config.correction_samples,
                )
            batch = TD3Batch(
                obs=hi.manager_observation(item.obs, item.goal), action=subgoal,
                reward=item.reward, next_obs=hi.manager_observation(item.next_obs, item.goal),
                terminal=item.terminal,
            )
            state, metrics = td3_update(
                manager_nets, state, batch, k_u, hp,
                update_actor=actor_turn(i), penalty_fn=penalty,
            )
            return state, metrics

        keys = jax.random.split(key, n_hi)
        idx = update_index + jnp.arange(n_hi)
        state, metrics = jax.lax.scan(
            one, agent.manager, (keys, idx), unroll=config.update_unroll
        )
        return agent.replace(manager=state), jax.tree.map(jnp.mean, metrics)

    def update_mdn(agent: Agent, buffer, key, hyper):
        def one(state, k):
            item: ManagerItem = replay_sample(buffer, k, config.batch_size)
            inputs = cd.mdn_input(item.obs, item.subgoal)
            targets = cd.mdn_target(item.obs, item.next_obs, mdn_dims)
            return cd.mdn_update(mdn, state, inputs, targets, hyper.mdn_lr)

        state, nll = jax.lax.scan(
            one, agent.mdn, jax.random.split(key, n_mdn), unroll=config.update_unroll
        )
        return agent.replace(mdn=state), jnp.mean(nll)

    def learn(agent, ts_buffers, key, hyper, update_count):
        worker_buffer, manager_buffer = ts_buffers
        k_w, k_m, k_d = jax.random.split(key, 3)
        agent, w_metrics = update_worker(agent, worker_buffer, k_w, hyper, update_count * n_lo)
        agent, m_metrics = update_manager(agent, manager_buffer, k_m, hyper, update_count * n_hi)
        agent, nll = update_mdn(agent, manager_buffer, k_d, hyper)
        return agent, {
            **{f"worker/{k}": v for k, v in w_metrics.items()},
            **{f"manager/{k}": v for k, v in m_metrics.items()},
            "mdn/nll": nll,
        }

    # ------------------------------------------------------------------ acting
    def dispersion_of(agent: Agent, obs, subgoal, key, hyper):
        params = mdn.apply(agent.mdn.params, cd.mdn_input(obs, subgoal))
        keys = jax.random.split(key, obs.shape[0])
        psi_all = jax.vmap(
            lambda p, g, k: cd.dispersion_all(p, g, k, hyper.cvar_alpha, config.cvar_samples)
        )(params, subgoal, keys)
        return cd.select_dispersion(psi_all, hyper.dispersion)

    def manager_act(agent: Agent, obs, goal, key, noise):
        subgoal = manager_nets.act(agent.manager.actor_params, hi.manager_observation(obs, goal))
        noisy = explore(key, subgoal, noise, subgoal_scale)
        return jnp.where(noise > 0, noisy, subgoal)

    def worker_act(agent: Agent, obs, subgoal, key, noise):
        action = worker_nets.act(agent.worker.actor_params, hi.worker_observation(obs, subgoal))
        noisy = explore(key, action, noise, worker_nets.action_scale)
        return jnp.where(noise > 0, noisy, action)

    def worker_steps(agent, env_state, subgoal, key, noise, last_period):
        """c worker steps from ``env_state`` towards ``subgoal`` (h rolls it)."""

        def step(carry, xs):
            env_state, subgoal = carry
            k, i = xs
            obs = env_state.obs
            action = jax.vmap(worker_act, in_axes=(None, 0, 0, 0, None))(
                agent, obs, subgoal, jax.random.split(k, n), noise
            )
            next_state = jax.vmap(env.step)(env_state, action)
            next_obs = next_state.obs
            next_subgoal = hi.subgoal_transition(obs[:, :gd], subgoal, next_obs[:, :gd])
            terminal = jnp.where(
                jnp.logical_and(last_period, i == c - 1) & (not truncation), 1.0, 0.0
            ) * jnp.ones(n)
            transition = TD3Batch(
                obs=hi.worker_observation(obs, subgoal), action=action,
                reward=hi.worker_reward(obs[:, :gd], subgoal, next_obs[:, :gd]),
                next_obs=hi.worker_observation(next_obs, next_subgoal), terminal=terminal,
            )
            contacts = next_state.metrics.get("contacts", jnp.zeros(n))
            failed = next_state.metrics.get("physics_failed", jnp.zeros(n))
            out = (transition, obs, action, next_state.reward, next_state.metrics["distance"],
                   contacts, failed)
            return (next_state, next_subgoal), out

        keys = jax.random.split(key, c)
        (env_state, _), out = jax.lax.scan(step, (env_state, subgoal), (keys, jnp.arange(c)))
        return env_state, out

    warmup = max(config.learning_starts, config.batch_size, config.worker_batch())

    # ------------------------------------------------------------------ one episode
    def episode(carry, xs, hyper: HyperArrays, epoch_index, buffer_start_step):
        ts: TrainState = carry
        episode_in_epoch = xs
        global_episode = epoch_index * config.episodes_per_epoch + episode_in_epoch
        key, k_reset, k_ep = jax.random.split(ts.key, 3)
        env_state = jax.vmap(env.reset)(jax.random.split(k_reset, n))

        def period(carry, m):
            ts, env_state, phi_prev, key = carry
            key, k_g, k_w, k_psi, k_learn = jax.random.split(key, 5)
            agent = ts.agent
            obs0, goal = env_state.obs, env_state.info["goal"]
            subgoal = jax.vmap(manager_act, in_axes=(None, 0, 0, 0, None))(
                agent, obs0, goal, jax.random.split(k_g, n), hyper.manager_noise
            )
            last = m == periods - 1
            env_state, (w_tr, obs_seq, act_seq, r_ext, dist, contacts, failed) = worker_steps(
                agent, env_state, subgoal, k_w, hyper.worker_noise, last
            )
            steps_after = global_episode * steps_per_episode + (m + 1) * c * n
            # S3 potential (paper Alg. 1): Phi_t from the MDN at (s_{t-c}, g_{t-c}).
            psi = dispersion_of(agent, obs0, subgoal, k_psi, hyper)
            beta = cd.beta_schedule(
                steps_after, hyper.beta, hyper.beta_warmup_steps, config.beta_schedule
            )
            phi = cd.potential(beta, psi)
            shaping = cd.shaped_reward(
                jnp.zeros_like(phi), phi, phi_prev, hyper.manager_discount, hyper.shaping_gamma,
                hyper.shaping,
            )
            extrinsic = hyper.manager_reward_scale * r_ext.sum(0)
            manager_tr = ManagerItem(
                obs=obs0, goal=goal, subgoal=subgoal, reward=extrinsic + shaping,
                next_obs=env_state.obs,
                terminal=jnp.full(n, jnp.where(last & (not truncation), 1.0, 0.0)),
                obs_seq=jnp.swapaxes(obs_seq, 0, 1), action_seq=jnp.swapaxes(act_seq, 0, 1),
            )
            worker_buffer = replay_add(
                ts.worker_buffer, jax.tree.map(lambda x: x.reshape((c * n,) + x.shape[2:]), w_tr)
            )
            manager_buffer = replay_add(ts.manager_buffer, manager_tr)
            update_count = global_episode * periods + m
            # Unbatched under vmap (no buffer size in it), so this stays a real cond and
            # the actor-delay conds inside it are not turned into selects.
            learning = steps_after - buffer_start_step >= warmup
            agent, learn_metrics = jax.lax.cond(
                learning,
                lambda a: learn(a, (worker_buffer, manager_buffer), k_learn, hyper, update_count),
                lambda a: (a, jax.tree.map(jnp.zeros_like, learn_metrics_shape())),
                agent,
            )
            ts = ts.replace(agent=agent, worker_buffer=worker_buffer, manager_buffer=manager_buffer)
            metrics = {
                **learn_metrics,
                "s3/dispersion": psi.mean(),
                "s3/shaping": shaping.mean(),
                # the signed mean telescopes under PBRS; the size of single periods' terms
                "s3/shaping_abs": jnp.abs(shaping).mean(),
                "manager/extrinsic": extrinsic.mean(),
                "worker/reward": w_tr.reward.mean(),
                "learning": learning.astype(jnp.float32),
            }
            if contact_cap is not None:
                metrics["env/at_contact_cap"] = (contacts >= contact_cap).mean()
            if "physics_failed" in env_state.metrics:
                # share of env steps whose diverged physics the env undid (ant_maze.py)
                metrics["env/physics_failed"] = failed.mean()
            positions = jnp.concatenate([obs_seq[:, :, :gd], env_state.obs[None, :, :gd]], 0)
            return (ts, env_state, phi, key), (metrics, dist, positions[:-1])

        (ts, env_state, _, _), (metrics, dist, positions) = jax.lax.scan(
            period, (ts, env_state, jnp.zeros(n), k_ep), jnp.arange(periods)
        )
        # dist [periods, c, n]; positions [periods, c, n, gd] (s_0 .. s_{T-1})
        dist = dist.reshape(T, n)
        trajectories = jnp.swapaxes(positions.reshape(T, n, gd), 0, 1)
        agent = ts.agent
        cells = grid.cell_index(trajectories[..., :2])
        matrix, visited = adj.update_adjacency(
            agent.adjacency.matrix, agent.adjacency.visited, cells, config.adjacency_k
        )
        states_before = global_episode * steps_per_episode
        states_after = states_before + steps_per_episode
        retrain = (states_after // config.adjacency_every) > (states_before // config.adjacency_every)
        adjacency = agent.adjacency.replace(matrix=matrix, visited=visited)
        key, k_adj = jax.random.split(key)
        adjacency, adj_loss = jax.lax.cond(
            retrain & (config.adjacency_train_steps > 0),
            lambda s: adj.train_embedding(
                s, grid, k_adj, config.adjacency_train_steps, config.adjacency_batch,
                hyper.adjacency_lr,
            ),
            lambda s: (s, jnp.zeros(())),
            adjacency,
        )
        ts = ts.replace(
            agent=agent.replace(adjacency=adjacency), key=key,
            env_steps=ts.env_steps + steps_per_episode,
        )
        success = (dist < env.success_radius)
        ep_metrics = {
            **jax.tree.map(jnp.mean, metrics),
            "train/success_any": jnp.any(success, axis=0).mean(),
            "train/success_final": success[-1].mean(),
            "train/final_distance": dist[-1].mean(),
            # ants on their back at the episode's end (the Ant tasks report ``upright``)
            **({"train/flipped_final": (env_state.metrics["upright"] < 0).mean()}
               if "upright" in env_state.metrics else {}),
            "adjacency/loss": adj_loss,
            "adjacency/retrained": retrain.astype(jnp.float32),
            "adjacency/visited_cells": visited.sum().astype(jnp.float32),
        }
        return ts, ep_metrics

    @functools.cache
    def learn_metrics_shape():
        """Shapes of the learning metrics, for the not-yet-learning branch of the cond.

        Traced at the first epoch trace and kept: a trainer that only loads, evaluates
        or sizes a run never pays for tracing ``init`` and ``learn`` here.
        """
        def probe(key):
            ts = init(key, None)
            hyper = hyper_arrays(Hyper())
            return learn(ts.agent, (ts.worker_buffer, ts.manager_buffer), key, hyper, 0)[1]

        return jax.eval_shape(probe, jax.ShapeDtypeStruct((2,), jnp.uint32))

    def epoch(ts: TrainState, hyper: HyperArrays, epoch_index,
              buffer_start_step=0) -> tuple[TrainState, dict]:
        """One epoch for one member. ``epoch_index`` must be unbatched under vmap.

        ``buffer_start_step`` (unbatched) is the env step at which the replay buffers
        began to fill: 0, or where a run resumed without its buffers restarted them.
        Updates begin ``learning_starts`` env steps after it.
        """
        ts, metrics = jax.lax.scan(
            lambda carry, e: episode(carry, e, hyper, epoch_index, buffer_start_step),
            ts, jnp.arange(config.episodes_per_epoch),
        )
        metrics = jax.tree.map(jnp.mean, metrics)
        metrics["env_steps"] = ts.env_steps.astype(jnp.float32)
        finite = [jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(ts.agent)
                  if jnp.issubdtype(x.dtype, jnp.floating)]
        metrics["health/params_finite"] = jnp.all(jnp.stack(finite)).astype(jnp.float32)
        return ts, metrics

    # ------------------------------------------------------------------ evaluation
    def evaluate(agent: Agent, key: jnp.ndarray, hyper: HyperArrays) -> tuple[dict, dict]:
        """Deterministic policies on ``num_eval_episodes`` parallel episodes at the eval goal.

        Returns (metrics, trajectory). Success by both protocols: *any-step* (distance
        < radius at any of the T steps) and *final-step* (at step T). ``steps_to_finish``
        is the first step at which the goal is reached, T for episodes that never reach
        it (the paper's Fig. 4 average). Where the env reports ``upright`` (the Ant
        tasks), ``flipped_final`` is the share of episodes that end with the torso on
        its back, an ant that can no longer walk, and the trajectory keeps it per step.
        """
        del hyper
        e = config.num_eval_episodes
        states = jax.vmap(env.reset)(jax.random.split(key, e))
        states = jax.vmap(env.with_goal, in_axes=(0, None))(states, env.eval_goal)
        dummy_keys = jax.random.split(key, e)  # policies are deterministic (noise 0)
        upright_known = "upright" in states.metrics

        def upright(s):
            return s.metrics["upright"] if upright_known else jnp.ones(e)

        def contacts(s):
            return s.metrics.get("contacts", jnp.zeros(e))

        def period(env_state, _):
            obs0, goal = env_state.obs, env_state.info["goal"]
            subgoal = jax.vmap(manager_act, in_axes=(None, 0, 0, 0, None))(
                agent, obs0, goal, dummy_keys, 0.0
            )

            def step(carry, _):
                s, g = carry
                action = jax.vmap(worker_act, in_axes=(None, 0, 0, 0, None))(
                    agent, s.obs, g, dummy_keys, 0.0
                )
                s2 = jax.vmap(env.step)(s, action)
                g2 = hi.subgoal_transition(s.obs[:, :gd], g, s2.obs[:, :gd])
                failed = s2.metrics.get("physics_failed", jnp.zeros(e))
                return (s2, g2), (s2.metrics["distance"], s2.obs[:, :gd], upright(s2),
                                  contacts(s2), failed)

            (env_state, _), (dist, pos, up, con, failed) = jax.lax.scan(
                step, (env_state, subgoal), None, length=c)
            return env_state, (dist, pos, up, con, failed, obs0, subgoal)

        _, (dist, pos, up, con, failed, obs_m, subgoals) = jax.lax.scan(
            period, states, None, length=periods)
        starts = obs_m[..., :gd]
        targets = starts + subgoals
        dist = dist.reshape(T, e)
        success = dist < env.success_radius
        reached = jnp.any(success, axis=0)
        first = jnp.where(reached, jnp.argmax(success, axis=0) + 1, T)
        metrics = {
            "eval/success_any": reached.mean(),
            "eval/success_final": success[-1].mean(),
            "eval/final_distance": dist[-1].mean(),
            "eval/steps_to_finish": first.astype(jnp.float32).mean(),
        }
        up = up.reshape(T, e)
        if upright_known:
            metrics["eval/flipped_final"] = (up[-1] < 0).mean()
        if contact_cap is not None:
            metrics["eval/max_contacts"] = con.max()
            metrics["eval/at_contact_cap"] = (con >= contact_cap).mean()
        if "physics_failed" in states.metrics:
            metrics["eval/physics_failed"] = failed.mean()
        trajectory = {
            "positions": jnp.swapaxes(pos.reshape(T, e, gd), 0, 1),
            "subgoal_starts": jnp.swapaxes(starts, 0, 1),
            "subgoal_targets": jnp.swapaxes(targets, 0, 1),
            "subgoal_obs": jnp.swapaxes(obs_m, 0, 1),  # full s_t at manager steps (MDN input)
            "subgoals": jnp.swapaxes(subgoals, 0, 1),  # relative g_t
        }
        if upright_known:
            trajectory["upright"] = jnp.swapaxes(up, 0, 1)  # [E, T]
        return metrics, trajectory

    def train(key: jnp.ndarray, hyper: HyperArrays):
        """A whole run as one scan over epochs (PureJaxRL style; no evaluation/logging)."""
        ts = init(key, hyper)
        ts, metrics = jax.lax.scan(
            lambda s, k: epoch(s, hyper, k), ts, jnp.arange(config.num_epochs(T))
        )
        return ts, metrics

    init_population = jax.jit(jax.vmap(init))

    def population_epoch(ts, hyper, epoch_index, buffer_start_step=0):
        return jax.vmap(epoch, in_axes=(0, 0, None, None))(ts, hyper, epoch_index,
                                                            buffer_start_step)

    # Called without buffer_start_step, 0 is compiled in; run.py passes it only after a
    # resume without buffers, so every other caller shares one program.
    epoch_population = jax.jit(population_epoch, donate_argnums=0)
    evaluate_population = jax.jit(jax.vmap(lambda ts, k, h: evaluate(ts.agent, k, h)))
    return Trainer(
        config=config, env=env, manager_nets=manager_nets, worker_nets=worker_nets, mdn=mdn,
        grid=grid, init=init, epoch=epoch, evaluate=evaluate, train=train,
        init_population=init_population, epoch_population=epoch_population,
        evaluate_population=evaluate_population,
        update_worker=update_worker, update_manager=update_manager, update_mdn=update_mdn,
    )

