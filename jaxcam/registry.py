"""``jaxcam.make``: build an environment and its params from names (gymnax's ``make`` habit).

Scene families (``jaxcam.scenes.families``: ``houseexpo``, ``procgen``, ``transfer``, ``large``; ``FAMILIES``
is re-exported here). Episodes come from a saved evaluation set (``episode_set=``) or are sampled on the
scenes from a seed.
"""

from __future__ import annotations

import dataclasses
import numbers

from jaxcam import episodes as episode_module
from jaxcam.config import CoreConfig, EpisodeConfig, MapConfig, WorldConfig
from jaxcam.env import EnvConfig, EnvParams, MultiON
from jaxcam.scenes import PROCGEN_FAMILIES, SceneBank, houseexpo, make_bank, procgen_split
from jaxcam.scenes.families import FAMILIES

__all__ = ["FAMILIES", "NOISE_FIELDS", "check_geometry", "load_scenes", "make", "with_noise"]
DEFAULT_PROCEDURAL_SCENES = 64  # scenes of a procedural split when not told (ours)
BANK_MULTIPLE = 8  # bank shapes are rounded up to this many cells (ours)
# The noise options of make(), each a field of the core config part it names (off by default).
NOISE_FIELDS = {"forward_noise": "world", "turn_noise_degrees": "world", "depth_noise": "sensor", "pose_noise": "map"}


def load_scenes(family: str = "houseexpo", split: str = "train", num_scenes: int | None = None, *,
                world: WorldConfig) -> SceneBank:
    """The scenes of a family's split as one padded device bank, rasterised at the world's
    cell size with navigable cells for its agent radius (an env's ``config.core.world``)."""
    if family == "houseexpo":
        scenes = houseexpo(split, world)
        if num_scenes is not None:
            scenes = scenes[:num_scenes]
        return make_bank(scenes, multiple=BANK_MULTIPLE)
    if family in PROCGEN_FAMILIES:
        return procgen_split(split, num_scenes or DEFAULT_PROCEDURAL_SCENES, family=family, world=world)
    raise ValueError(f"unknown scene family {family!r}; use one of {', '.join(FAMILIES)}")


def check_geometry(scenes: SceneBank, world: WorldConfig) -> None:
    """A clear error when a bank was made at another cell size than the env's config: every
    metre the env computes (moves, depths, FOUND, explored area) would be off by the ratio."""
    if scenes.cell_size != world.cell_size:
        raise ValueError(f"the scene bank has {scenes.cell_size} m cells but the env's WorldConfig.cell_size is "
                         f"{world.cell_size} m; load the scenes with the env's world config "
                         "(registry.load_scenes(..., world=config.core.world))")


def with_noise(config: EnvConfig, noise: dict) -> EnvConfig:
    """``config`` with the noise fields of ``noise`` (names of ``NOISE_FIELDS``) set in its core config."""
    core = config.core
    for name, value in noise.items():
        part = NOISE_FIELDS[name]
        core = core.replace(**{part: dataclasses.replace(getattr(core, part), **{name: value})})
    return config.replace(core=core)


