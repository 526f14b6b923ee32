"""What many test files build: tiny houses drawn in ASCII, with episodes sampled on them.

A house of a few rooms (a few hundred cells) compiles and steps in a fraction of the time a
HouseExpo plan takes, so the tests that need an env use one: ``tiny_house(PLAN, scale=3, ...)``
(the session fixture ``tiny_house`` is that function) returns its scene bank, the episode config,
the sampled episode set, its goal fields and the ``EnvParams`` of both.
"""

from __future__ import annotations

from typing import NamedTuple

import pytest

from jaxcam import episodes
from jaxcam.config import EpisodeConfig
from jaxcam.env import EnvParams
from jaxcam.scenes import SceneBank, from_ascii, make_bank


class TinyHouse(NamedTuple):
    bank: SceneBank
    episode_config: EpisodeConfig
    episode_set: episodes.EpisodeSet
    fields: object  # float32[E, N, H, W] goal distance fields

    @property
    def params(self) -> EnvParams:
        """The env params of the house and its episodes (a fresh episode bank each time)."""
        return EnvParams(scenes=self.bank, episodes=episodes.make_bank(self.episode_set, self.fields))


def scaled_plan(plan: str, scale: int) -> str:
    """``plan`` (``#`` wall, ``.`` free) with each character made ``scale`` x ``scale`` grid cells, so
    that a plan a screen wide is a house of rooms a few metres across."""
    return "\n".join("".join(character * scale for character in line) for line in plan.strip().splitlines()
                     for _ in range(scale))


def make_tiny_house(plan: str, scale: int = 3, name: str = "house", num_episodes: int = 2, seed: int = 0,
                    **episode_options) -> TinyHouse:
    """A one-scene bank of ``plan`` at ``scale`` and ``num_episodes`` episodes sampled on it from ``seed``
    (all in one chunk), under ``EpisodeConfig(**episode_options)`` (e.g. ``num_goals=1``,
    ``min_leg_distance=0.6``)."""
    bank = make_bank([from_ascii(scaled_plan(plan, scale), name=name)])
    config = EpisodeConfig(**episode_options)
    episode_set, fields = episodes.sample_episodes(bank.navigable, bank.cell_size, num_episodes, seed, config,
                                                   scene_names=bank.names, chunk_size=num_episodes)
    return TinyHouse(bank, config, episode_set, fields)


@pytest.fixture(scope="session")
def tiny_house():
    """``make_tiny_house``, for module fixtures (``tiny_house(PLAN, num_goals=1)``)."""
    return make_tiny_house


def make_run_directory(out, agent: str = "occant+expo", **changes):
    """A run directory as ``python -m jaxcam.train --agent AGENT`` leaves it, its weights zeros (the policy
    samples uniformly), of a tiny network (``changes``: more ``TrainConfig.flat`` fields); no training runs."""
    import jax
    import numpy as np

    from jaxcam.agents.learned import learned_network, weights_template
    from jaxcam.training import RunDirectory, TrainConfig

    tiny = dict(hidden_size=8, map_channels=(4, 4, 4), map_features=8, rgbd_channels=(4, 4, 4), rgbd_features=8,
                image_size=36)
    config = TrainConfig.flat(out=str(out), agent=agent, **{**tiny, **changes})
    agent_parsed = config.parsed_agent
    network = learned_network(agent_parsed.navigation, agent_parsed.camera, config.network, config.end_to_end,
                              config.num_goals)
    weights = jax.tree_util.tree_map(lambda leaf: np.zeros(leaf.shape, leaf.dtype), weights_template(network))
    RunDirectory(out).write_config(config)
    RunDirectory(out).save_policy(weights, 0, 0)
    return out


@pytest.fixture(scope="session")
def untrained_run(tmp_path_factory):
    """``untrained_run(agent="occant+expo", **changes)``: the path of a run directory of ``make_run_directory``,
    made once per agent and changes in the session."""
    made = {}

    def of(agent: str = "occant+expo", **changes):
        key = (agent, tuple(sorted(changes.items())))
        if key not in made:
            made[key] = make_run_directory(tmp_path_factory.mktemp(agent.replace("+", "-")), agent, **changes)
        return made[key]

    return of
