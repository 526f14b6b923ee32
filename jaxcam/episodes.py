"""MultiON episodes: sampling, the device episode bank, and the saved evaluation sets (paper Sec. 4.1).

An episode is a scene, a start pose and ``N`` goal cells reached in order, each leg
(start -> g1, g_i -> g_(i+1)) between 2 m and 20 m of geodesic distance on the scene's
navigable cells, with goal colours drawn without replacement from the 8 of ``sensors.GOAL_COLOR_NAMES``.

``sample_episodes`` draws them with one jitted, vmapped call (a wavefront per leg), keeping
the ground-truth distance field from every goal. ``EpisodeSet`` is the small host-side
record that is saved (``.npz``) so every method meets the same episodes;
``EpisodeBank`` is what an environment indexes on the device: the set plus the goal distance
fields, computed once when the set is loaded and only looked up afterwards.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
from importlib import resources
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxcam import geodesic
from jaxcam.config import EpisodeConfig
from jaxcam.kinematics import cell_centres  # jaxcam.env still imports it from here
from jaxcam.progress import progress_bar
from jaxcam.scenes.families import FAMILIES, SPLITS

EPISODE_FORMAT_VERSION = 1


@struct.dataclass
class EpisodeBank:
    """Episodes on the device, indexed by environments. E episodes, N goals, grid [H, W]."""

    scene_index: jax.Array  # int32[E]: index into the scene bank
    start_position: jax.Array  # float32[E, 2]: (x, y) metres, a cell centre
    start_heading: jax.Array  # int32[E]: body and camera heading index at the start
    goal_cells: jax.Array  # int32[E, N, 2]: (row, col)
    goal_colors: jax.Array  # int32[E, N]: colour indices into sensors.GOAL_COLORS
    leg_distances: jax.Array  # float32[E, N]: geodesic metres of each leg
    goal_fields: jax.Array  # float32[E, N, H, W]: ground-truth geodesic metres from each goal

    @property
    def num_episodes(self) -> int:
        return self.scene_index.shape[0]

    @property
    def num_goals(self) -> int:
        return self.goal_cells.shape[1]


@dataclasses.dataclass(frozen=True)
class EpisodeSet:
    """A fixed, saveable list of episodes (host NumPy arrays) and what they were made for."""

    scene_names: tuple[str, ...]
    scene_index: np.ndarray
    start_position: np.ndarray
    start_heading: np.ndarray
    goal_cells: np.ndarray
    goal_colors: np.ndarray
    leg_distances: np.ndarray
    grid_shape: tuple[int, int]
    cell_size: float
    seed: int
    description: str = ""

    @property
    def num_episodes(self) -> int:
        return int(self.scene_index.shape[0])

    @property
    def num_goals(self) -> int:
        return int(self.goal_cells.shape[1])

    @property
    def origin(self) -> str | None:
        """"FAMILY/SPLIT" of the scenes the set was made on, when its description (the shipped sets')
        or its scene names (procedural scenes are named FAMILY/SPLIT/SEED) tell; else None."""
        words = self.description.split()
        candidates = [words[0]] if words else []
        if self.scene_names and self.scene_names[0].count("/") == 2:
            candidates.append(self.scene_names[0].rsplit("/", 1)[0])
        for candidate in candidates:
            parts = candidate.split("/")
            if len(parts) == 2 and parts[0] in FAMILIES and parts[1] in SPLITS:
                return candidate
        return None

    def fingerprint(self) -> str:
        """A short hash of the episodes, to show two runs met the same ones."""
        digest = hashlib.sha256()
        for array in (self.scene_index, self.start_position, self.start_heading, self.goal_cells, self.goal_colors):
            digest.update(np.ascontiguousarray(array).tobytes())
        digest.update(json.dumps(self.scene_names).encode())
        return digest.hexdigest()[:12]

    def save(self, path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        metadata = {
            "version": EPISODE_FORMAT_VERSION,
            "scene_names": list(self.scene_names),
            "grid_shape": list(self.grid_shape),
            "cell_size": self.cell_size,
            "seed": self.seed,
            "description": self.description,
        }
        with path.open("wb") as handle:
            np.savez_compressed(
                handle,
                metadata=np.array(json.dumps(metadata)),
                scene_index=self.scene_index.astype(np.int32),
                start_position=self.start_position.astype(np.float32),
                start_heading=self.start_heading.astype(np.int32),
                goal_cells=self.goal_cells.astype(np.int32),
                goal_colors=self.goal_colors.astype(np.int32),
                leg_distances=self.leg_distances.astype(np.float32),
            )
        return path

    @classmethod
    def load(cls, path) -> EpisodeSet:
        path = Path(path)
        if not path.exists():
            raise ValueError(f"episode set {path} does not exist; check the path (the shipped sets are made by "
                             "`python -m experiments.make_episode_sets` in a clone of the repository, your own "
                             "with jaxcam.episodes.sample_episodes and EpisodeSet.save)")
        try:
            with np.load(path, allow_pickle=False) as data:
                metadata = json.loads(str(data["metadata"]))
                arrays = {name: np.array(data[name]) for name in
                          ("scene_index", "start_position", "start_heading", "goal_cells", "goal_colors",
                           "leg_distances")}
        except (OSError, KeyError, ValueError) as error:
            raise ValueError(f"{path} is not a jaxcam episode set ({error}); regenerate it") from None
        if metadata.get("version") != EPISODE_FORMAT_VERSION:
            raise ValueError(f"{path} has episode format {metadata.get('version')}, expected "
                             f"{EPISODE_FORMAT_VERSION}; regenerate it")
        return cls(
            scene_names=tuple(metadata["scene_names"]),
            grid_shape=tuple(metadata["grid_shape"]),
            cell_size=float(metadata["cell_size"]),
            seed=int(metadata["seed"]),
            description=metadata.get("description", ""),
            **arrays,
        )

    def check_compatible(self, num_goals: int, grid_shape, cell_size: float) -> None:
        """Raise a ValueError naming the mismatch if this set was made for another setting."""
        if self.num_goals != num_goals:
            raise ValueError(f"the episode set has {self.num_goals} goals per episode but the environment "
                             f"uses {num_goals}; load the {num_goals}-ON set")
        if tuple(self.grid_shape) != tuple(grid_shape):
            made_on = f" of {self.origin}" if self.origin else ""
            raise ValueError(f"the episode set{made_on} was made for grid {tuple(self.grid_shape)} but the scene bank "
                             f"is {tuple(grid_shape)}: it belongs to other scenes; load the set of these scenes "
                             "(or the scenes of the set)")
        if abs(self.cell_size - cell_size) > 1e-9:
            raise ValueError(f"the episode set uses cell size {self.cell_size} m, the scenes {cell_size} m")


def _choose_cell(key, mask):
    """A uniformly random True cell of ``mask`` (Gumbel-max), as int32[2]; (0, 0) if none."""
    noise = jax.random.gumbel(key, mask.shape)
    flat = jnp.argmax(jnp.where(mask, noise, -jnp.inf).reshape(-1))
    return jnp.stack(jnp.unravel_index(flat, mask.shape)).astype(jnp.int32)


def _one_hot_cell(shape, cell):
    rows = jnp.arange(shape[0])[:, None]
    cols = jnp.arange(shape[1])[None, :]
    return (rows == cell[0]) & (cols == cell[1])


def _sample_one(key, navigable, cell_size, config: EpisodeConfig):
    """One episode on one scene: (start cell, heading, goal cells, colours, legs, goal fields, valid)."""
    keys = jax.random.split(key, config.num_goals + 3)
    start = _choose_cell(keys[0], navigable)
    heading = jax.random.randint(keys[1], (), 0, 12, dtype=jnp.int32)
    colors = jax.random.permutation(keys[2], config.num_colors)[: config.num_goals].astype(jnp.int32)
    field = geodesic.distance_field(navigable, _one_hot_cell(navigable.shape, start), cell_size)
    used = _one_hot_cell(navigable.shape, start)
    valid = navigable.any()
    goals, legs, fields = [], [], []
    for leg in range(config.num_goals):
        candidates = (field >= config.min_leg_distance) & (field <= config.max_leg_distance) & ~used
        valid = valid & candidates.any()
        goal = _choose_cell(keys[3 + leg], candidates)
        legs.append(field[goal[0], goal[1]])
        goal_mask = _one_hot_cell(navigable.shape, goal)
        field = geodesic.distance_field(navigable, goal_mask, cell_size)
        used = used | goal_mask
        goals.append(goal)
        fields.append(field)
    return start, heading, jnp.stack(goals), colors, jnp.stack(legs), jnp.stack(fields), valid


@functools.partial(jax.jit, static_argnames=("config",))
def _sample_batch(keys, navigable_bank, scene_index, cell_size, config: EpisodeConfig):
    navigable = navigable_bank[scene_index]
    return jax.vmap(lambda key, grid: _sample_one(key, grid, cell_size, config))(keys, navigable)


@jax.jit
def _goal_fields_batch(navigable_bank, scene_index, goal_cells, cell_size):
    def fields(grid, cells):
        return jax.vmap(
            lambda cell: geodesic.distance_field(grid, _one_hot_cell(grid.shape, cell), cell_size)
        )(cells)

    return jax.vmap(fields)(navigable_bank[scene_index], goal_cells)


def _block_size(chunk_size: int, num_episodes: int) -> int:
    """Candidates drawn per call of a chunk's ``chunk_size``: the smallest divisor of it that holds
    ``num_episodes`` (the whole chunk when the set is at least that large). One size per call, so one
    compiled program."""
    return min(divisor for divisor in range(1, chunk_size + 1)
               if chunk_size % divisor == 0 and (divisor >= num_episodes or divisor == chunk_size))


def sample_episodes(
    navigable_bank,
    cell_size: float,
    num_episodes: int,
    seed: int,
    config: EpisodeConfig,
    scene_names=None,
    chunk_size: int = 256,
    progress: bool = False,
) -> tuple[EpisodeSet, np.ndarray]:
    """Draw ``num_episodes`` valid episodes over the scenes of ``navigable_bank`` (bool[S, H, W]).

    Scenes are used in turn (episode i on scene i mod S, skipping scenes where an episode can
    not be drawn) so every scene is represented. Returns the set and the goal distance fields
    float32[E, N, H, W]. Deterministic for a seed. Raises ValueError when no scene can hold an
    episode under the leg rule.

    Candidates are drawn ``chunk_size`` keys at a time and the first valid ones are kept. A set smaller
    than a chunk draws a chunk's candidates in blocks (``_block_size``) and stops once it holds enough,
    with the same episodes as drawing whole chunks: 8 episodes on the houseexpo train bank took 0.6 s
    instead of 25 s (one core, compiled; docs/design/performance.md).
    """
    config.validate()
    if not isinstance(num_episodes, int | np.integer) or num_episodes < 1:
        raise ValueError(f"num_episodes must be an int >= 1, got {num_episodes!r}")
    navigable_bank = jnp.asarray(navigable_bank, bool)
    if navigable_bank.ndim != 3:
        raise ValueError(f"navigable_bank must be bool[S, H, W], got shape {navigable_bank.shape}")
    num_scenes = navigable_bank.shape[0]
    key = jax.random.PRNGKey(seed)
    block = _block_size(chunk_size, num_episodes)
    accepted: list[tuple] = []
    count = 0
    attempts = 0
    next_scene = 0
    bar = progress_bar(num_episodes, progress, "sampling episodes")
    while count < num_episodes:
        attempts += 1
        if attempts > 50 + 20 * (num_episodes // chunk_size + 1):
            raise ValueError(
                f"could only draw {count} of {num_episodes} episodes: the scenes are too small or too "
                f"fragmented for {config.num_goals} legs of {config.min_leg_distance}-{config.max_leg_distance} m; "
                "use larger scenes or fewer goals"
            )
        key, chunk_key = jax.random.split(key)
        scene_index = (next_scene + np.arange(chunk_size)) % num_scenes
        keys = jax.random.split(chunk_key, chunk_size)
        # A chunk's candidates are taken in order, the first valid ones: its blocks are drawn one after the
        # other until enough are taken, so a set smaller than a chunk costs about what it holds (the
        # episodes are the same as drawing the whole chunk at once).
        last_taken = None
        for first in range(0, chunk_size, block):
            blocks = slice(first, first + block)
            start, heading, goals, colors, legs, fields, valid = _sample_batch(
                keys[blocks], navigable_bank, jnp.asarray(scene_index[blocks], jnp.int32), cell_size, config
            )
            take = np.flatnonzero(np.asarray(valid))[: num_episodes - count]
            if take.size:
                accepted.append((scene_index[blocks][take],) + tuple(
                    np.asarray(a)[take] for a in (start, heading, goals, colors, legs, fields)))
                last_taken = scene_index[blocks][take[-1]]
                count += take.size
                bar.update(take.size)
            if count == num_episodes:
                break
        next_scene = int((scene_index[-1] if last_taken is None else last_taken) + 1)
    bar.close()
    scene_index, start, heading, goals, colors, legs, fields = (np.concatenate(parts) for parts in zip(*accepted,
                                                                                                         strict=True))
    names = tuple(scene_names) if scene_names is not None else tuple(f"scene-{i}" for i in range(num_scenes))
    episode_set = EpisodeSet(
        scene_names=names,
        scene_index=scene_index.astype(np.int32),
        start_position=np.asarray(cell_centres(start, cell_size), np.float32),
        start_heading=heading.astype(np.int32),
        goal_cells=goals.astype(np.int32),
        goal_colors=colors.astype(np.int32),
        leg_distances=legs.astype(np.float32),
        grid_shape=tuple(int(n) for n in navigable_bank.shape[1:]),
        cell_size=float(cell_size),
        seed=int(seed),
    )
    return episode_set, fields.astype(np.float32)


def goal_fields(episode_set: EpisodeSet, navigable_bank, chunk_size: int = 64,
                progress: bool = False) -> np.ndarray:
    """Recompute the ground-truth goal distance fields of a saved set: float32[E, N, H, W]."""
    navigable_bank = jnp.asarray(navigable_bank, bool)
    parts = []
    bar = progress_bar(episode_set.num_episodes, progress, "goal distance fields")
    for first in range(0, episode_set.num_episodes, chunk_size):
        last = min(first + chunk_size, episode_set.num_episodes)
        index = np.arange(first, last)
        # Pad the chunk to a fixed size so the kernel compiles once.
        padded = np.concatenate([index, np.full(chunk_size - index.size, index[-1])])
        fields = _goal_fields_batch(
            navigable_bank,
            jnp.asarray(episode_set.scene_index[padded]),
            jnp.asarray(episode_set.goal_cells[padded]),
            episode_set.cell_size,
        )
        parts.append(np.asarray(fields)[: index.size])
        bar.update(index.size)
    bar.close()
    return np.concatenate(parts)


def make_bank(episode_set: EpisodeSet, fields: np.ndarray) -> EpisodeBank:
    """The device bank of a set and its goal fields."""
    return EpisodeBank(
        scene_index=jnp.asarray(episode_set.scene_index, jnp.int32),
        start_position=jnp.asarray(episode_set.start_position, jnp.float32),
        start_heading=jnp.asarray(episode_set.start_heading, jnp.int32),
        goal_cells=jnp.asarray(episode_set.goal_cells, jnp.int32),
        goal_colors=jnp.asarray(episode_set.goal_colors, jnp.int32),
        leg_distances=jnp.asarray(episode_set.leg_distances, jnp.float32),
        goal_fields=jnp.asarray(fields, jnp.float32),
    )


def shipped_set_path(family: str, split: str, num_goals: int) -> Path:
    """Where the evaluation set of a family, split and N lives inside the installed package."""
    return Path(str(resources.files("jaxcam") / "data" / "episodes" / f"{family}-{split}-{num_goals}on.npz"))


def subset(episode_set: EpisodeSet, count: int) -> EpisodeSet:
    """The first ``count`` episodes of a set (quick runs and tests)."""
    if not 1 <= count <= episode_set.num_episodes:
        raise ValueError(f"the subset of an episode set of {episode_set.num_episodes} episodes must hold 1 to "
                         f"{episode_set.num_episodes} of them, got {count}")
    return dataclasses.replace(
        episode_set,
        scene_index=episode_set.scene_index[:count],
        start_position=episode_set.start_position[:count],
        start_heading=episode_set.start_heading[:count],
        goal_cells=episode_set.goal_cells[:count],
        goal_colors=episode_set.goal_colors[:count],
        leg_distances=episode_set.leg_distances[:count],
    )
