"""Environments spread over several devices with JAX's own sharding (issue: multi-GPU scaling).

One device mesh with a single axis, ``"envs"``: every array whose leading axis is the batch of
environments (env states, observations, rollouts, PPO's running statistics, evaluation
episodes and keys) is split along it with a ``NamedSharding``; everything else (network
weights, optimiser state, scene and episode banks) is replicated. The jitted training chunk and
the evaluation sweep are the same functions as on one device: XLA's SPMD partitioner runs each
device's share of the envs and inserts the all-reduce that averages the gradients (the loss is
a mean over the sharded batch). On one device nothing changes.

The env step itself runs on each device's share alone (``per_device``, ``PerDeviceEnv``: a
``shard_map`` with no communication). Left to the partitioner, the step's own cross-batch
operations (``geodesic.active_only`` sorts the batch to run only the unsettled fields) made it
gather the batch: on the 2-core CPU with its two cores as two devices
(``XLA_FLAGS=--xla_force_host_platform_device_count=2``), the partitioned step at 256 envs ran 0.83x
one device's, the per-device step 1.2-1.3x (docs/design/performance.md, "Both cores as two devices").

Several hosts: call ``initialize()`` first on every host (``jax.distributed.initialize``,
reading the coordinator address and process ids from the arguments or from JAX's environment
variables); ``jax.devices()`` then lists every host's devices and the mesh spans them all.
"""

from __future__ import annotations

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

try:  # jax >= 0.7
    from jax import shard_map as _shard_map
except ImportError:  # pragma: no cover - older jax (the device machine's may be)
    from jax.experimental.shard_map import shard_map as _shard_map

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


def per_device(function, mesh: Mesh, batched):
    """``function`` run on each device's share of the batch alone (a ``shard_map``, no communication).

    ``batched``: per positional argument, whether it is split along its leading (batch) axis or
    replicated; every output is split along its leading axis, each device's share in device order,
    so a function whose outputs are per-env in the order of its inputs returns them in the same order."""
    in_specs = tuple(PartitionSpec(AXIS) if split else PartitionSpec() for split in batched)
    options = {"mesh": mesh, "in_specs": in_specs, "out_specs": PartitionSpec(AXIS)}
    try:
        return _shard_map(function, **options, check_vma=False)
    except TypeError:  # pragma: no cover - older jax names the check check_rep
        return _shard_map(function, **options, check_rep=False)


class PerDeviceEnv:
    """A batched env (``reset_batch`` / ``step_batch``, as ``ppo.Trainer`` calls them) stepped on each
    device's share of its envs alone (``per_device``). ``env``: a ``buckets.BucketedEnv`` (each device
    gets the same share of every bucket, ``buckets.make_bucketed``'s ``multiple``) or a per-env env
    (``reset`` / ``step``, vmapped on each device).

    The envs' order along the batch is the devices' in turn, each its share of every bucket in bucket
    order (a bucketed env on one device orders them by bucket alone); the per-bucket states are each
    split along their own batch axis. PPO does not depend on the order."""

    def __init__(self, env, mesh: Mesh):
        from jaxcam.buckets import BucketedEnv  # buckets imports nothing of this module's

        self.env, self.mesh = env, mesh
        devices = mesh.devices.size
        self.bucket_counts = env.num_envs if isinstance(env, BucketedEnv) else None
        if isinstance(env, BucketedEnv):
            for count in env.num_envs:
                check_divisible(count, mesh, "each bucket's envs")
            local = BucketedEnv(env.env, tuple(count // devices for count in env.num_envs))
            reset, step = local.reset_batch, local.step_batch
        else:
            reset = jax.vmap(env.reset, in_axes=(0, None))
            step = jax.vmap(env.step, in_axes=(0, 0, 0, None))
        self._reset = per_device(reset, mesh, (True, False))
        self._step = per_device(step, mesh, (True, True, True, False))

    def order(self, num_envs: int | None = None) -> np.ndarray:
        """int[num_envs]: for each env of this batch (the devices' order), its index in the same env's batch on
        one device (bucket by bucket). A per-env env's batch keeps its order (pass its ``num_envs``)."""
        if self.bucket_counts is None and num_envs is None:
            raise ValueError("the order of a per-env env's batch needs its num_envs")
        counts = self.bucket_counts or (num_envs,)
        devices = self.mesh.devices.size
        firsts = np.cumsum((0, *counts))[:-1]
        return np.concatenate([first + device * (count // devices) + np.arange(count // devices)
                               for device in range(devices) for first, count in zip(firsts, counts, strict=True)])

    def __getattr__(self, name):  # config, action_space, total_envs, ...: the env's own
        if name == "env":  # not set yet (a copy being made): no recursion
            raise AttributeError(name)
        return getattr(self.env, name)

    def reset_batch(self, keys, params):
        return self._reset(keys, params)

    def step_batch(self, keys, states, actions, params):
        return self._step(keys, states, actions, params)
