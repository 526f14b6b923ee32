"""Size-bucketed scene banks: envs on scenes of similar size step on a grid their size (issue 15).

One padded bank makes every env pay for the largest scene: the HouseExpo train bank is
387 x 461 cells and the average scene fills 15.8 % of it. ``split_params`` cuts one padded
``EnvParams`` into a few, one per bucket of scenes of similar size
(``scenes.bucket_by_size``, an exact DP over the padded cells), each with its own static grid
shape; ``BucketedEnv`` steps each bucket's envs with the same env (MultiON or
PlannerCameraEnv; the shape comes from the params) inside one jit, and concatenates
observations, rewards and dones along the env axis, so a trainer sees one batch of envs.

What does not change:

- **Episodes.** They are sampled (or loaded) on the padded bank exactly as before (sampling
  draws cells over the whole grid, so sampling per bucket would draw other episodes) and
  then dealt to the bucket of their scene, in their original order. A scene sits at the
  top-left corner of the padded bank (padding below and right), so a bucket's grids and the
  goal distance fields are the padded ones *cropped*, not recomputed: a field never crosses
  padding (it is not navigable), so the crop is the field on the smaller grid.
- **Auto-reset stays in the bucket**: an env's params hold only its bucket's episodes, so
  ``env.reset`` draws uniformly among them. Envs are dealt to buckets in proportion to the
  buckets' episodes (largest remainder, at least one per bucket).
- **Observations** have shapes independent of the grid (the 50 x 50 egocentric crop, bins,
  colours), so the buckets' observations concatenate.

A bucket's grid is its largest scene plus ``BUCKET_MARGIN`` cells of obstacle padding,
rounded up to ``BUCKET_MULTIPLE`` (and never beyond the padded bank). The margin keeps what
the mappers can write past a scene's edge (the anticipated mapper grows 3 cells behind what
it sees) inside the grid, so the built map near the edge is the padded bank's.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxcam.env import EnvParams
from jaxcam.episodes import EpisodeBank
from jaxcam.scenes.bank import SceneBank, bucket_by_size

BUCKET_MULTIPLE = 8  # bucket grid shapes are rounded up to this many cells (as registry.BANK_MULTIPLE)
BUCKET_MARGIN = 8  # cells of obstacle padding kept right of and below a bucket's largest scene (ours)


def _round_up(value: int, multiple: int) -> int:
    return -(-value // multiple) * multiple


def scene_groups(scenes: SceneBank, num_buckets: int) -> list[tuple[int, ...]]:
    """Indices of the bank's scenes in each bucket, smallest scenes first (``bucket_by_size``)."""
    host_scenes = [scenes.scene(index) for index in range(scenes.num_scenes)]
    return [bucket.indices for bucket in bucket_by_size(host_scenes, num_buckets, BUCKET_MULTIPLE)]


def _crop_scenes(scenes: SceneBank, indices: Sequence[int], shape: tuple[int, int]) -> SceneBank:
    rows, cols = shape
    take = jnp.asarray(indices, jnp.int32)
    return SceneBank(occupancy=scenes.occupancy[take, :rows, :cols], navigable=scenes.navigable[take, :rows, :cols],
                     extent=scenes.extent[take], cell_size=scenes.cell_size,
                     names=tuple(scenes.names[i] for i in indices) if scenes.names else ())


def _crop_episodes(episodes: EpisodeBank, episode_indices: np.ndarray, local_scene: np.ndarray,
                   shape: tuple[int, int]) -> EpisodeBank:
    rows, cols = shape
    take = jnp.asarray(episode_indices, jnp.int32)
    return EpisodeBank(
        scene_index=jnp.asarray(local_scene, jnp.int32),
        start_position=episodes.start_position[take],
        start_heading=episodes.start_heading[take],
        goal_cells=episodes.goal_cells[take],
        goal_colors=episodes.goal_colors[take],
        leg_distances=episodes.leg_distances[take],
        goal_fields=episodes.goal_fields[take][:, :, :rows, :cols],
    )


def bucket_shape(scenes: SceneBank, indices: Sequence[int]) -> tuple[int, int]:
    """The grid of a bucket: its largest scene + ``BUCKET_MARGIN``, rounded up, at most the padded bank."""
    extent = np.asarray(scenes.extent)[np.asarray(indices)]
    limit = scenes.shape
    return tuple(min(limit[axis], _round_up(int(extent[:, axis].max()) + BUCKET_MARGIN, BUCKET_MULTIPLE))
                 for axis in range(2))


def split_params(params: EnvParams, num_buckets: int) -> tuple[tuple[EnvParams, ...], tuple[np.ndarray, ...]]:
    """(params of each bucket, original episode indices of each bucket's episodes, in order).

    Buckets without episodes are dropped (their scenes would never be played). The reward
    scales are shared; every bank is cropped from the padded one, never recomputed.
    """
    if not isinstance(num_buckets, int) or num_buckets < 1:
        raise ValueError(f"num_buckets must be an int >= 1, got {num_buckets!r}")
    if num_buckets > 1 and params.embodiment is not None:  # its physics model holds every scene's walls
        raise ValueError("size buckets are for the grid embodiment; use --num-buckets 1 with --embodiment mjx")
    scene_index = np.asarray(params.episodes.scene_index)
    bucket_params, episode_indices = [], []
    for indices in scene_groups(params.scenes, num_buckets):
        local = np.full(params.scenes.num_scenes, -1, np.int64)
        local[np.asarray(indices)] = np.arange(len(indices))
        episodes_here = np.flatnonzero(local[scene_index] >= 0)
        if episodes_here.size == 0:
            continue
        shape = bucket_shape(params.scenes, indices)
        bucket_params.append(params.replace(
            scenes=_crop_scenes(params.scenes, indices, shape),
            episodes=_crop_episodes(params.episodes, episodes_here, local[scene_index[episodes_here]], shape),
        ))
        episode_indices.append(episodes_here)
    return tuple(bucket_params), tuple(episode_indices)


