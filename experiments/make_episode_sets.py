"""Make the fixed evaluation episode sets shipped in ``jaxcam/data/episodes/`` (paper Sec. 4.1).

Command (writes every set; about a quarter of an hour on 2 CPU cores)::

    python -m experiments.make_episode_sets

Each set is drawn from a fixed seed, so rerunning reproduces the same files (their
fingerprints are printed). Test sets hold 1,000 episodes, validation sets 200.
"""

from __future__ import annotations

import argparse
import time

from jaxcam import episodes, registry
from jaxcam.config import EpisodeConfig, WorldConfig

SETS = (("houseexpo", "test", 1000), ("houseexpo", "val", 200), ("transfer", "test", 1000), ("procgen", "test", 1000),
        ("large", "test", 1000))
BASE_SEED = 20221128  # NeurIPS 2022; one seed per (family, split, N) derived from it (ours)


def seed_for(family: str, split: str, num_goals: int) -> int:
    family_index = registry.FAMILIES.index(family)
    split_index = ("train", "val", "test").index(split)
    return BASE_SEED + 100 * family_index + 10 * split_index + num_goals


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description="make the shipped evaluation episode sets")
    parser.add_argument("--only", nargs="*", default=None, help="FAMILY/SPLIT names to make (default all)")
    parser.add_argument("--goals", type=int, nargs="+", default=[1, 2, 3])
    arguments = parser.parse_args(argv)
    for family, split, count in SETS:
        if arguments.only and f"{family}/{split}" not in arguments.only:
            continue
        scenes = registry.load_scenes(family, split, world=WorldConfig())  # the env's default geometry
        for num_goals in arguments.goals:
            start = time.perf_counter()
            seed = seed_for(family, split, num_goals)
            episode_set, _ = episodes.sample_episodes(
                scenes.navigable, scenes.cell_size, count, seed, EpisodeConfig(num_goals=num_goals),
                scene_names=scenes.names, chunk_size=64, progress=True,
            )
            episode_set = episode_set.__class__(**{**episode_set.__dict__,
                                                   "description": f"{family}/{split} {num_goals}-ON seed {seed}"})
            path = episode_set.save(episodes.shipped_set_path(family, split, num_goals))
            print(f"{path.name}: {episode_set.num_episodes} episodes on {len(scenes.names)} scenes of grid "
                  f"{scenes.shape}, fingerprint {episode_set.fingerprint()}, {time.perf_counter() - start:.0f} s",
                  flush=True)


if __name__ == "__main__":
    main()
