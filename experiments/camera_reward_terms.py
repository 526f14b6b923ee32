"""The three terms of the camera reward (paper Eq. 1) under each camera policy (why EXPO fell below the fixed camera).

Usage::

    python -m experiments.camera_reward_terms --out experiments/results/camera_reward_terms
    python -m experiments.camera_reward_terms --checkpoint runs/expo-occant runs/expo-occant-stay-prior ...

Plays each camera (with the occant planner, or ``--navigation fbe``; with the first checkpoint's planner
settings when one is given) on the first ``--num-episodes`` episodes of a shipped 3-ON set (default
houseexpo val) for one seed and splits every step's camera reward into the heuristic term ``alpha (a_before
- a_after)`` (the angle to the target point fixed before the step, ``jaxcam.rewards.camera_reward``), the
area term ``beta (c - c_prev)`` and the turn penalty. Reported per camera: the per-episode sums of each
term, and the mean immediate heuristic term on the steps where the motor moved and where it did not. (The
tables committed before the reward was fixed were made with the old, telescoping form, whose episode sum is
``alpha (s_0 - s_T)`` for every camera.)
A second table gives each camera's action given the body's upcoming action: camera actions are
in the world frame (paper Sec. 3.4), so a camera that stays locked to the body turns with it (LEFT on
LEFT), and one that ignores the body's action pays the turn penalty whenever the body turns;
beside it, what the body did under each camera (its action shares, steps and collisions per
episode). Writes OUT.md and OUT.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxcam import episodes as episode_module
from jaxcam import kinematics
from jaxcam.agents import Agent, create, load_agent, rule_camera
from jaxcam.agents.learned import load_camera_policy
from jaxcam.config import WorldConfig
from jaxcam.evaluate import episode_set_for
from jaxcam.registry import FAMILIES
from jaxcam.scenario import ScenarioConfig

CAMERAS = ("fixed", "heuristic", "swing", "random")


def rollout_terms(wrapped, params, camera, camera_params, episode_index, keys, num_steps: int) -> dict:
    """Per-step reward, motor flag, explored area and done mask, [B, T] each."""

    def one_episode(episode, key):
        reset_key, run_key = jax.random.split(key)
        observation, state = wrapped.reset_to_episode(reset_key, params, episode)

        def body(carry, step_key):
            observation, state, camera_state, done = carry
            camera_key, env_key = jax.random.split(step_key)
            action, camera_state = camera.act(camera_params, observation, camera_state, camera_key)
            previous_area, navigation_action = state.env.explored_area, observation["upcoming_navigation_action"]
            observation, state, reward, terminated, truncated, info = wrapped.step(env_key, state, action, params)
            ended = terminated | truncated
            record = {"reward": reward, "motor": info["motor_moved"].astype(jnp.float32),
                      "collided": info["collided"].astype(jnp.float32),
                      "camera_action": jnp.asarray(action, jnp.int32),
                      "navigation_action": navigation_action,
                      "area_gain": jnp.where(ended, 0.0, info["explored_area"] - previous_area), "live": ~done}
            return (observation, state, camera_state, done | ended), record

        _, records = jax.lax.scan(body, (observation, state, camera.init(), jnp.bool_(False)),
                                  jax.random.split(run_key, num_steps))
        return records

    return jax.jit(jax.vmap(one_episode))(episode_index, keys)


def summarise(records, heuristic_scale: float, area_scale: float, turn_penalty: float) -> dict:
    records = {name: np.asarray(value) for name, value in records.items()}
    live = records["live"].astype(bool)
    area = area_scale * records["area_gain"]
    motor = turn_penalty * records["motor"]
    heuristic = records["reward"] - area + motor  # what is left of Eq. 1
    moved = live & (records["motor"] > 0)
    still = live & (records["motor"] == 0)
    per_episode = {name: float((term * live).sum(axis=1).mean()) for name, term in
                   (("return", records["reward"]), ("heuristic_term", heuristic), ("area_term", area),
                    ("turn_penalty", -motor))}
    return per_episode | {
        "motor_use": float(moved.sum() / live.sum() * 100.0),
        "heuristic_term_when_moved": float(heuristic[moved].mean()) if moved.any() else None,
        "heuristic_term_when_still": float(heuristic[still].mean()) if still.any() else None,
        "area_term_when_moved": float(area[moved].mean()) if moved.any() else None,
        "area_term_when_still": float(area[still].mean()) if still.any() else None,
        "episode_length": float(live.sum(axis=1).mean()),
        "collisions": float((records["collided"] * live).sum(axis=1).mean()),
        "camera_action_given_navigation_action": action_given_navigation(records, live),
    }


NAVIGATION_NAMES = ("FORWARD", "LEFT", "RIGHT")
CAMERA_NAMES = ("KEEP", "LEFT", "RIGHT")


def action_given_navigation(records, live) -> dict:
    """{body action: {"share": % of live steps, camera action: % of those steps}}."""
    table = {}
    for navigation in range(kinematics.NUM_NAVIGATION_ACTIONS):
        steps = live & (records["navigation_action"] == navigation)
        row = {"share": float(steps.sum() / live.sum() * 100.0)}
        for camera in range(kinematics.NUM_CAMERA_ACTIONS):
            chosen = (steps & (records["camera_action"] == camera)).sum()
            row[CAMERA_NAMES[camera]] = float(chosen / steps.sum() * 100.0) if steps.any() else None
        table[NAVIGATION_NAMES[navigation]] = row
    return table


def markdown(rows: dict) -> str:
    lines = ["| camera | return | heuristic term | area term | turn penalty | motor use % | heuristic term per step "
             "(moved / still) | area term per step (moved / still) |", "|---|---|---|---|---|---|---|---|"]
    def pair(row, first, second):
        return " / ".join("-" if row[key] is None else f"{row[key]:.2f}" for key in (first, second))

    for name, row in rows.items():
        lines.append(f"| {name} | {row['return']:.1f} | {row['heuristic_term']:.1f} | {row['area_term']:.1f} | "
                     f"{row['turn_penalty']:.1f} | {row['motor_use']:.1f} | "
                     f"{pair(row, 'heuristic_term_when_moved', 'heuristic_term_when_still')} | "
                     f"{pair(row, 'area_term_when_moved', 'area_term_when_still')} |")
    return "\n".join(lines)


def action_markdown(rows: dict) -> str:
    """P(camera action | body action) in %, one row per camera (a body-locked camera: KEEP / LEFT / RIGHT),
    beside what the body did under that camera (its action shares, episode length, collisions)."""
    lines = ["| camera | body FORWARD / LEFT / RIGHT, % of steps | steps per episode | collisions per episode | "
             "camera KEEP / LEFT / RIGHT % when body FORWARD | ... when body LEFT | ... when body RIGHT |",
             "|---|---|---|---|---|---|---|"]
    for name, row in rows.items():
        given = row["camera_action_given_navigation_action"]
        shares = " / ".join(f"{given[navigation]['share']:.0f}" for navigation in NAVIGATION_NAMES)
        cells = [" / ".join("-" if given[navigation][camera] is None else f"{given[navigation][camera]:.0f}"
                            for camera in CAMERA_NAMES) for navigation in NAVIGATION_NAMES]
        body = f"{row['episode_length']:.0f} | {row['collisions']:.1f}"
        lines.append(f"| {name} | {shares} | {body} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--navigation", default="occant", choices=["fbe", "occant"])
    parser.add_argument("--family", default="houseexpo", choices=FAMILIES)
    parser.add_argument("--split", default="val", help="split of the family (transfer has only test)")
    parser.add_argument("--num-episodes", type=int, default=32)
    parser.add_argument("--steps", type=int, default=WorldConfig().step_budget)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--checkpoint", nargs="*", default=[],
                        help="run directories of python -m jaxcam.train: add their cameras")
    parser.add_argument("--out", default=None, help="write OUT.md and OUT.json")
    arguments = parser.parse_args(argv)
    command = "python -m experiments.camera_reward_terms " + " ".join(sys.argv[1:] if argv is None else argv)
    try:
        episode_set = episode_set_for(arguments.family, arguments.split, 3)
    except ValueError:
        print(f"error: no shipped 3-ON episode set for {arguments.family}/{arguments.split}; use --split test "
              "(houseexpo also has val)", file=sys.stderr)
        return 2
    episode_set = episode_module.subset(episode_set, arguments.num_episodes)
    agent = Agent.parse(f"{arguments.navigation}+fixed")
    scenario = ScenarioConfig(family=arguments.family, split=arguments.split, num_goals=3)
    # The planner the first checkpoint trained with (its masks and stride), so its camera plays as it learned.
    try:
        planner = load_agent(arguments.checkpoint[0]).planner if arguments.checkpoint else None
    except (ValueError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    wrapped, params = create(agent, scenario, episode_set=episode_set, planner=planner)
    episode_index = jnp.arange(episode_set.num_episodes, dtype=jnp.int32)
    keys = jax.vmap(lambda index: jax.random.fold_in(jax.random.PRNGKey(arguments.seed), index))(episode_index)
    cameras = {name: (rule_camera(name, wrapped.agent_config, wrapped.config.core.world.heading_step_degrees), None)
               for name in CAMERAS}
    for run_dir in arguments.checkpoint:
        try:
            camera, _ = load_camera_policy(run_dir, greedy=False)
        except (ValueError, OSError) as error:
            print(f"error: {error}", file=sys.stderr)
            return 2
        # A seed of a several-seed run is named with its run (RUN/seed-<s>).
        name = Path(run_dir).name
        label = f"{Path(run_dir).parent.name}/{name}" if name.startswith("seed-") else name
        cameras[f"expo ({label})"] = (camera, None)
    rows = {}
    for name, (camera, camera_params) in cameras.items():
        records = rollout_terms(wrapped, params, camera, camera.params if camera_params is None else camera_params,
                                episode_index, keys, arguments.steps)
        rows[name] = summarise(records, float(params.heuristic_scale), float(params.area_scale),
                               float(params.turn_penalty))
        print(name, json.dumps({key: value if value is None or isinstance(value, dict) else round(value, 3)
                                for key, value in rows[name].items()}), flush=True)
    table = (markdown(rows) + "\n\nCamera action given the body's upcoming action (world-frame camera actions: a "
             "camera locked to the body answers KEEP / LEFT / RIGHT to FORWARD / LEFT / RIGHT):\n\n"
             + action_markdown(rows))
    print(table)
    if arguments.out:
        out = Path(arguments.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        planning = wrapped.agent_config
        planner_note = (f" ({planning.planner} masks, planning stride {planning.planning_stride})"
                        if arguments.checkpoint else "")
        header = (f"Camera reward terms (Eq. 1: alpha = 10, beta = 1, turn penalty 1), {arguments.navigation} planner"
                  f"{planner_note}, "
                  f"{arguments.family}/{arguments.split}, first {episode_set.num_episodes} episodes of the 3-ON set, "
                  f"seed {arguments.seed}, {arguments.steps} steps. Per-episode sums, and per-step means on the "
                  f"steps the camera motor moved / stayed still.\n\nCommand: `{command}`\n\n")
        out.with_suffix(".md").write_text(header + table + "\n")
        out.with_suffix(".json").write_text(json.dumps({"command": command, "results": rows}, indent=1))
        print(f"written to {out}.md and .json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
