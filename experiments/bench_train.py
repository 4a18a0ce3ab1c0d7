"""Full training-loop throughput against env-only rollouts at the same batch.

For each (env, members P, envs per member N, worker UTD) it compiles one population
epoch (1 episode = 500 steps of P*N envs with every update inside), times the second
epoch, and in the same run times a random-action rollout of the same P*N envs (the
learning overhead ratio). Two UTDs at the same shape give the cost of one worker
gradient step by difference, from which a 5M-step run at the SPEC UTD is extrapolated
(labelled as such). Prints a markdown table; writes it to --out.

    python experiments/bench_train.py --envs antpush --members 1,15 --num-envs 256 \
        --worker-utd 0.01,0.04

``--set FIELD=VALUE`` (repeatable, YAML values) sets a ``TrainConfig`` field for every
row, e.g. ``--set worker_batch_size=640 --set 'env_overrides={iterations: 4}'``.

``--parts`` also times, per row, each piece of the epoch compiled on its own for all
members at once, one epoch's worth of calls on the trained state: the worker's gradient
steps (and the replay sampling inside them alone), the manager's (off-policy correction
included), the MDN's, and one evaluation. The epoch less physics and these is the rest
(acting, dispersion, buffer inserts, adjacency). Parts timed apart need not add up to the
fused epoch exactly.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import time

import jax
import jax.numpy as jnp

from s3jax.config import TrainConfig, algorithm_hyper, stack_hypers
from s3jax.replay import replay_sample
from s3jax.sweep import apply_overrides, parse_sweep
from s3jax.train import make_train

ALGOS = ("hiro", "hrac", "s3")


def peak_gib() -> float:
    stats = jax.devices()[0].memory_stats() or {}
    return stats.get("peak_bytes_in_use", 0) / 2**30


def env_rollout_s(env, batch: int, steps: int) -> float:
    def one(key):
        state = env.reset(key)

        def body(s, k):
            a = jax.random.uniform(k, (env.action_size,), minval=-env.action_limit,
                                   maxval=env.action_limit)
            return env.step(s, a), ()

        state, _ = jax.lax.scan(body, state, jax.random.split(key, steps))
        return state.obs

    fn = jax.jit(jax.vmap(one))
    keys = jax.random.split(jax.random.PRNGKey(0), batch)
    jax.block_until_ready(fn(keys))
    t0 = time.perf_counter()
    jax.block_until_ready(fn(jax.random.split(jax.random.PRNGKey(1), batch)))
    return time.perf_counter() - t0


def timed(fn, *args) -> float:
    """Seconds of the second call (the first compiles)."""
    jax.block_until_ready(fn(*args))
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    return time.perf_counter() - t0


def parts_s(trainer, state, hypers) -> dict[str, float]:
    """Seconds for one epoch's worth (T / c calls) of each learning step, and for one
    evaluation, each compiled on its own, for every member at once."""
    config = trainer.config
    periods = trainer.env.episode_length // config.manager_period

    def per_epoch(step, start):
        """``step(carry, ts, key, hyper) -> carry`` scanned over the epoch's periods."""
        def member(ts, key, hyper):
            body = lambda c, k: (step(c, ts, k, hyper), ())  # noqa: E731
            return jax.lax.scan(body, start(ts), jax.random.split(key, periods))[0]
        return jax.jit(jax.vmap(member))

    def sample_only(total, ts, key, hyper):
        """The worker's replay draws of one period, summed so they cannot be elided."""
        def one(acc, k):
            batch = replay_sample(ts.worker_buffer, k, config.worker_batch())
            return acc + sum(jnp.sum(x) for x in jax.tree.leaves(batch)), ()
        keys = jax.random.split(key, config.worker_updates_per_period())
        return jax.lax.scan(one, total, keys)[0]

    agent = lambda ts: ts.agent  # noqa: E731
    steps = {
        "worker": (lambda a, ts, k, h: trainer.update_worker(a, ts.worker_buffer, k, h, 0)[0],
                   agent),
        "worker sampling": (sample_only, lambda ts: jnp.zeros(())),
        "manager": (lambda a, ts, k, h: trainer.update_manager(a, ts.manager_buffer, k, h, 0)[0],
                    agent),
        "mdn": (lambda a, ts, k, h: trainer.update_mdn(a, ts.manager_buffer, k, h)[0], agent),
    }
    members = jax.tree.leaves(hypers)[0].shape[0]
    keys = jax.random.split(jax.random.PRNGKey(2), members)
    out = {}
    for name, (step, start) in steps.items():
        out[name] = timed(per_epoch(step, start), state, keys, hypers)
        print(f"  part {name}: {out[name]:.2f} s per epoch", flush=True)  # survives a timeout
    out["evaluation"] = timed(trainer.evaluate_population, state, keys, hypers)
    print(f"  part evaluation: {out['evaluation']:.2f} s", flush=True)
    return out


