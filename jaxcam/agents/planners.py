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

With ``AgentConfig.planning_stride = 2`` the wavefront runs on a planning grid of 2 x 2 map
cells (``coarsen``) and the agent follows ``local_path_field``, a window of the map's own
cells around it seeded by the planning field (docs/design/environment.md has the SPL it keeps).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from flax import struct
from jax import lax

from jaxcam import geodesic
from jaxcam.config import AgentConfig
from jaxcam.episodes import EpisodeBank
from jaxcam.grid import coarse_cells
from jaxcam.kinematics import position_cell

NAVIGATION_POLICIES = ("oracle", "fbe", "occant")
MAPPER_OF = {"oracle": "depth", "fbe": "depth", "occant": "anticipated"}


@struct.dataclass
class PlannerState:
    """What a planner carries between steps for one environment."""

    following: jax.Array  # float32[H, W] cells: the field the agent descends
    building: jax.Array  # float32[H, W] cells: the field being relaxed
    age: jax.Array  # int32: steps since ``building`` restarted
    building_goal: jax.Array  # int32: the goal index ``building`` has as its source, NO_GOAL for frontiers
    following_goal: jax.Array  # int32: the goal index ``following`` has as its source, NO_GOAL for frontiers
    collisions: jax.Array  # int32: consecutive blocked FORWARD moves up to now
    bumped: jax.Array  # bool[H, W]: obstacle cells found by collisions (the collision map)
    visited: jax.Array  # bool[H, W]: cells within visited_radius of a past position


# The source of a field made of frontiers rather than a goal.
NO_GOAL = -1

# Why a planner calls FOUND (``plan``'s ``found_trigger``; the reference's three triggers, SPEC 1).
NOT_CALLED, PATH_SHORT, PLANNING_FAILED, COLLISIONS = 0, 1, 2, 3
FOUND_TRIGGERS = ("not called", "path short", "planning failed", "collisions")


