"""How hard procedural houses are for the occant planner with a fixed camera, by grid size and clutter.

The measurement behind the ``large`` family (``ProcgenConfig.large()``, ``SceneConfig.procgen_shapes``):
the harder test condition of issue 14, where the fixed camera should succeed on at most about
75 % of the episodes (it succeeds on 90 % of HouseExpo test and 98 % of procgen test). Each
candidate draws the first scenes of the large family's test seeds at its grid size and furniture,
samples 3-ON episodes on them, and scores ``occant+fixed`` (deterministic: one seed).

Command (2 CPU cores: about 2 minutes a candidate)::

    python -m experiments.harder_condition --out experiments/results/harder_condition
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxcam.agents import Agent, create, rule_camera
from jaxcam.config import AgentConfig, ProcgenConfig, WorldConfig
from jaxcam.evaluate import make_sweep
from jaxcam.scenario import ScenarioConfig
from jaxcam.scenes import procgen_split

# (grid side in cells, furniture slots per room, chance a slot holds a piece); the last is ``large``.
CANDIDATES = ((128, 4, 0.5), (128, 6, 0.7), (160, 4, 0.5), (176, 4, 0.5), (160, 6, 0.7))
SAMPLING_SEED = 7  # episodes of the sweep (not the shipped set's)


def fixed_camera_row(side: int, pieces: int, probability: float, num_scenes: int, num_episodes: int,
                     agent: Agent) -> dict:
    """Navigable area of the scenes and the agent's success / SPL on episodes sampled on them."""
    world = WorldConfig()
    houses = dataclasses.replace(ProcgenConfig(), clutter_pieces_per_room=pieces, clutter_probability=probability)
    scenes = procgen_split("test", num_scenes, side, side, family="large", config=houses, world=world)
    wrapped, params = create(agent, ScenarioConfig(family="large", split="test", num_goals=3), scenes=scenes,
                             num_episodes=num_episodes, seed=SAMPLING_SEED)
    camera = rule_camera(agent.camera, AgentConfig(), world.heading_step_degrees)
    sweep = make_sweep(wrapped, camera, world.step_budget)
    indices = jnp.arange(num_episodes, dtype=jnp.int32)
    keys = jnp.stack([jax.random.fold_in(jax.random.PRNGKey(0), int(i)) for i in range(num_episodes)])
    record, _ = sweep(params, indices, keys, camera.params)
    navigable_area = np.asarray(scenes.navigable).reshape(num_scenes, -1).sum(axis=1) * world.cell_size ** 2
    return {"grid": side, "pieces_per_room": pieces, "piece_probability": probability, "agent": agent.name,
            "navigable_m2_median": float(np.median(navigable_area)), "num_episodes": num_episodes,
            "success": float(np.mean(record["success"]) * 100.0), "spl": float(np.mean(record["spl"]) * 100.0)}


def markdown(rows, command: str) -> str:
    header = "| grid (cells) | furniture slots x chance | navigable m^2 (median) | agent | episodes | success | SPL |"
    lines = [f"Command: `{command}`", "", header, "|---|---|---|---|---|---|---|"]
    for row in rows:
        lines.append(f"| {row['grid']} x {row['grid']} | {row['pieces_per_room']} x {row['piece_probability']} | "
                     f"{row['navigable_m2_median']:.0f} | {row['agent']} | {row['num_episodes']} | "
                     f"{row['success']:.1f} | {row['spl']:.1f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--num-scenes", type=int, default=32)
    parser.add_argument("--num-episodes", type=int, default=64)
    parser.add_argument("--agent", default="occant+fixed")
    parser.add_argument("--out", required=True, help="writes OUT.md and OUT.json")
    arguments = parser.parse_args(argv)
    command = "python -m experiments.harder_condition " + " ".join(sys.argv[1:] if argv is None else argv)
    rows, out = [], Path(arguments.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for side, pieces, probability in CANDIDATES:
        rows.append(fixed_camera_row(side, pieces, probability, arguments.num_scenes, arguments.num_episodes,
                                     Agent.parse(arguments.agent)))
        print(json.dumps(rows[-1]), flush=True)
        out.with_suffix(".md").write_text(markdown(rows, command))  # written as it goes
        out.with_suffix(".json").write_text(json.dumps({"command": command, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
