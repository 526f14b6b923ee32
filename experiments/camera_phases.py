"""Where a planner agent's steps go, per camera: searching for the current goal, approaching it once seen.

A moving camera can help the search (it sees more around the body) and cost the approach or the walk (the
map ahead of the body is built later, so the planner walks into unexplored cells that turn out blocked).
This plays rule agents on the same test episodes and counts, per episode, until it ends:

- ``search``: steps while the current goal has not been seen (``EnvState.goals_seen``);
- ``approach``: steps while it has, up to its FOUND;
- ``collisions``: FORWARD moves blocked by the ground truth;
- ``body turns``: the planner's TURN_LEFT / TURN_RIGHT;
- ``camera away``: steps with the camera off the body's heading; ``camera behind``: more than 90 deg off it;
- ``blind forward``: FORWARD moves whose target (``forward_step`` ahead of the body) was unexplored on the map;
- ``returns``: steps that end on ground the agent left more than ``RETURN_AFTER_STEPS`` steps before (squares of
  ``RETURN_SQUARE_METRES`` a side): backtracking, what a planner whose goal moves pays;
- ``path bends`` / ``goal switches``: steps on which the frontier field the agent follows turns its path by more than
  one heading step / more than 90 deg (the direction from the agent to ``geodesic.descent_target`` on the field
  before the step against after it, both fields planned to frontiers): the way to the exploration goal changed /
  the goal moved (the exact planner at stride 1, the rule agents' default; 0 for another planner);
- ``field lost``: steps that start with the agent's cell outside the followed field (+inf there: the field does
  not reach it, e.g. from a cell the built map's inflation covers), where the controller steps back onto the field
  or turns in place (``geodesic.navigation_action``; the same planners);

with SPL, success and progress, and each agent's change against the first agent of its planner on the same episodes
(``--agents`` in order: the first ``PLANNER+...`` is that planner's baseline), +- the paired standard error.

Command (2 CPU cores, 3 buckets: about 2-4 minutes an agent)::

    python -m experiments.camera_phases --out experiments/results/camera_phases_houseexpo

A trained camera plays beside the rule ones from its run directory (``--runs runs/expo-fbe-3seeds/seed-0 ...``),
compared with the first rule agent of its planner.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxcam import geodesic, kinematics
from jaxcam.agents import load_agent
from jaxcam.agents.planners import NO_GOAL, PlannerState
from jaxcam.episodes import subset
from jaxcam.evaluate import Evaluator, agent_step, episode_set_for, start_episode
from jaxcam.scenario import ScenarioConfig

COUNTS = ("search", "approach", "collisions", "body_turns", "camera_away", "camera_behind", "blind_forward", "returns",
          "path_bends", "goal_switches", "field_lost")
METRICS = ("spl", "success", "progress") + COUNTS
LABELS = {"spl": "SPL", "success": "success", "progress": "progress", "search": "search steps",
          "approach": "approach steps", "collisions": "collisions", "body_turns": "body turns",
          "camera_away": "camera away", "camera_behind": "camera behind", "blind_forward": "blind forward",
          "returns": "returns", "path_bends": "path bends", "goal_switches": "goal switches",
          "field_lost": "field lost"}
# A step "returns" when it ends in a square of this side last occupied more than this many steps before.
RETURN_SQUARE_METRES = 0.5
RETURN_AFTER_STEPS = 10


def phase_sweep(evaluator: Evaluator):
    """A jitted function (params, episode_index int32[B], keys [B]) -> per-episode counts (``COUNTS``), SPL,
    success and progress, for the evaluator's agent (its env, start and steps: ``jaxcam.evaluate``'s)."""
    wrapped, camera, num_steps = evaluator.wrapped, evaluator.camera, evaluator.num_steps
    world = wrapped.config.core.world
    square_cells = max(1, round(RETURN_SQUARE_METRES / world.cell_size))
    lookahead = wrapped.config.core.planner.lookahead_cells
    bend_cosine = math.cos(math.radians(world.heading_step_degrees))

    def follows_full_field(planner) -> bool:
        """The exact planner at stride 1: its followed field is on the map's own cells (static, at trace time)."""
        return isinstance(planner, PlannerState) and planner.following.shape == planner.visited.shape

    def path_direction(planner, position):
        """Unit (x, y) vector from ``position`` toward the descent target of the followed field (0 if none)."""
        cell = kinematics.position_cell(position, world.cell_size, planner.following.shape)
        delta = geodesic.descent_target(planner.following, cell, lookahead, world.cell_size) - position
        return delta / jnp.maximum(jnp.linalg.norm(delta), 1e-6)

    def path_turn_cosine(before, after, position):
        """The cosine of the turn of the path from ``position`` between the followed frontier fields before and
        after a step (1: no turn; also for a goal field, or another planner's state)."""
        if not follows_full_field(before):
            return jnp.float32(1.0)
        frontiers = (before.following_goal == NO_GOAL) & (after.following_goal == NO_GOAL)
        cosine = jnp.dot(path_direction(before, position), path_direction(after, position))
        return jnp.where(frontiers, cosine, 1.0)

    def field_lost(planner, position):
        """The followed field is +inf at the agent's cell (False for another planner's state)."""
        if not follows_full_field(planner):
            return jnp.bool_(False)
        cell = kinematics.position_cell(position, world.cell_size, planner.following.shape)
        return ~jnp.isfinite(planner.following[cell[0], cell[1]])

    def one_episode(params, episode_index, key):
        observation, state, camera_state, run_key = start_episode(wrapped, camera, params, episode_index, key)
        zero = jnp.zeros((), jnp.float32)
        counts = {name: zero for name in COUNTS}
        record = {"spl": zero, "success": zero, "progress": zero}
        rows, cols = state.env.global_map.shape
        # The step each square was last occupied (-inf: never), on squares of square_cells map cells.
        last_here = jnp.full((-(-rows // square_cells), -(-cols // square_cells)), -jnp.inf, jnp.float32)

        def body(carry, step_key):
            observation, state, camera_state, done, counts, record, last_here, step_number = carry
            pose, global_map = state.env.pose, state.env.global_map
            seen = state.env.goals_seen[state.env.goal_index]
            relative = kinematics.relative_camera_heading(pose, world)
            off_degrees = jnp.minimum(relative, world.heading_count - relative) * world.heading_step_degrees
            ahead = kinematics.position_cell(
                pose.position + world.forward_step * kinematics.heading_unit_vector(pose.body_heading, world),
                world.cell_size, global_map.shape)
            unknown_ahead = global_map[ahead[0], ahead[1]] == 0
            planner_before = state.planner
            lost = field_lost(planner_before, pose.position)
            observation, state, camera_state, _, terminated, truncated, info = agent_step(
                wrapped, camera, params, camera.params, observation, state, camera_state, step_key)
            cosine = path_turn_cosine(planner_before, state.planner, state.env.pose.position)
            live = (~done).astype(jnp.float32)
            action = info["navigation_action"]
            turn = (action == kinematics.TURN_LEFT) | (action == kinematics.TURN_RIGHT)
            cell = kinematics.position_cell(state.env.pose.position, world.cell_size, global_map.shape)
            square = cell // square_cells
            previous = last_here[square[0], square[1]]
            returned = jnp.isfinite(previous) & (step_number - previous > RETURN_AFTER_STEPS)
            last_here = last_here.at[square[0], square[1]].set(step_number)
            step = {"search": ~seen, "approach": seen, "collisions": info["collided"], "body_turns": turn,
                    "camera_away": off_degrees > 0, "camera_behind": off_degrees > 90,
                    "blind_forward": (action == kinematics.FORWARD) & unknown_ahead,
                    "returns": returned, "path_bends": cosine < bend_cosine, "goal_switches": cosine < 0.0,
                    "field_lost": lost}
            counts = {name: counts[name] + live * step[name].astype(jnp.float32) for name in COUNTS}
            ends_now = (terminated | truncated) & ~done
            record = {name: jnp.where(ends_now, info[name].astype(jnp.float32), value)
                      for name, value in record.items()}
            return (observation, state, camera_state, done | terminated | truncated, counts, record, last_here,
                    step_number + 1), None

        start_cell = kinematics.position_cell(state.env.pose.position, world.cell_size, (rows, cols)) // square_cells
        last_here = last_here.at[start_cell[0], start_cell[1]].set(0.0)
        carry = (observation, state, camera_state, jnp.bool_(False), counts, record, last_here, jnp.float32(1))
        carry, _ = jax.lax.scan(body, carry, jax.random.split(run_key, num_steps))
        return carry[4] | carry[5]

    return jax.jit(jax.vmap(one_episode, in_axes=(None, 0, 0)))


def play(agent, scenario: ScenarioConfig, episode_set, seed: int, num_buckets: int, batch_size: int,
         num_steps: int | None = None) -> dict:
    """Per-episode values (``METRICS``; SPL, success and progress x 100) of one agent (a rule agent's name, or a
    trained ``AgentPolicy`` of ``load_agent``), in the set's episode order; ``num_steps`` None: the episode's step
    budget."""
    evaluator = Evaluator(agent, scenario, episode_set, num_steps=num_steps, batch_size=batch_size, progress=False,
                          num_buckets=num_buckets)
    sweep = phase_sweep(evaluator)
    start = time.perf_counter()
    values = {name: np.zeros(episode_set.num_episodes) for name in METRICS}
    for params, set_indices in zip(evaluator.bucket_params, evaluator.bucket_episodes, strict=True):
        for first in range(0, len(set_indices), batch_size):
            chunk = np.asarray(set_indices[first: first + batch_size])
            fill = batch_size - len(chunk)
            padded = np.concatenate([chunk, np.repeat(chunk[-1:], fill)])
            local = np.concatenate([np.arange(first, first + len(chunk)), np.repeat(first + len(chunk) - 1, fill)])
            # The evaluation's key of each episode (``Evaluator``: fold_in(PRNGKey(seed), index in the set)).
            keys = jnp.stack([jax.random.fold_in(jax.random.PRNGKey(seed), int(index)) for index in padded])
            result = jax.tree_util.tree_map(np.asarray, sweep(params, jnp.asarray(local, jnp.int32), keys))
            for name in METRICS:
                values[name][chunk] = result[name][: len(chunk)]
    for name in ("spl", "success", "progress"):
        values[name] = values[name] * 100.0
    return {"agent": getattr(agent, "label", agent), "seconds": time.perf_counter() - start,
            "per_episode": {name: value.tolist() for name, value in values.items()},
            **{name: float(np.mean(value)) for name, value in values.items()}}


def paired(rows: list[dict]) -> list[dict]:
    """Each row with its change against its planner's first agent (``AGENT_change`` / ``_error``)."""
    baselines: dict[str, dict] = {}
    for row in rows:
        planner = row["agent"].split("+")[0]
        reference = baselines.setdefault(planner, row)
        for name in METRICS:
            if reference is row:
                row[f"{name}_change"] = row[f"{name}_error"] = None
                continue
            difference = np.asarray(row["per_episode"][name]) - np.asarray(reference["per_episode"][name])
            row[f"{name}_change"] = float(difference.mean())
            row[f"{name}_error"] = float(difference.std(ddof=1) / math.sqrt(difference.size))
    return rows


def markdown(rows: list[dict], command: str, family: str, num_episodes: int, seed: int) -> str:
    header = " | ".join(LABELS[name] for name in METRICS)
    lines = [f"Command: `{command}`", "",
             f"{family} test, the first {num_episodes} episodes of the shipped set, evaluation seed {seed}; the "
             "counts are steps per episode until it ends (search: the current goal not yet seen; approach: seen, "
             "up to its FOUND; collisions: blocked FORWARD moves; body turns: the planner's turns; camera away / "
             "behind: the camera off the body's heading / more than 90 deg off; blind forward: FORWARD moves onto a "
             f"cell unexplored on the map; returns: steps ending on ground left more than {RETURN_AFTER_STEPS} steps "
             f"before, in squares of {RETURN_SQUARE_METRES} m; path bends / goal switches: steps on which the followed "
             "frontier field turned the agent's path by more than one heading step / 90 deg; field lost: steps "
             "starting off the followed field). SPL, success and progress in %.", "",
             f"| agent | {header} |", "|---|" + "---|" * len(METRICS)]
    for row in rows:
        lines.append(f"| {row['agent']} | " + " | ".join(f"{row[name]:.1f}" for name in METRICS) + " |")
    lines += ["", "Change against the first agent of the same planner, per episode, +- its paired standard error:",
              "", f"| agent | {header} |", "|---|" + "---|" * len(METRICS)]
    for row in rows:
        if row["spl_change"] is None:
            continue
        lines.append(f"| {row['agent']} | " + " | ".join(
            f"{row[f'{name}_change']:+.1f} +- {row[f'{name}_error']:.1f}" for name in METRICS) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--agents", nargs="+",
                        default=["fbe+fixed", "fbe+heuristic", "fbe+spin", "occant+fixed", "occant+heuristic"])
    parser.add_argument("--runs", nargs="+", default=[],
                        help="trained run directories (a several-seed run's OUT/seed-<s>), played after --agents and "
                             "compared with the first of --agents of the same planner")
    parser.add_argument("--family", default="houseexpo")
    parser.add_argument("--num-episodes", type=int, default=200)
    parser.add_argument("--num-goals", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--num-buckets", type=int, default=3)
    parser.add_argument("--batch-size", type=int, default=100)
    parser.add_argument("--num-steps", type=int, default=None, help="steps per episode (default: its budget)")
    parser.add_argument("--out", required=True, help="writes OUT.md and OUT.json")
    arguments = parser.parse_args(argv)
    if arguments.num_episodes < 2:
        print("error: --num-episodes must be at least 2 (the paired standard error)", file=sys.stderr)
        return 2
    try:
        trained = [load_agent(run) for run in arguments.runs]
    except ValueError as error:  # a directory without a trained policy: the message names the fix
        print(f"error: {error}", file=sys.stderr)
        return 2
    command = "python -m experiments.camera_phases " + " ".join(sys.argv[1:] if argv is None else argv)
    scenario = ScenarioConfig(family=arguments.family, split="test", num_goals=arguments.num_goals)
    episode_set = episode_set_for(arguments.family, "test", arguments.num_goals)
    episode_set = subset(episode_set, min(arguments.num_episodes, episode_set.num_episodes))
    out = Path(arguments.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    rows = []
    for agent in [*arguments.agents, *trained]:
        rows.append(play(agent, scenario, episode_set, arguments.seed, arguments.num_buckets, arguments.batch_size,
                         arguments.num_steps))
        row = rows[-1]
        print(f"{row['agent']}: SPL {row['spl']:.1f} success {row['success']:.1f} search {row['search']:.0f} approach "
              f"{row['approach']:.0f} collisions {row['collisions']:.1f} ({row['seconds']:.0f} s)", flush=True)
        paired(rows)  # written as it goes
        out.with_suffix(".md").write_text(markdown(rows, command, arguments.family, episode_set.num_episodes,
                                                   arguments.seed))
        out.with_suffix(".json").write_text(json.dumps(rows, indent=1))
    print(f"written to {out.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