def make(
    name: str = "MultiON",
    *,
    family: str = "houseexpo",
    split: str = "train",
    num_scenes: int | None = None,
    num_goals: int = 3,
    mapper: str = "depth",
    found_rule: str = "oracle",
    episode_set=None,
    num_episodes: int = 256,
    seed: int = 0,
    config: EnvConfig | None = None,
    progress: bool = False,
    embodiment: str | None = None,
    scenes: SceneBank | None = None,
    **overrides,
) -> tuple[MultiON, EnvParams]:
    """``(env, params)`` for ``name`` (only ``"MultiON"``).

    ``episode_set``: an ``EpisodeSet`` or a path to a saved one (its scenes must be the
    family's split); otherwise ``num_episodes`` are sampled from ``seed``. ``found_rule``: who
    calls FOUND (``EpisodeConfig.found_rule``: "oracle" or "agent"). ``overrides`` set
    fields of ``EnvConfig`` (``observe_rgbd=True``, ``reward="camera"``, ...) or of
    ``EnvParams`` (``turn_penalty=0.0``, ...) or noise fields (``NOISE_FIELDS``: ``forward_noise``,
    ``turn_noise_degrees`` of ``WorldConfig``, ``depth_noise`` of ``SensorConfig``, ``pose_noise`` of
    ``MapConfig``). ``embodiment``: the move step (``EnvConfig.embodiment``):
    "grid" (exact grid kinematics) or "mjx" (a MuJoCo-MJX base with a panning camera; needs
    ``pip install jaxcam[mjx]``); None keeps the config's (default "grid"). ``scenes``: a bank of your own
    scenes (``jaxcam.scenes.make_bank``, at the env's cell size) instead of the family's split, which then
    only names them.
    """
    if name != "MultiON":
        raise ValueError(f"unknown environment {name!r}; jaxcam provides 'MultiON'")
    env_fields = {f.name for f in dataclasses.fields(EnvConfig)}
    param_fields = {f.name for f in dataclasses.fields(EnvParams)} - {"scenes", "episodes", "embodiment"}
    unknown = set(overrides) - env_fields - param_fields - set(NOISE_FIELDS)
    if unknown:
        raise ValueError(f"unknown option(s) {sorted(unknown)}; EnvConfig takes {sorted(env_fields)}, "
                         f"EnvParams takes {sorted(param_fields)}, the noise options are {sorted(NOISE_FIELDS)}")
    if episode_set is None and not (isinstance(num_episodes, numbers.Integral) and num_episodes >= 1):
        raise ValueError(f"num_episodes must be an int >= 1 (episodes sampled when no episode_set is given), "
                         f"got {num_episodes!r}")
    if config is None:
        config = EnvConfig(core=CoreConfig(map=MapConfig(mapper=mapper)),
                           episode=EpisodeConfig(num_goals=num_goals, found_rule=found_rule))
    if embodiment is not None:
        config = config.replace(embodiment=embodiment)
    config = config.replace(**{k: v for k, v in overrides.items() if k in env_fields})
    config = with_noise(config, {k: v for k, v in overrides.items() if k in NOISE_FIELDS})
    env = MultiON(config)  # validates the config; an MJX embodiment without the extra stops here
    if episode_set is not None and not isinstance(episode_set, episode_module.EpisodeSet):
        episode_set = episode_module.EpisodeSet.load(episode_set)
    if scenes is None and episode_set is not None and episode_set.origin not in (None, f"{family}/{split}"):
        raise ValueError(f"the episode set was made on {episode_set.origin} scenes, not {family}/{split}; load the "
                         f"set of {family}/{split}, or make the env with the family and split of the set")
    if episode_set is not None and num_scenes is None:
        num_scenes = len(episode_set.scene_names)  # the set names the scenes it was made on
    where, fix = (f"{family}/{split}", "this family and split") if scenes is None else ("the scenes given", "them")
    if scenes is None:
        scenes = load_scenes(family, split, num_scenes, world=config.core.world)
    check_geometry(scenes, config.core.world)
    if episode_set is not None:
        episode_set.check_compatible(config.episode.num_goals, scenes.shape, scenes.cell_size)
        if tuple(episode_set.scene_names) != tuple(scenes.names):
            raise ValueError(f"the episode set was made on other scenes than {where}; load the set made for {fix}")
        fields = episode_module.goal_fields(episode_set, scenes.navigable, progress=progress)
    else:
        episode_set, fields = episode_module.sample_episodes(
            scenes.navigable, scenes.cell_size, num_episodes, seed, config.episode, scene_names=scenes.names,
            progress=progress,
        )
    bank = episode_module.make_bank(episode_set, fields)
    embodiment_params = (env.embodiment.make_params(scenes.occupancy, scenes.cell_size)
                         if config.embodiment == "mjx" else None)
    params = EnvParams(scenes=scenes, episodes=bank, embodiment=embodiment_params,
                       **{k: v for k, v in overrides.items() if k in param_fields})
    return env, params

