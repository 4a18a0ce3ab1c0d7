"""``s3jax.load(path)``: a trained run, ready to call from notebooks and scripts."""

from __future__ import annotations

import dataclasses
import numbers
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp

from s3jax import coarse_dynamics as cd
from s3jax import hierarchy as hi
from s3jax.checkpoint import (
    RunCheckpointer,
    config_from_record,
    read_record,
    recorded_env_overrides,
)
from s3jax.config import Hyper, TrainConfig, stack_hypers
from s3jax.sharding import abstract_population, population_mesh


@dataclasses.dataclass(frozen=True)
class LoadedRun:
    """One population member of a saved run.

    ``manager(obs, goal) -> subgoal`` and ``worker(obs, subgoal) -> action`` are the
    deterministic policies; ``mdn(obs, subgoal) -> MixtureParams`` is S3's coarse
    dynamics model (``cd.predictive_moments`` turns it into mean and covariance of the
    predicted displacement s_{t+c} - s_t). All accept batched inputs.
    """

    config: TrainConfig
    hyper: Hyper
    label: str
    epoch: int
    trainer: object
    state: object  # this member's TrainState
    manager: Callable
    worker: Callable
    mdn: Callable

    def evaluate(self, key: jnp.ndarray):
        """Deterministic evaluation episodes: (metrics, trajectory) as in training."""
        from s3jax.config import hyper_arrays

        return self.trainer.evaluate(self.state.agent, key, hyper_arrays(self.hyper))


def load(path: str | Path, member: int | str = 0, epoch: int | None = None,
         best: bool = False) -> LoadedRun:
    """Load member ``member`` (index or label) of the run in ``path`` (a run directory)."""
    from s3jax.train import make_train

    path = Path(path)
    record = read_record(path)
    config, hypers, labels = config_from_record(record)
    # the env as it trained, even where a default changed since (checkpoint.py)
    config = dataclasses.replace(config, env_overrides=recorded_env_overrides(record))
    if isinstance(member, str):
        index = labels.index(member) if member in labels else -1
    elif isinstance(member, numbers.Integral) and not isinstance(member, bool):
        index = int(member)
    else:
        index = -1
    if not 0 <= index < len(labels):
        raise ValueError(
            f"member {member!r} not in this run; members (index: label): "
            + ", ".join(f"{i}: {lab}" for i, lab in enumerate(labels))
        )
    trainer = make_train(config)
    hyper = stack_hypers(hypers)
    keys = jnp.stack([jax.random.PRNGKey(0)] * len(labels))
    # Restore onto this process's first device, whatever mesh the run was saved from
    # (a checkpoint written by a multi-device run then loads on one device).
    template = abstract_population(jax.eval_shape(trainer.init_population, keys, hyper),
                                   population_mesh(jax.devices()[:1]))
    ckpt = RunCheckpointer(path)
    # the replay buffers (GBs for a 15-member run) are not needed to act: not read
    epoch, state = ckpt.restore(template, epoch=epoch, best=best, buffers=False)
    ckpt.close()
    member_state = jax.tree.map(lambda x: x[index], state)
    agent = member_state.agent

    def manager(obs, goal):
        return trainer.manager_nets.act(agent.manager.actor_params,
                                        hi.manager_observation(obs, goal))

    def worker(obs, subgoal):
        return trainer.worker_nets.act(agent.worker.actor_params,
                                       hi.worker_observation(obs, subgoal))

    def mdn(obs, subgoal):
        return trainer.mdn.apply(agent.mdn.params, cd.mdn_input(obs, subgoal))

    return LoadedRun(config=config, hyper=hypers[index], label=labels[index], epoch=epoch,
                     trainer=trainer, state=member_state, manager=jax.jit(manager),
                     worker=jax.jit(worker), mdn=jax.jit(mdn))

