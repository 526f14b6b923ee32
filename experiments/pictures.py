"""The pictures in docs/images: a trajectory (paper Fig. 5 style) and an episode GIF.

Command::

    python -m experiments.pictures

Plays episode 3 of the shipped houseexpo test 3-ON set with occant+fixed and occant+heuristic
(seed 0) and writes ``docs/images/trajectory_<agent>.png`` and ``docs/images/episode.gif``.
"""

from __future__ import annotations

from pathlib import Path

from jaxcam import episodes, viz
from jaxcam.evaluate import episode_set_for
from jaxcam.scenario import ScenarioConfig

IMAGES = Path(__file__).resolve().parent.parent / "docs" / "images"


def main() -> None:
    episode_set = episodes.subset(episode_set_for("houseexpo", "test", 3), 4)  # goal fields for 4 only
    scenario = ScenarioConfig(family="houseexpo", split="test", num_goals=3)
    for name in ("occant+fixed", "occant+heuristic"):
        episode = viz.record_episode(name, scenario, episode_set, episode_index=3, images=name.endswith("heuristic"))
        viz.trajectory_figure(episode, IMAGES / f"trajectory_{name.replace('+', '_')}.png")
        print(f"{name}: {episode['goals_found']} goals in {episode['length']} steps")
        if "rgb" in episode:
            viz.episode_gif(episode, IMAGES / "episode.gif", every=3)


if __name__ == "__main__":
    main()