def bench(env_name: str, members: int, num_envs: int, worker_utd: float, base: TrainConfig,
          parts: bool = False):
    config = dataclasses.replace(
        base, env=env_name, num_envs=num_envs, worker_updates_per_step=worker_utd,
        total_env_steps=10 * 500 * num_envs, hidden=base.hidden,
    )
    trainer = make_train(config)
    hypers = stack_hypers([algorithm_hyper(ALGOS[i % 3]) for i in range(members)])
    keys = jnp.stack([jax.random.PRNGKey(i) for i in range(members)])
    state = trainer.init_population(keys, hypers)
    t0 = time.perf_counter()
    state, m = trainer.epoch_population(state, hypers, 0)
    jax.block_until_ready(m)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    state, m = trainer.epoch_population(state, hypers, 1)
    jax.block_until_ready(m)
    epoch_s = time.perf_counter() - t0
    steps = trainer.steps_per_epoch * members
    print(f"{env_name} P={members} N={num_envs} utd={worker_utd}: compile+first epoch "
          f"{first:.1f} s, epoch {epoch_s:.2f} s, {steps / epoch_s:,.0f} env steps/s, peak "
          f"{peak_gib():.2f} GiB", flush=True)
    rollout = env_rollout_s(trainer.env, members * num_envs, trainer.env.episode_length)
    print(f"  physics alone (env-only rollout of {members * num_envs} envs): {rollout:.2f} s",
          flush=True)
    split = parts_s(trainer, state, hypers) if parts else {}
    return {
        "parts": split,
        "env": env_name, "P": members, "N": num_envs, "utd": worker_utd,
        "T": trainer.env.episode_length,
        "worker_steps": config.worker_updates_per_period() * trainer.env.episode_length
        // config.manager_period,
        "compile_s": first - epoch_s, "epoch_s": epoch_s, "steps_per_s": steps / epoch_s,
        "env_only_s": rollout, "overhead": epoch_s / rollout, "peak_gib": peak_gib(),
    }