def planning_shape(shape, stride: int) -> tuple[int, int]:
    """The planning grid of a map of ``shape`` at ``stride`` cells per planning cell (the last
    planning cells may reach past the map)."""
    return -(-shape[0] // stride), -(-shape[1] // stride)


def initial_planner_state(shape, stride: int) -> PlannerState:
    """The state at an episode's start for a map of ``shape``; the fields are on the planning grid
    (``AgentConfig.planning_stride``)."""
    infinity = jnp.full(planning_shape(shape, stride), jnp.inf, jnp.float32)
    no_goal = jnp.full((), NO_GOAL, jnp.int32)
    return PlannerState(following=infinity, building=infinity, age=jnp.zeros((), jnp.int32),
                        building_goal=no_goal, following_goal=no_goal, collisions=jnp.zeros((), jnp.int32),
                        bumped=jnp.zeros(shape, bool), visited=jnp.zeros(shape, bool))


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


def coarsen(mask, stride: int):
    """bool[planning grid]: planning cells holding any True cell of ``mask`` (bool[H, W])."""
    if stride == 1:
        return mask
    height, width = planning_shape(mask.shape, stride)
    padded = jnp.pad(mask, ((0, height * stride - mask.shape[0]), (0, width * stride - mask.shape[1])))
    return padded.reshape(height, stride, width, stride).any(axis=(1, 3))


# Cells around the agent where the path follower reads the field at a planning stride: it looks
# PlannerConfig.lookahead_cells (4) ahead and FORWARD sweeps 0.25 m (about 3 cells).
LOCAL_RADIUS = 8


def refine(field, stride: int):
    """float32[rows * stride, cols * stride] map cells: a planning-grid field (planning cells)
    on the map's cells. Each cell takes the least, over the 3 x 3 planning cells around its own,
    of that cell's distance (in map cells) plus the straight line from the cell's centre to that
    planning cell's centre (copying each planning cell's value onto its cells would leave
    plateaus the path follower cannot descend)."""
    rows, cols = field.shape
    padded = jnp.pad(field, 1, constant_values=jnp.inf) * stride
    # Offsets (map cells) of each cell's centre from the centre of its planning cell.
    within = jnp.arange(stride, dtype=jnp.float32) + 0.5 - 0.5 * stride
    best = jnp.full((rows, stride, cols, stride), jnp.inf, jnp.float32)
    for row_step in (-1, 0, 1):
        for col_step in (-1, 0, 1):
            neighbour = padded[1 + row_step : 1 + row_step + rows, 1 + col_step : 1 + col_step + cols]
            gap = jnp.sqrt((within[:, None] - row_step * stride) ** 2 + (within[None, :] - col_step * stride) ** 2)
            best = jnp.minimum(best, neighbour[:, None, :, None] + gap[None, :, None, :])
    return best.reshape(rows * stride, cols * stride)


def local_path_field(following, free, sources, agent_cell, stride: int, radius: int = LOCAL_RADIUS):
    """float32[2r + 1, 2r + 1] map cells around ``agent_cell``: the field the path follower
    descends at a planning stride.

    The refined planning field (``refine``) is only right up to a planning cell: it ignores the
    map's obstacles inside one, and at a door's edge it left two cells of equal value, where the
    follower stopped for good. So the window's distances are recomputed on the map's own cells:
    its border cells keep the refined values, its sources (frontiers or the goal) are 0, and 2r
    relaxations carry them inward around the obstacles (``geodesic.relax_window``). Off the map
    is +inf. ``local_path_window`` does it on windows already cut out."""
    coarse = geodesic.centred_window(following, coarse_cells(agent_cell, stride), coarse_window_radius(stride, radius),
                                     jnp.inf)
    return local_path_window(coarse, geodesic.centred_window(free, agent_cell, radius, False),
                             geodesic.centred_window(sources, agent_cell, radius, False), agent_cell, stride, radius)


def coarse_window_radius(stride: int, radius: int = LOCAL_RADIUS) -> int:
    """Planning cells around the agent's that ``local_path_window`` reads of the planning field."""
    return -(-radius // stride) + 1


def local_path_window(coarse, window_free, window_sources, agent_cell, stride: int, radius: int = LOCAL_RADIUS):
    """``local_path_field`` from its windows: ``coarse`` float32[2c + 1, 2c + 1] planning cells
    centred on the agent's planning cell (c = ``coarse_window_radius``, +inf off the map),
    ``window_free`` and ``window_sources`` bool[2r + 1, 2r + 1] map cells centred on ``agent_cell``."""
    coarse_radius = coarse_window_radius(stride, radius)
    # The fine window starts ``offset`` cells into the refined coarse window (which starts on a planning cell).
    offset = agent_cell % stride + coarse_radius * stride - radius
    size = 2 * radius + 1
    refined = lax.dynamic_slice(refine(coarse, stride), (offset[0], offset[1]), (size, size))
    border = jnp.ones((size, size), bool).at[1:-1, 1:-1].set(False)
    start = jnp.where(window_sources, 0.0, jnp.where(border, refined, jnp.inf))
    return geodesic.relax_window(start, window_free, 2 * radius)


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


def found_call(collisions, episode_start, collided, goal_seen, goal_index, following_goal, target_goal, complete,
               building, planning_cell, path_cells, world, agent_config):
    """(blocked moves in a row, the FOUND trigger) of one step, for the exact and the incremental planner alike
    (``FOUND_TRIGGERS``: the reference's three, for a goal already seen)."""
    collisions = jnp.where(episode_start | ~collided, 0, collisions + 1).astype(jnp.int32)
    planning_goal = goal_seen & (following_goal == goal_index)
    # A completed plan to the goal that reaches neither the agent's planning cell nor one beside
    # it (the agent can stand in an inflated obstacle cell of the built map, never in a wall).
    neighbourhood = geodesic.centred_window(building, planning_cell, 1, jnp.inf)
    failed = goal_seen & (target_goal == goal_index) & complete & ~jnp.isfinite(neighbourhood).any()
    trigger = jnp.select(
        [planning_goal & (path_cells * world.cell_size < agent_config.found_call_distance), failed,
         goal_seen & (collisions >= agent_config.found_call_collisions)],
        [PATH_SHORT, PLANNING_FAILED, COLLISIONS], NOT_CALLED).astype(jnp.int32)
    return collisions, trigger


def build_target(planner_state, goal_seen, goal_index, episode_start, agent_config: AgentConfig):
    """(the goal index the build plans to, int32: the current goal once seen, else NO_GOAL for frontiers;
    whether the build restarts this step: ``replan_interval`` steps old, a new target or an episode start).
    Both planners' rule (this one and ``agents.incremental``)."""
    target_goal = jnp.where(goal_seen, goal_index, NO_GOAL).astype(jnp.int32)
    restart = (planner_state.age >= agent_config.replan_interval) | (target_goal != planner_state.building_goal)
    return target_goal, restart | episode_start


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
    """(new PlannerState, navigation action int32, found trigger int32) for one environment.

    The found trigger is the reason the planner calls FOUND (``EpisodeConfig.found_rule =
    "agent"``), ``NOT_CALLED`` (0) when it does not. As in the reference (ActiveCamera
    ``common/utils.py``), it calls FOUND only for a goal already seen, and then when its planned
    path to it is shorter than ``agent_config.found_call_distance`` (``PATH_SHORT``), when a
    completed plan to it does not reach the agent (``PLANNING_FAILED``: the goal is cut off on
    the built map), or after ``agent_config.found_call_collisions`` blocked moves in a row
    (``COLLISIONS``).

    Each field remembers the goal index it was planned for: once a goal is found, the next one
    is planned afresh (the found goal's field, where the agent stands at distance 0, is dropped
    at once).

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
        short = field[agent_cell[0], agent_cell[1]] < agent_config.found_call_distance
        return planner_state, action, jnp.where(short, PATH_SHORT, NOT_CALLED).astype(jnp.int32)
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
    goal_cell = episodes.goal_cells[episode_index, goal_index]
    goal = (jnp.arange(shape[0])[:, None] == goal_cell[0]) & (jnp.arange(shape[1])[None, :] == goal_cell[1])
    # The goal cell stays a source even where a mapped obstacle's inflation covers it (goals lie
    # on navigable cells of the ground truth).
    free = geodesic.built_map_free(global_map, world.agent_radius, world.cell_size) | (goal & ~known_obstacles)
    agent_cell = position_cell(pose.position, world.cell_size, shape)
    visited = jnp.where(episode_start, False, planner_state.visited)
    visited = visited | near_position(shape, pose.position, agent_config.visited_radius, world.cell_size)
    frontiers = frontier_cells(global_map, free, agent_cell, agent_config.frontier_min_distance_cells, visited)
    # Nothing left to explore but the goal unseen: head for any unexplored navigable cell.
    frontiers = jnp.where(jnp.any(frontiers), frontiers, (global_map == 0) & ~visited & free)
    sources = jnp.where(goal_seen, goal, frontiers)
    target_goal, restart = build_target(planner_state, goal_seen, goal_index, episode_start, agent_config)
    # The wavefront runs on the planning grid (the map itself at stride 1).
    stride = agent_config.planning_stride
    planning_free = coarsen(free, stride)
    planning_cell = coarse_cells(agent_cell, stride)
    building = jnp.where(restart, geodesic.initial_cells(planning_free, coarsen(sources & free, stride)),
                         planner_state.building)
    building = geodesic.relax_cells(building, planning_free, agent_config.relaxations_per_step)
    # A field planned to another goal than the current one (the goal just found) is dropped: the
    # agent would stand at distance 0 on it and call FOUND at once.
    stale = episode_start | ((planner_state.following_goal != NO_GOAL) & (planner_state.following_goal != goal_index))
    following = jnp.where(stale, jnp.inf, planner_state.following)
    following_goal = jnp.where(stale, NO_GOAL, planner_state.following_goal)
    # Swap in the new field once its build is complete (the next step restarts it), or at
    # once when only the new one reaches the agent; swapping partial fields every step made
    # the agent dither between frontiers.
    age = jnp.where(restart, 1, planner_state.age + 1)
    complete = age >= agent_config.replan_interval
    reaches_agent = jnp.isfinite(building[planning_cell[0], planning_cell[1]])
    lost = ~jnp.isfinite(following[planning_cell[0], planning_cell[1]])
    swap = reaches_agent & (complete | lost)
    following = jnp.where(swap, building, following)
    following_goal = jnp.where(swap, target_goal, following_goal)
    if stride == 1:
        path_cells = following[agent_cell[0], agent_cell[1]]
        action = geodesic.navigation_action(following * world.cell_size, pose.position, pose.body_heading,
                                            core_config, obstacles=known_obstacles)
    else:
        # The follower reads a window of the map's cells around the agent (local_path_field), the
        # sources of the field it follows (the goal once seen, else the frontiers).
        window = local_path_field(following, free, jnp.where(following_goal == NO_GOAL, frontiers, goal) & free,
                                  agent_cell, stride)
        origin = agent_cell - LOCAL_RADIUS
        local_position = pose.position - origin[::-1].astype(jnp.float32) * world.cell_size
        path_cells = window[LOCAL_RADIUS, LOCAL_RADIUS]
        action = geodesic.navigation_action(
            window * world.cell_size, local_position, pose.body_heading, core_config,
            obstacles=geodesic.centred_window(known_obstacles, agent_cell, LOCAL_RADIUS, True))
    collisions, found_trigger = found_call(planner_state.collisions, episode_start, collided, goal_seen, goal_index,
                                           following_goal, target_goal, complete, building, planning_cell,
                                           path_cells, world, agent_config)
    new_state = PlannerState(
        following=following,
        building=building,
        age=age,
        building_goal=target_goal,
        following_goal=following_goal,
        collisions=collisions,
        bumped=bumped,
        visited=visited,
    )
    return new_state, action, found_trigger
