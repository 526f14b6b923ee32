"""What many test files build: tiny houses drawn in ASCII, with episodes sampled on them.

A house of a few rooms (a few hundred cells) compiles and steps in a fraction of the time a
HouseExpo plan takes, so the tests that need an env use one: ``tiny_house(PLAN, scale=3, ...)``
(the session fixture ``tiny_house`` is that function) returns its scene bank, the episode config,
the sampled episode set, its goal fields and the ``EnvParams`` of both.

It also gives the whole session one persistent compilation cache and LLVM's optimisation level 1
(``pytest_configure``).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from typing import NamedTuple

import pytest

from jaxcam import episodes
from jaxcam.config import EpisodeConfig
from jaxcam.env import EnvParams
from jaxcam.scenes import SceneBank, from_ascii, make_bank

# One persistent compilation cache for the whole session: the xdist workers and the CLI subprocesses the
# tests start (which inherit the environment) load a program another test compiled instead of compiling it
# again (docs/design/performance.md, "The test suite"). JAXCAM_TEST_COMPILATION_CACHE=off turns it off.
CACHE_VARIABLE = "JAXCAM_TEST_COMPILATION_CACHE"


# LLVM's optimisation level for the programs the tests compile: the suite compiles far more than it runs. Level 1
# compiled faster without slowing the long-running tests, which level 0 had (docs/design/performance.md, "The test
# suite", has the measurements). "default": XLA's own.
OPTIMIZATION_VARIABLE = "JAXCAM_TEST_OPTIMIZATION_LEVEL"


def _set_optimization_level() -> None:
    """Before JAX makes its CPU backend (importing jaxcam does not): this process's, and those of xdist's workers and
    the CLI subprocesses, which inherit the environment. A level already in XLA_FLAGS is kept."""
    level = os.environ.get(OPTIMIZATION_VARIABLE, "1")
    flags = os.environ.get("XLA_FLAGS", "")
    if level != "default" and "xla_backend_optimization_level" not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} --xla_backend_optimization_level={level}".strip()


def pytest_configure(config):
    import jax

    from jaxcam import compilation_cache

    _set_optimization_level()
    if os.environ.get(CACHE_VARIABLE) == "off":
        return
    if CACHE_VARIABLE not in os.environ:  # the first process (xdist's controller, or a plain pytest)
        os.environ[CACHE_VARIABLE] = tempfile.mkdtemp(prefix="jaxcam-tests-xla-")
        config.jaxcam_cache_owner = True
    directory = os.environ[CACHE_VARIABLE]
    settings = {"JAX_COMPILATION_CACHE_DIR": directory, "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0.2",
                "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0", "JAXCAM_COMPILATION_CACHE": directory}
    os.environ.update(settings)  # for the subprocesses; this process's jax read the environment when imported
    compilation_cache.enable(directory)
    # Smaller programs than the CLIs keep (compilation_cache.MIN_COMPILE_SECONDS): the tests compile many.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.2)


def pytest_unconfigure(config):
    if getattr(config, "jaxcam_cache_owner", False):
        shutil.rmtree(os.environ.pop(CACHE_VARIABLE), ignore_errors=True)


# The test files in the order xdist should hand them out (``--dist loadfile`` deals whole files in collection
# order): the costliest first, so that no long file starts last beside an idle worker. Each file's seconds
# in `make test` on the 2-core box (2026-12-25, ``--durations=60``), most to least; files not named follow in
# their own order. In one run the 4-device subprocess of test_distributed.py started 22 minutes in and ran the
# last 6 minutes nearly alone.
COSTLIEST_FIRST = ("test_agents.py", "test_distributed.py", "test_viz.py", "test_train.py", "test_presets.py",
                   "test_env.py", "test_ppo.py", "test_buckets.py", "test_experiments.py", "test_mjx.py",
                   "test_scenes.py", "test_geodesic.py", "test_end_to_end.py", "test_networks.py", "test_mapping.py",
                   "test_train_seeds.py", "test_camera_reward.py")


def pytest_collection_modifyitems(config, items):
    rank = {name: index for index, name in enumerate(COSTLIEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: each file's tests keep their order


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