def parts_table(r: dict, eval_episodes: int) -> list[str]:
    """The markdown lines of one row's ``--parts`` profile.

    The rest (acting, dispersion, inserts, adjacency) is the epoch less physics and the
    update parts. Parts compiled apart can add up to more than the fused epoch, where
    XLA overlaps or fuses them; then the rest is not measurable by subtraction and the
    table says so instead of printing a negative time.
    """
    q = r["parts"]
    measured = r["env_only_s"] + q["worker"] + q["manager"] + q["mdn"]
    rest = r["epoch_s"] - measured
    pieces = [
        ("physics (env-only rollout)", r["env_only_s"]),
        ("worker gradient steps, sampling included", q["worker"]),
        ("  of which replay sampling alone", q["worker sampling"]),
        ("manager gradient steps, off-policy correction included", q["manager"]),
        ("MDN gradient steps", q["mdn"]),
    ]
    lines = [
        f"\n{r['env']} P={r['P']} N={r['N']} worker UTD {r['utd']:g}: the epoch's parts, "
        "each compiled apart, all members at once",
        "",
        "| part | s per epoch | share of the epoch |",
        "|---|---|---|",
        *(f"| {name} | {sec:.2f} | {sec / r['epoch_s']:.0%} |" for name, sec in pieces),
    ]
    name = "the rest: acting, dispersion, inserts, adjacency (epoch less the above)"
    if rest >= 0:
        lines.append(f"| {name} | {rest:.2f} | {rest / r['epoch_s']:.0%} |")
    else:
        lines.append(
            f"| {name} | not measurable: the parts apart sum to {measured:.2f} s, "
            f"{-rest:.2f} s more than the fused epoch | |"
        )
    lines.append(f"| one evaluation ({eval_episodes} episodes per member) | "
                 f"{q['evaluation']:.2f} | (per evaluation) |")
    return lines


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", default="antmaze,antpush,antfall")
    p.add_argument("--members", default="1,15")
    p.add_argument("--num-envs", default="256")
    p.add_argument("--worker-utd", default="0.01,0.04")
    p.add_argument("--batch-size", type=int, default=128)
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="a TrainConfig field for every row (YAML value); repeatable")
    p.add_argument("--parts", action="store_true",
                   help="also time each learning step and an evaluation apart")
    p.add_argument("--out", default=None, help="also write the table here")
    a = p.parse_args()
    base = TrainConfig(batch_size=a.batch_size, learning_starts=0)
    if a.set:  # validated and converted as a sweep file's config section would be
        spec = apply_overrides({}, [f"config.{s}" for s in a.set])
        base = parse_sweep(spec, base)[0].config
    rows = []
    for env_name in a.envs.split(","):
        for members in [int(x) for x in a.members.split(",")]:
            for n in [int(x) for x in a.num_envs.split(",")]:
                for utd in [float(x) for x in a.worker_utd.split(",")]:
                    r = bench(env_name, members, n, utd, base, parts=a.parts)
                    rows.append(r)
                    print(r, flush=True)
    dev = jax.devices()[0]
    lines = [
        f"{datetime.date.today()}, {dev.platform} ({dev.device_kind}), jax {jax.__version__}, "
        f"batch {a.batch_size}, worker batch {base.worker_batch()}, manager and MDN "
        f"{base.manager_updates_per_step:g} / {base.mdn_updates_per_step:g} steps per manager "
        f"transition" + (f"; --set {' '.join(a.set)}" if a.set else ""),
        "",
        "| env | P | N/member | worker UTD | worker steps/episode | compile s | epoch s "
        "| env steps/s (all members) | env-only s | overhead | peak GiB |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['env']} | {r['P']} | {r['N']} | {r['utd']:g} | {r['worker_steps']} | "
            f"{r['compile_s']:.0f} | {r['epoch_s']:.2f} | {r['steps_per_s']:,.0f} | "
            f"{r['env_only_s']:.2f} | {r['overhead']:.1f}x | {r['peak_gib']:.1f} |"
        )
    for r in rows:
        if r["parts"]:
            lines += parts_table(r, base.num_eval_episodes)
    # Cost of one worker gradient step, from two UTDs at the same shape.
    for i in range(len(rows) - 1):
        a_, b_ = rows[i], rows[i + 1]
        if (a_["env"], a_["P"], a_["N"]) == (b_["env"], b_["P"], b_["N"]) and b_["utd"] > a_["utd"]:
            per = (b_["epoch_s"] - a_["epoch_s"]) / (b_["worker_steps"] - a_["worker_steps"])
            rest = a_["epoch_s"] - per * a_["worker_steps"]
            episodes = 5_000_000 / (a_["T"] * a_["N"])
            spec = episodes * (rest + per * a_["T"] * a_["N"])
            lines.append(
                f"\n{a_['env']} P={a_['P']} N={a_['N']}: {per * 1e6:.0f} us per worker gradient "
                f"step (all members at once); extrapolated 5M steps/member at SPEC UTD 1: "
                f"{spec / 60:.1f} min; at UTD {a_['utd']:g}: {episodes * a_['epoch_s'] / 60:.1f} min"
            )
    text = "\n".join(lines) + "\n"
    print(text)
    if a.out is not None:
        with open(a.out, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
