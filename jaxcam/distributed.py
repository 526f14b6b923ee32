"""Environments spread over several devices with JAX's own sharding (issue: multi-GPU scaling).

One device mesh with a single axis, ``"envs"``: every array whose leading axis is the batch of
environments (env states, observations, rollouts, PPO's running statistics, evaluation
episodes and keys) is split along it with a ``NamedSharding``; everything else (network
weights, optimiser state, scene and episode banks) is replicated. The jitted training chunk and
the evaluation sweep are the same functions as on one device: XLA's SPMD partitioner runs each
device's share of the envs and inserts the all-reduce that averages the gradients (the loss is
a mean over the sharded batch). On one device nothing changes.

Several hosts: call ``initialize()`` first on every host (``jax.distributed.initialize``,
reading the coordinator address and process ids from the arguments or from JAX's environment
variables); ``jax.devices()`` then lists every host's devices and the mesh spans them all.
"""

from __future__ import annotations

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

AXIS = "envs"


def initialize(coordinator_address: str | None = None, num_processes: int | None = None,
               process_id: int | None = None) -> None:
    """Join a multi-host run (a no-op for one process)."""
    if coordinator_address is None and num_processes in (None, 1):
        return
    jax.distributed.initialize(coordinator_address=coordinator_address, num_processes=num_processes,
                               process_id=process_id)


def make_mesh(num_devices: int | None = None) -> Mesh:
    """A 1-D mesh over the first ``num_devices`` devices (default: all of them)."""
    devices = jax.devices()
    if num_devices is None:
        num_devices = len(devices)
    if not 1 <= num_devices <= len(devices):
        raise ValueError(f"--devices must be in [1, {len(devices)}] (the devices JAX sees: "
                         f"{len(devices)} x {devices[0].platform}), got {num_devices}")
    return Mesh(np.asarray(devices[:num_devices]), (AXIS,))


def check_divisible(count: int, mesh: Mesh, what: str) -> None:
    devices = mesh.devices.size
    if count % devices:
        raise ValueError(f"{what} ({count}) must be a multiple of the number of devices ({devices}) so each gets "
                         f"the same share; use {max(devices, count // devices * devices)}")


def shard_batch(tree, mesh: Mesh, axis: int = 0):
    """Every array leaf of ``tree`` split along its batch axis ``axis`` (default: the leading one) over the mesh."""
    split = NamedSharding(mesh, PartitionSpec(*[None] * axis, AXIS))
    return jax.tree_util.tree_map(lambda leaf: jax.device_put(leaf, split) if hasattr(leaf, "shape") else leaf, tree)


def replicate(tree, mesh: Mesh):
    """Every array leaf of ``tree`` copied to every device of the mesh."""
    replicated = NamedSharding(mesh, PartitionSpec())
    return jax.tree_util.tree_map(lambda leaf: jax.device_put(leaf, replicated) if hasattr(leaf, "shape") else leaf,
                                  tree)


def shard_runner_state(runner_state, mesh: Mesh, seed_axis: bool = False):
    """PPO's runner state on the mesh: the per-env parts split, weights and optimiser replicated.
    ``seed_axis``: every leaf has a leading seed axis (``ppo.Trainer.pure_init_seeds``), the envs come second."""
    env_axis = 1 if seed_axis else 0

    def split(tree):
        return shard_batch(tree, mesh, env_axis)

    return runner_state.replace(
        params=replicate(runner_state.params, mesh), opt_state=replicate(runner_state.opt_state, mesh),
        key=replicate(runner_state.key, mesh), update_index=replicate(runner_state.update_index, mesh),
        env_state=split(runner_state.env_state), observation=split(runner_state.observation),
        hidden=split(runner_state.hidden), episode_start=split(runner_state.episode_start),
        episode_return=split(runner_state.episode_return), episode_length=split(runner_state.episode_length),
    )
