"""Planner-based navigation policies (paper Sec. 4.2): oracle, fbe and occant.

- ``oracle``: follows the ground-truth distance field of the current goal (the episode bank
  holds it), so it knows the map and the goal positions; it justifies the 500-step budget.
- ``fbe``: frontier-based exploration on the map built by the ``depth`` mapper. The
  distance field has every frontier cell (known free beside unexplored, farther than
  sqrt(30) cells from the agent; ref) as a source, so descending it walks to the nearest
  frontier; once the current goal has been seen, the goal cell is the only source.
- ``occant``: the same planner on the map of the ``anticipated`` mapper.

The wavefront on the built map is the expensive part, and under ``vmap`` a per-env "replan
now?" branch would run for every env on every step anyway. So the planner is *anytime*: each
step runs ``relaxations_per_step`` wavefront rounds on a field being built, restarted from
its sources every ``replan_interval`` steps (and when the target switches from frontiers to
the goal, and at episode start). The agent follows the newest field that already reaches
it. Each step therefore costs the same fixed work, and the field tracks the map with a lag
of at most ``replan_interval`` steps. A collision map (cells found by bumping into them)
joins the built map, as in Active Neural SLAM.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from flax import struct

from jaxcam import geodesic
from jaxcam.config import AgentConfig
from jaxcam.episodes import EpisodeBank
from jaxcam.kinematics import position_cell

NAVIGATION_POLICIES = ("oracle", "fbe", "occant")
MAPPER_OF = {"oracle": "depth", "fbe": "depth", "occant": "anticipated"}


@struct.dataclass
class PlannerState:
    """What a planner carries between steps for one environment."""

    following: jax.Array  # float32[H, W] cells: the field the agent descends
    building: jax.Array  # float32[H, W] cells: the field being relaxed
    age: jax.Array  # int32: steps since ``building`` restarted
    target_is_goal: jax.Array  # bool: ``building`` has the goal as source (else frontiers)
    following_is_goal: jax.Array  # bool: ``following`` has the goal as source
    bumped: jax.Array  # bool[H, W]: obstacle cells found by collisions (the collision map)
    visited: jax.Array  # bool[H, W]: cells within visited_radius of a past position


def initial_planner_state(shape) -> PlannerState:
    infinity = jnp.full(shape, jnp.inf, jnp.float32)
    return PlannerState(following=infinity, building=infinity, age=jnp.zeros((), jnp.int32),
                        target_is_goal=jnp.zeros((), bool), following_is_goal=jnp.zeros((), bool),
                        bumped=jnp.zeros(shape, bool),
                        visited=jnp.zeros(shape, bool))


def mark_collision(bumped, scene_occupancy, pose, collided, world):
    """The collision map after a step: where FORWARD was blocked, the obstacle cells touching
    the swept disc ahead become known (a bump sensor). Depth readings nearer than min_depth
    are invalid, so an obstacle met at close range may never reach the built map otherwise,
    and the planner would drive into it forever (Active Neural SLAM keeps such a map too)."""
    angle = pose.body_heading.astype(jnp.float32) * jnp.float32(math.radians(world.heading_step_degrees))
    # The disc around the move's midpoint that holds the whole swept capsule.
    reach = 0.5 * world.forward_step + world.agent_radius
    centre = (pose.position + 0.5 * world.forward_step * jnp.stack([jnp.cos(angle), jnp.sin(angle)])) / world.cell_size
    height, width = bumped.shape
    gap_x = jnp.maximum(jnp.abs(jnp.arange(width, dtype=jnp.float32)[None, :] + 0.5 - centre[0]) - 0.5, 0.0)
    gap_y = jnp.maximum(jnp.abs(jnp.arange(height, dtype=jnp.float32)[:, None] + 0.5 - centre[1]) - 0.5, 0.0)
    touched = gap_x * gap_x + gap_y * gap_y <= (reach / world.cell_size) ** 2
    return bumped | (collided & touched & scene_occupancy)


def near_position(shape, position, radius: float, cell_size: float):
    """bool[H, W]: cells whose centre lies within ``radius`` metres of ``position``."""
    rows = (jnp.arange(shape[0], dtype=jnp.float32)[:, None] + 0.5) * cell_size - position[1]
    cols = (jnp.arange(shape[1], dtype=jnp.float32)[None, :] + 0.5) * cell_size - position[0]
    return rows * rows + cols * cols <= radius * radius


def frontier_cells(global_map, free, agent_cell, min_distance_cells: float, visited=None):
    """bool[H, W]: known-free cells beside an unexplored one (4-neighbourhood), navigable on
    the built map and at least ``min_distance_cells`` (Euclidean) from the agent. Unexplored
    cells the agent has stood next to (``visited``) do not make frontiers."""
    unexplored = global_map == 0
    if visited is not None:
        unexplored = unexplored & ~visited
    padded = jnp.pad(unexplored, 1, constant_values=False)
    height, width = global_map.shape
    beside = (padded[:-2, 1:-1] | padded[2:, 1:-1] | padded[1:-1, :-2] | padded[1:-1, 2:])[:height, :width]
    rows = jnp.arange(height, dtype=jnp.float32)[:, None] - agent_cell[0]
    cols = jnp.arange(width, dtype=jnp.float32)[None, :] - agent_cell[1]
    far = rows * rows + cols * cols >= min_distance_cells**2
    return (global_map == 1) & beside & free & far


def plan(
    navigation: str,
    planner_state: PlannerState,
    global_map,
    pose,
    episode_index,
    goal_index,
    goal_seen,
    episode_start,
    collided,
    episodes: EpisodeBank,
    scene_occupancy,
    core_config,
    agent_config: AgentConfig,
    scene_extent=None,
):
    """(new PlannerState, navigation action int32, calls FOUND bool) for one environment.

    The FOUND call is the reference's rule (``EpisodeConfig.found_rule = "agent"``): the goal has
    been seen and the planned path to it is shorter than ``agent_config.found_call_distance``.

    ``goal_seen``: the current goal has been visible; ``episode_start``: this is the first
    step of an episode (fields of the previous one are dropped); ``collided``: the last
    FORWARD was blocked; ``scene_occupancy``: the ground truth, read by the oracle and by the
    bump sensor of the collision map (only the cells the agent touched); ``scene_extent``:
    int32[2], the scene's true (rows, cols) in a padded bank: cells past it are planned as
    occupied (as off the grid), so plans do not depend on how much padding the bank has
    (unexplored padding would otherwise count as navigable; ``jaxcam.buckets``).
    """
    world = core_config.world
    if navigation == "oracle":
        field = episodes.goal_fields[episode_index, goal_index]
        action = geodesic.navigation_action(field, pose.position, pose.body_heading, core_config,
                                            obstacles=scene_occupancy)
        agent_cell = position_cell(pose.position, world.cell_size, field.shape)
        calls_found = field[agent_cell[0], agent_cell[1]] < agent_config.found_call_distance
        return planner_state, action, calls_found
    if navigation not in NAVIGATION_POLICIES:
        raise ValueError(f"unknown navigation policy {navigation!r}; use one of {', '.join(NAVIGATION_POLICIES)}")
    shape = global_map.shape
    bumped = jnp.where(episode_start, False, planner_state.bumped)
    bumped = mark_collision(bumped, scene_occupancy, pose, collided, world)
    outside = bumped
    if scene_extent is not None:
        outside = outside | ((jnp.arange(shape[0])[:, None] >= scene_extent[0])
                             | (jnp.arange(shape[1])[None, :] >= scene_extent[1]))
    global_map = jnp.where(outside, jnp.uint8(2), global_map)
    known_obstacles = global_map == 2
    free = geodesic.built_map_free(global_map, world.agent_radius, world.cell_size)
    agent_cell = position_cell(pose.position, world.cell_size, shape)
    visited = jnp.where(episode_start, False, planner_state.visited)
    visited = visited | near_position(shape, pose.position, agent_config.visited_radius, world.cell_size)
    frontiers = frontier_cells(global_map, free, agent_cell, agent_config.frontier_min_distance_cells, visited)
    # Nothing left to explore but the goal unseen: head for any unexplored navigable cell.
    frontiers = jnp.where(jnp.any(frontiers), frontiers, (global_map == 0) & ~visited & free)
    goal_cell = episodes.goal_cells[episode_index, goal_index]
    goal = (jnp.arange(shape[0])[:, None] == goal_cell[0]) & (jnp.arange(shape[1])[None, :] == goal_cell[1])
    sources = jnp.where(goal_seen, goal, frontiers)
    restart = (planner_state.age >= agent_config.replan_interval) | (goal_seen != planner_state.target_is_goal)
    restart = restart | episode_start
    building = jnp.where(restart, geodesic.initial_cells(free, sources), planner_state.building)
    building = geodesic.relax_cells(building, free, agent_config.relaxations_per_step)
    following = jnp.where(episode_start, jnp.inf, planner_state.following)
    # Swap in the new field once its build is complete (the next step restarts it), or at
    # once when only the new one reaches the agent; swapping partial fields every step made
    # the agent dither between frontiers.
    age = jnp.where(restart, 1, planner_state.age + 1)
    complete = age >= agent_config.replan_interval
    reaches_agent = jnp.isfinite(building[agent_cell[0], agent_cell[1]])
    lost = ~jnp.isfinite(following[agent_cell[0], agent_cell[1]])
    swap = reaches_agent & (complete | lost)
    following = jnp.where(swap, building, following)
    following_is_goal = jnp.where(swap, goal_seen, planner_state.following_is_goal & ~episode_start)
    calls_found = (goal_seen & following_is_goal
                   & (following[agent_cell[0], agent_cell[1]] * world.cell_size < agent_config.found_call_distance))
    action = geodesic.navigation_action(following * world.cell_size, pose.position, pose.body_heading, core_config,
                                        obstacles=known_obstacles)
    new_state = PlannerState(
        following=following,
        building=building,
        age=age,
        target_is_goal=goal_seen,
        following_is_goal=following_is_goal,
        bumped=bumped,
        visited=visited,
    )
    return new_state, action, calls_found