def envs_per_bucket(episode_counts: Sequence[int], num_envs: int, multiple: int = 1) -> tuple[int, ...]:
    """Envs of each bucket, in proportion to its episodes, each at least ``multiple`` and a
    multiple of it (the devices the envs are spread over), summing to ``num_envs``.

    Largest remainder on the quotas (in units of ``multiple``): within one unit of its quota
    unless the minimum of one unit lifts a small bucket, whose unit is then taken from the
    bucket furthest above its quota (within two units)."""
    counts = np.asarray(episode_counts, np.float64)
    buckets = counts.size
    if num_envs % multiple or num_envs < buckets * multiple:
        raise ValueError(f"{num_envs} envs cannot be dealt to {buckets} scene buckets in multiples of {multiple}; "
                         f"pass --num-envs as a multiple of {multiple} and at least {buckets * multiple}, or fewer "
                         "--num-buckets")
    units = num_envs // multiple
    quota = units * counts / counts.sum()
    given = np.maximum(1, np.floor(quota)).astype(np.int64)
    while given.sum() > units:  # minimums lifted small buckets: take from the one furthest above its quota
        above = np.where(given > 1, given - quota, -np.inf)
        given[int(np.argmax(above))] -= 1
    while given.sum() < units:  # the rest by largest remainder
        given[int(np.argmax(quota - given))] += 1
    return tuple(int(multiple * count) for count in given)


def _concatenate(trees):
    return jax.tree_util.tree_map(lambda *leaves: jnp.concatenate(leaves, axis=0), *trees)


class BucketedEnv:
    """One env stepped on several buckets of scenes: ``reset_batch(keys, params)``,
    ``step_batch(keys, states, actions, params)``, where ``params`` is the tuple of the buckets'
    ``EnvParams`` and ``states`` the tuple of their batched states; everything else
    (observations, rewards, dones, info) is concatenated along the env axis in bucket order.

    ``ppo.Trainer`` uses these batched methods when an env has them; the per-env ``reset`` /
    ``step`` do not exist here (an env belongs to a bucket)."""

    def __init__(self, env, num_envs: Sequence[int]):
        self.env = env
        self.num_envs = tuple(int(count) for count in num_envs)
        self.bounds = tuple(int(bound) for bound in np.cumsum((0, *self.num_envs)))

    @property
    def config(self):
        return self.env.config

    @property
    def total_envs(self) -> int:
        return self.bounds[-1]

    def action_space(self, params=None):
        return self.env.action_space(None if params is None else params[0])

    def observation_space(self, params):
        return self.env.observation_space(params[0])

    def _check(self, keys, params) -> None:
        if len(params) != len(self.num_envs):
            raise ValueError(f"the bucketed env has {len(self.num_envs)} buckets, the params {len(params)}")
        if keys.shape[0] != self.total_envs:
            raise ValueError(f"the bucketed env holds {self.total_envs} envs, got {keys.shape[0]} keys")

    def split(self, batch):
        """A batch along the env axis cut into the buckets' parts."""
        return tuple(jax.tree_util.tree_map(lambda leaf, a=first, b=last: leaf[a:b], batch)
                     for first, last in zip(self.bounds[:-1], self.bounds[1:], strict=True))

    def reset_batch(self, keys, params):
        self._check(keys, params)
        results = [jax.vmap(self.env.reset, in_axes=(0, None))(bucket_keys, bucket_params)
                   for bucket_keys, bucket_params in zip(self.split(keys), params, strict=True)]
        observations, states = zip(*results, strict=True)
        return _concatenate(observations), tuple(states)

    def step_batch(self, keys, states, actions, params):
        self._check(keys, params)
        results = [jax.vmap(self.env.step, in_axes=(0, 0, 0, None))(bucket_keys, state, action, bucket_params)
                   for bucket_keys, state, action, bucket_params in zip(self.split(keys), states, self.split(actions),
                                                                         params, strict=True)]
        observation, state, reward, terminated, truncated, info = zip(*results, strict=True)
        return (_concatenate(observation), tuple(state), _concatenate(reward), _concatenate(terminated),
                _concatenate(truncated), _concatenate(info))


def make_bucketed(env, params: EnvParams, num_buckets: int, num_envs: int, multiple: int = 1):
    """``(env, params)`` for training on ``num_buckets`` buckets: with 1, the padded env and
    params as they are; else a ``BucketedEnv`` and the tuple of the buckets' params, envs dealt
    in proportion to the buckets' episodes (``multiple``: the devices they are spread over)."""
    if num_buckets == 1:
        return env, params
    bucket_params, episode_indices = split_params(params, num_buckets)
    counts = envs_per_bucket([indices.size for indices in episode_indices], num_envs, multiple)
    return BucketedEnv(env, counts), bucket_params

