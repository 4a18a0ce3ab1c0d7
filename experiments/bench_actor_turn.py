"""Worker TD3 steps with the actor's turn traced (a ``cond`` per step) against static.

Isolates the change of 2026-12-15 (``td3_update`` with a Python-bool ``update_actor``):
the same scan of worker gradient steps, every member at once, on one fixed batch, once
with ``update_actor=(i % 1) == 0`` (traced: XLA keeps a conditional in every step) and
once with ``update_actor=True`` (static: no conditional). Both run in one process, so
the two rows come from the same card. On an H100 (2026-12-15) they took the same time,
827 and 830 us a step (``docs/benchmarks.md``).

    python experiments/bench_actor_turn.py --env antfall --members 15 --batch 640 --steps 256
"""

import argparse
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp

if __package__ in (None, ""):  # run as a file: import this checkout's packages
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from experiments.profile_updates import best_of
from s3jax.config import TrainConfig
from s3jax.td3 import TD3Batch, TD3Hyper, td3_update
from s3jax.train import make_train


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="antfall")
    p.add_argument("--members", type=int, default=15)
    p.add_argument("--batch", type=int, default=640)
    p.add_argument("--steps", type=int, default=256)
    p.add_argument("--repeats", type=int, default=3)
    a = p.parse_args()
    nets = make_train(TrainConfig(env=a.env, num_envs=1)).worker_nets
    k = jax.random.split(jax.random.PRNGKey(0), 6)
    batch = TD3Batch(
        obs=jax.random.normal(k[0], (a.batch, nets.obs_size)),
        action=jax.random.uniform(k[1], (a.batch, nets.action_size), minval=-1) * nets.scale,
        reward=jax.random.normal(k[2], (a.batch,)),
        next_obs=jax.random.normal(k[3], (a.batch, nets.obs_size)),
        terminal=jnp.zeros(a.batch),
    )
    states = jax.vmap(nets.init)(jax.random.split(k[4], a.members))
    keys = jax.random.split(k[5], a.members)
    hp = TD3Hyper.default()

    def program(static: bool):
        def member(state, key):
            def one(s, xs):
                kk, i = xs
                s, m = td3_update(nets, s, batch, kk, hp, True if static else (i % 1) == 0)
                return s, m["critic_loss"]
            xs = (jax.random.split(key, a.steps), jnp.arange(a.steps))
            return jax.lax.scan(one, state, xs)
        return jax.jit(jax.vmap(member))

    dev = jax.devices()[0]
    print(f"{time.strftime('%Y-%m-%d %H:%M', time.gmtime())} UTC, {dev.device_kind}, "
          f"jax {jax.__version__}, {a.env} worker nets, {a.members} members, batch {a.batch}, "
          f"{a.steps} steps a call, best of {a.repeats}", flush=True)
    print("| update_actor | compile + first call s | s per call | us per gradient step |")
    print("|---|---|---|---|", flush=True)
    for static in (False, True):
        first, best = best_of(program(static), (states, keys), a.repeats)
        label = "static True (no cond)" if static else "traced (i % 1) == 0 (cond)"
        print(f"| {label} | {first:.1f} | {best:.3f} | {best / a.steps * 1e6:.0f} |", flush=True)


if __name__ == "__main__":
    main()
