"""The incremental frontier planner (``AgentConfig.planner = "incremental"``, issue 27): ``planners.plan``
with a step that costs what it observed.

``planners.plan`` (the exact reference) recomputes over the whole grid, every step, what changes only
where the map or the agent changed: the inflation of the built map, the frontier test, the
visited and collision masks, the fallback sources. Here they are derived only in windows: the
box each camera's mapper wrote this step (``mapping.box_origin``), a window around the agent
(visited cells, the collision map, the frontier exclusion disc, the path follower's cells), and
the goal's cell. What the wavefront needs of them is kept per planning cell
(``AgentConfig.planning_stride`` x stride map cells) as three bits, ``blocks``:

- ``NAVIGABLE``: holds a navigable cell of the built map (free or unexplored, obstacles inflated
  by the agent radius, bumped cells and cells past the scene's extent occupied);
- ``FRONTIER``: holds a frontier cell (known free beside an unexplored, unvisited cell, navigable,
  at least ``frontier_min_distance_cells`` from the agent);
- ``OPEN``: holds an unexplored, unvisited, navigable cell (the sources once no frontier is left);

with the number of ``FRONTIER`` planning cells. These are exactly ``planners.coarsen`` of the
reference's masks (tested), so the wavefront (restarted every ``replan_interval`` steps, relaxed
``relaxations_per_step`` rounds a step on the planning grid, the build swapped in when complete or
when the followed field loses the agent) and the path follower are the reference's.

What the reference reads over the whole grid and the incremental planner does not:

- the rounds of a settled build: once a round lowers nothing, the build is a fixed point, and it stays
  one while the free set only loses cells, so its later rounds until the next restart are left out
  (``geodesic.relax_unsettled_cells``; under vmap only the chunks of the batch that hold an unsettled
  build run);

- ``bumped`` and ``visited`` (bool[H, W], reset at every episode start) are one uint16 grid of
  marks, ``episode tag << 2 | VISITED | BUMPED``: a mark counts only while its tag is the
  episode's, so an episode start costs a counter increment, not a pass over the grid (the tag
  wraps after 16,384 episodes of one env; a cell marked that long ago and never touched since
  would count again);
- the followed field is a window of ``2 following_radius(stride) + 1`` planning cells cut out of the build
  around the agent when it is swapped in (the follower reads a few cells around the agent; the
  agent leaves the window only after 12-18 forward steps, 3.2 m each way, without a swap, and the field then
  counts as lost, so the next build that reaches the agent is swapped in).

Everything works on ONE environment and is jit- and vmap-able.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from flax import struct
from jax import lax

from jaxcam import geodesic
from jaxcam.agents import planners
from jaxcam.agents.planners import LOCAL_RADIUS, NO_GOAL
from jaxcam.config import AgentConfig
from jaxcam.grid import coarse_cells, inflation_offsets, window_indices
from jaxcam.kinematics import position_cell

# Bits of a planning cell in ``blocks``.
NAVIGABLE, FRONTIER, OPEN = 1, 2, 4
# Bits of a map cell's mark; the episode tag sits above them.
VISITED, BUMPED = 1, 2
TAG_SHIFT = 2
TAG_MODULUS = 1 << 14
# ``settled_goal`` of a build that its last round lowered (it needs more rounds).
UNSETTLED = -2
# Map cells around the agent's kept of a build when it is swapped in (``following``): 3.2 m at 0.05 m cells,
# the same reach at every planning stride.
FOLLOWING_RADIUS_CELLS = 64


def following_radius(stride: int) -> int:
    """Planning cells each side of the agent's kept of a build when it is swapped in."""
    return FOLLOWING_RADIUS_CELLS // stride


@struct.dataclass
class IncrementalPlannerState:
    """What the incremental planner carries between steps for one environment."""

    building: jax.Array  # float32[h, w] planning cells: the field being relaxed
    following: jax.Array  # float32[2F + 1, 2F + 1] planning cells: the followed field, around where it was swapped in
    following_origin: jax.Array  # int32[2]: the planning cell of following[0, 0]
    age: jax.Array  # int32: steps since ``building`` restarted
    building_goal: jax.Array  # int32: the goal index ``building`` has as its source, NO_GOAL for frontiers
    settled_goal: jax.Array  # int32: the goal index of the step whose round lowered nothing in ``building``
    # (no round is needed while it stays the goal; the goal's cell is part of the free set), UNSETTLED if it lowered
    following_goal: jax.Array  # int32: the goal index ``following`` has as its source, NO_GOAL for frontiers
    collisions: jax.Array  # int32: consecutive blocked FORWARD moves up to now
    blocks: jax.Array  # uint8[h, w]: NAVIGABLE | FRONTIER | OPEN per planning cell
    frontier_blocks: jax.Array  # int32: planning cells with FRONTIER
    marks: jax.Array  # uint16[H, W]: episode tag << TAG_SHIFT | VISITED | BUMPED per map cell
    episode_tag: jax.Array  # int32: the current episode's tag (marks of other tags count as unmarked)


def initial_state(shape, stride: int) -> IncrementalPlannerState:
    """The state before an episode's first step (the step sets it up) for a map of ``shape``."""
    planning = planners.planning_shape(shape, stride)
    size = 2 * following_radius(stride) + 1
    zero, no_goal = jnp.zeros((), jnp.int32), jnp.full((), NO_GOAL, jnp.int32)
    return IncrementalPlannerState(
        building=jnp.full(planning, jnp.inf, jnp.float32), following=jnp.full((size, size), jnp.inf, jnp.float32),
        following_origin=jnp.zeros(2, jnp.int32), age=zero, building_goal=no_goal,
        settled_goal=jnp.full((), UNSETTLED, jnp.int32), following_goal=no_goal,
        collisions=zero, blocks=jnp.zeros(planning, jnp.uint8), frontier_blocks=zero,
        marks=jnp.zeros(shape, jnp.uint16), episode_tag=zero)


def _inflation(world) -> tuple[tuple[tuple[int, int], ...], int]:
    """(the inflation stencil's offsets, its reach in cells)."""
    offsets = inflation_offsets(world.agent_radius, world.cell_size)
    return offsets, max(max(abs(row), abs(col)) for row, col in offsets)


@struct.dataclass
class Derived:
    """The reference's masks on a window of map cells (all bool[rows, cols])."""

    navigable: jax.Array  # built_map_free, bumped and past-extent cells occupied
    frontier: jax.Array  # planners.frontier_cells with navigable as free
    open: jax.Array  # unexplored, unvisited and navigable (the fallback sources)
    occupied: jax.Array  # the known obstacles (occupied, bumped, past the extent)
    navigable_goal: jax.Array  # navigable, and the goal cell where it is no known obstacle (plan()'s free)
    frontier_goal: jax.Array  # frontier with navigable_goal as free
    open_goal: jax.Array  # open with navigable_goal as free


def derive(global_map, marks, tag, start, shape, extent, agent_cell, goal_cell, agent_config: AgentConfig,
           world) -> Derived:
    """The reference's masks (``planners.plan``) on the map cells ``start + [0, shape)``, a window inside
    the grid read with dynamic slices (a gathered window fused into every shifted read of the stencils:
    the mapping.md trap). Cells past the window's edge count as off the grid (occupied), so a cell
    within the inflation's reach (or 1) of an edge is exact only where that edge is the grid's."""
    offsets, reach = _inflation(world)
    margin = max(reach, 1)  # the frontier test reads the 4 neighbours
    rows_count, cols_count = shape
    known = lax.dynamic_slice(global_map, (start[0], start[1]), shape)
    marks_window = lax.dynamic_slice(marks, (start[0], start[1]), shape)
    valid = (marks_window >> TAG_SHIFT).astype(jnp.int32) == tag
    bumped = valid & ((marks_window & BUMPED) != 0)
    visited = valid & ((marks_window & VISITED) != 0)
    rows = window_indices(start[0], rows_count, global_map.shape[0])[:, None]
    cols = window_indices(start[1], cols_count, global_map.shape[1])[None, :]
    known = jnp.where(bumped | (rows >= extent[0]) | (cols >= extent[1]), jnp.uint8(2), known)
    occupied = known == 2
    unexplored = (known == 0) & ~visited
    padded_occupied = jnp.pad(occupied, margin, constant_values=True)
    padded_unexplored = jnp.pad(unexplored, margin, constant_values=False)

    def shifted(padded, row_offset, col_offset):
        top, left = margin + row_offset, margin + col_offset
        return padded[top: top + rows_count, left: left + cols_count]

    blocked = occupied
    for row_offset, col_offset in offsets:
        blocked = blocked | shifted(padded_occupied, row_offset, col_offset)
    navigable = ~blocked
    beside = (shifted(padded_unexplored, -1, 0) | shifted(padded_unexplored, 1, 0)
              | shifted(padded_unexplored, 0, -1) | shifted(padded_unexplored, 0, 1))
    row_gap = rows.astype(jnp.float32) - agent_cell[0]
    col_gap = cols.astype(jnp.float32) - agent_cell[1]
    far = row_gap * row_gap + col_gap * col_gap >= agent_config.frontier_min_distance_cells**2
    known_free = known == 1
    goal = (rows == goal_cell[0]) & (cols == goal_cell[1])
    navigable_goal = navigable | (goal & ~occupied)
    return Derived(navigable=navigable, frontier=known_free & beside & navigable & far,
                   open=unexplored & navigable, occupied=occupied, navigable_goal=navigable_goal,
                   frontier_goal=known_free & beside & navigable_goal & far, open_goal=unexplored & navigable_goal)


def goal_masks(derive_at, goal_cell, shape, world) -> Derived:
    """The masks of the goal's cell alone (each field bool[1, 1])."""
    _, reach = _inflation(world)
    size = tuple(min(2 * max(reach, 1) + 1, count) for count in shape)
    start = jnp.clip(goal_cell - max(reach, 1), 0, jnp.array([shape[0] - size[0], shape[1] - size[1]], jnp.int32))
    local = goal_cell - start
    derived = derive_at(start, size)
    return jax.tree_util.tree_map(lambda mask: lax.dynamic_slice(mask, (local[0], local[1]), (1, 1)), derived)


def _pool(mask, stride: int):
    """bool[rows / stride, cols / stride]: any True in each planning cell. An OR of strided slices (one
    elementwise fusion with what produced the mask; a reduce recomputed the masks' chain, 3x slower)."""
    pooled = None
    for row in range(stride):
        for col in range(stride):
            part = mask[row::stride, col::stride]
            pooled = part if pooled is None else pooled | part
    return pooled


def block_bits(derived: Derived, stride: int):
    """uint8 planning cells of a window of map cells (a whole number of planning cells)."""
    return (NAVIGABLE * _pool(derived.navigable, stride) | FRONTIER * _pool(derived.frontier, stride)
            | OPEN * _pool(derived.open, stride)).astype(jnp.uint8)


def initial_blocks(planning, stride: int, extent, world):
    """uint8[h, w]: the planning cells of an empty map (everything unexplored) of a scene of ``extent``:
    navigable where no cell past the extent or off the grid lies within the inflation, OPEN there too."""
    _, reach = _inflation(world)

    def along(count, limit):
        first = jnp.arange(count, dtype=jnp.int32) * stride
        # A planning cell holds a navigable row when its rows meet [reach, limit - 1 - reach].
        return (first + stride - 1 >= reach) & (first <= limit - 1 - reach)

    navigable = along(planning[0], extent[0])[:, None] & along(planning[1], extent[1])[None, :]
    return jnp.where(navigable, jnp.uint8(NAVIGABLE | OPEN), jnp.uint8(0))


def update_marks(marks, tag, pose, collided, scene_occupancy, agent_config: AgentConfig, world):
    """The marks after a step, written in a window around the agent: VISITED within
    ``visited_radius`` of the position (``planners.near_position``), BUMPED on the obstacle cells
    the blocked move touched (``planners.mark_collision``)."""
    height, width = marks.shape
    reach = marks_reach(agent_config, world)
    size = (min(2 * reach + 1, height), min(2 * reach + 1, width))
    agent_cell = position_cell(pose.position, world.cell_size, marks.shape)
    first = jnp.clip(agent_cell - reach, 0, jnp.array([height - size[0], width - size[1]], jnp.int32))
    current = lax.dynamic_slice(marks, (first[0], first[1]), size)
    kept = jnp.where((current >> TAG_SHIFT).astype(jnp.int32) == tag, current & (VISITED | BUMPED), 0)
    rows = window_indices(first[0], size[0], height).astype(jnp.float32)[:, None]
    cols = window_indices(first[1], size[1], width).astype(jnp.float32)[None, :]
    cell = world.cell_size
    row_gap, col_gap = (rows + 0.5) * cell - pose.position[1], (cols + 0.5) * cell - pose.position[0]
    near = row_gap * row_gap + col_gap * col_gap <= agent_config.visited_radius * agent_config.visited_radius
    # planners.mark_collision on the window.
    angle = pose.body_heading.astype(jnp.float32) * jnp.float32(math.radians(world.heading_step_degrees))
    touch_reach = 0.5 * world.forward_step + world.agent_radius
    centre = (pose.position + 0.5 * world.forward_step * jnp.stack([jnp.cos(angle), jnp.sin(angle)])) / cell
    gap_x = jnp.maximum(jnp.abs(cols + 0.5 - centre[0]) - 0.5, 0.0)
    gap_y = jnp.maximum(jnp.abs(rows + 0.5 - centre[1]) - 0.5, 0.0)
    touched = gap_x * gap_x + gap_y * gap_y <= (touch_reach / cell) ** 2
    obstacle = lax.dynamic_slice(scene_occupancy, (first[0], first[1]), size)
    bits = kept | jnp.where(near, VISITED, 0) | jnp.where(collided & touched & obstacle, BUMPED, 0)
    new = (tag << TAG_SHIFT) | bits
    return lax.dynamic_update_slice(marks, new.astype(jnp.uint16), (first[0], first[1]))


def marks_reach(agent_config: AgentConfig, world) -> int:
    """Map cells from the agent's cell within which a step marks cells (visited, bumped)."""
    bump = 0.5 * world.forward_step + 0.5 * world.forward_step + world.agent_radius
    return math.ceil(max(agent_config.visited_radius, bump) / world.cell_size) + 1


def agent_reach(agent_config: AgentConfig, world) -> int:
    """Map cells from the agent's cell whose masks a step can change besides the mapper's boxes: the
    marks, the frontier exclusion disc where it was and where it is now, and the follower's window."""
    disc = agent_config.frontier_min_distance_cells + world.forward_step / world.cell_size + 1
    _, inflation_reach = _inflation(world)
    return max(marks_reach(agent_config, world), math.ceil(disc), LOCAL_RADIUS) + max(inflation_reach, 1)


def context_blocks(stride: int, world) -> int:
    """Planning cells of context around a window of masks: the stencils (inflation, frontier test) read
    that far into them."""
    _, reach = _inflation(world)
    return -(-max(reach, 1) // stride)


def update_blocks(blocks, frontier_blocks, wanted_first, count, derive_at, stride: int, world):
    """(blocks, frontier_blocks, Derived of the window, the window's first planning cell) after
    recomputing the ``count`` (static (rows, cols)) planning cells from ``wanted_first``.

    The masks are derived on a window ``context_blocks`` planning cells larger on every side, inside
    the grid; those outer planning cells are written only where they lie on the grid's edge (elsewhere
    their cells lack the stencils' context and they keep their bits)."""
    height, width = blocks.shape
    ring = context_blocks(stride, world)
    size = (min(count[0] + 2 * ring, height), min(count[1] + 2 * ring, width))
    first = jnp.clip(wanted_first - ring, 0, jnp.array([height - size[0], width - size[1]], jnp.int32))
    derived = derive_at(first * stride, (size[0] * stride, size[1] * stride))
    old = lax.dynamic_slice(blocks, (first[0], first[1]), size)

    def exact(axis):
        # In terms of the window's own (static) and the grid's indices: first == 0 where they agree.
        local = jnp.arange(size[axis], dtype=jnp.int32)
        last = height if axis == 0 else width
        grid_index = window_indices(first[axis], size[axis], last)
        return (((local >= ring) | (grid_index == local))
                & ((local < size[axis] - ring) | (grid_index - local + size[axis] == last)))

    new = jnp.where(exact(0)[:, None] & exact(1)[None, :], block_bits(derived, stride), old)
    blocks = lax.dynamic_update_slice(blocks, new, (first[0], first[1]))
    # Counted on the written window read back: counted on ``new``, XLA computed every mask a second time.
    written = lax.dynamic_slice(blocks, (first[0], first[1]), size)
    change = (jnp.count_nonzero(written & FRONTIER) - jnp.count_nonzero(old & FRONTIER)).astype(jnp.int32)
    return blocks, frontier_blocks + change, derived, first


def box_blocks(box_shape, stride: int, world) -> tuple[int, int]:
    """Planning cells a mapper box's window covers: the box and the inflation's margin around it."""
    _, reach = _inflation(world)
    margin = max(reach, 1)
    return tuple((size + 2 * margin - 1) // stride + 2 for size in box_shape)


def mask_changed(field, planning_free, changed, goal_planning_cells, stride: int):
    """``field`` at +inf on the non-free planning cells of the windows in ``changed`` ((first planning cell,
    static (rows, cols) in map cells) each) and of the episode's goals, elsewhere as it was.

    The planning cells' free set changes only there: in the windows whose masks a step derived again, and at
    a goal's cell, which the goal being planned to keeps free (the previous goal's cell loses that when the
    goal changes). Everywhere else the field holds the last step's output, which is +inf on that step's
    non-free cells (every cell ends a round relaxed, and a relaxed non-free cell is +inf; a field left out
    is the last step's masked one), so this equals ``where(planning_free, field, inf)`` over the grid."""
    for first, shape in changed:
        size = (shape[0] // stride, shape[1] // stride)
        window = lax.dynamic_slice(field, (first[0], first[1]), size)
        free = lax.dynamic_slice(planning_free, (first[0], first[1]), size)
        field = lax.dynamic_update_slice(field, jnp.where(free, window, jnp.inf), (first[0], first[1]))
    rows, cols = goal_planning_cells[:, 0], goal_planning_cells[:, 1]
    return field.at[rows, cols].set(jnp.where(planning_free[rows, cols], field[rows, cols], jnp.inf))


def runs_round(state: IncrementalPlannerState, goal_index, restart):
    """Whether the build runs its rounds this step: it restarts, or it is not settled under this goal. A
    settled build is a fixed point on a free set that only loses cells (the map's obstacles and bumps only
    grow within an episode, and the goal's cell stays the same one): its rounds would change nothing."""
    return restart | (state.settled_goal != goal_index)


def plan(
    navigation: str,
    state: IncrementalPlannerState,
    global_map,
    pose,
    episode_index,
    goal_index,
    goal_seen,
    episode_start,
    collided,
    episodes,
    scene_occupancy,
    core_config,
    agent_config: AgentConfig,
    scene_extent,
    box_origins,
    box_shape,
):
    """(new state, navigation action int32, found trigger int32): ``planners.plan`` for fbe / occant,
    its masks updated only in the windows that changed.

    ``box_origins``: int32[C, 2], the first cell of the box each camera's mapper wrote this step
    (``mapping.box_origin``), ``box_shape`` its static (rows, cols); ``scene_extent``: int32[2]. The
    other arguments are ``planners.plan``'s."""
    if navigation not in ("fbe", "occant"):
        raise ValueError(f"the incremental planner is for fbe and occant, got {navigation!r}")
    world = core_config.world
    stride = agent_config.planning_stride
    shape = global_map.shape
    if shape[0] % stride or shape[1] % stride:
        raise ValueError(f"the incremental planner needs a map whose sides are multiples of the planning stride "
                         f"{stride}, got {shape}; banks round their grids to 8 cells")
    planning = planners.planning_shape(shape, stride)
    agent_cell = position_cell(pose.position, world.cell_size, shape)
    planning_cell = coarse_cells(agent_cell, stride)
    goal_cell = episodes.goal_cells[episode_index, goal_index]
    extent = jnp.asarray(scene_extent, jnp.int32)

    # An episode starts with no marks (a new tag), the planning cells of an empty map and no field.
    tag = jnp.where(episode_start, jnp.mod(state.episode_tag + 1, TAG_MODULUS), state.episode_tag).astype(jnp.int32)
    blocks = jnp.where(episode_start, initial_blocks(planning, stride, extent, world), state.blocks)
    frontier_blocks = jnp.where(episode_start, 0, state.frontier_blocks).astype(jnp.int32)
    marks = update_marks(state.marks, tag, pose, collided, scene_occupancy, agent_config, world)

    def derive_at(first, window_shape):
        return derive(global_map, marks, tag, first, window_shape, extent, agent_cell, goal_cell, agent_config, world)

    # The planning cells under each mapper box, then around the agent (the frontier disc moved with it).
    _, inflation_reach = _inflation(world)
    margin = max(inflation_reach, 1)
    changed = []  # (first planning cell, static size) of every window whose cells were derived again
    for origin in box_origins:
        blocks, frontier_blocks, derived, first = update_blocks(
            blocks, frontier_blocks, coarse_cells(origin - margin, stride), box_blocks(box_shape, stride, world),
            derive_at, stride, world)
        changed.append((first, derived.navigable.shape))
    reach = agent_reach(agent_config, world)
    agent_count = (2 * reach // stride + 2,) * 2
    blocks, frontier_blocks, near, near_first = update_blocks(blocks, frontier_blocks,
                                                              coarse_cells(agent_cell - reach, stride),
                                                              agent_count, derive_at, stride, world)
    changed.append((near_first, near.navigable.shape))
    at_goal = goal_masks(derive_at, goal_cell, shape, world)

    # plan()'s sources on the planning grid: the goal cell stays free (and a source) under an inflated
    # obstacle, so its planning cell takes the goal cell's own masks too.
    goal_planning_cell = coarse_cells(goal_cell, stride)
    goal_block = ((jnp.arange(planning[0]) == goal_planning_cell[0])[:, None]
                  & (jnp.arange(planning[1]) == goal_planning_cell[1])[None, :])
    planning_free = ((blocks & NAVIGABLE) != 0) | (goal_block & at_goal.navigable_goal[0, 0])
    any_frontier = (frontier_blocks > 0) | at_goal.frontier_goal[0, 0]
    frontier_sources = ((blocks & FRONTIER) != 0) | (goal_block & at_goal.frontier_goal[0, 0])
    open_sources = ((blocks & OPEN) != 0) | (goal_block & at_goal.open_goal[0, 0])
    sources = jnp.where(goal_seen, goal_block & at_goal.navigable_goal[0, 0],
                        jnp.where(any_frontier, frontier_sources, open_sources))

    target_goal, restart = planners.build_target(state, goal_seen, goal_index, episode_start, agent_config)
    # A build restarts every replan_interval steps: under vmap on the CPU only the restarting envs write theirs.
    (building,) = geodesic.active_only(lambda _, free, start: (geodesic.initial_cells(free, start),),
                                       lambda kept, _, __: (kept,), carried=1)(state.building, planning_free, sources,
                                                                               restart)
    building = mask_changed(building, planning_free, changed, coarse_cells(episodes.goal_cells[episode_index], stride),
                            stride)
    building, lowered = geodesic.relax_unsettled_cells(building, planning_free, agent_config.relaxations_per_step,
                                                       runs_round(state, goal_index, restart), masked=True)
    settled_goal = jnp.where(lowered, UNSETTLED, goal_index).astype(jnp.int32)

    stale = episode_start | ((state.following_goal != NO_GOAL) & (state.following_goal != goal_index))
    following = jnp.where(stale, jnp.inf, state.following)
    following_goal = jnp.where(stale, NO_GOAL, state.following_goal)
    age = jnp.where(restart, 1, state.age + 1)
    complete = age >= agent_config.replan_interval
    reaches_agent = jnp.isfinite(building[planning_cell[0], planning_cell[1]])
    lost = ~jnp.isfinite(geodesic.lookup_window(following, state.following_origin, planning_cell))
    swap = reaches_agent & (complete | lost)
    radius = following_radius(stride)
    following = jnp.where(swap, geodesic.centred_window(building, planning_cell, radius, jnp.inf), following)
    following_origin = jnp.where(swap, planning_cell - radius, state.following_origin).astype(jnp.int32)
    following_goal = jnp.where(swap, target_goal, following_goal)

    # The follower's cells around the agent, from the window around it.
    near_local = agent_cell - near_first * stride
    free_here = geodesic.centred_window(near.navigable_goal, near_local, LOCAL_RADIUS, False)
    obstacles_here = geodesic.centred_window(near.occupied, near_local, LOCAL_RADIUS, True)
    origin = agent_cell - LOCAL_RADIUS
    local_position = pose.position - origin[::-1].astype(jnp.float32) * world.cell_size
    if stride == 1:
        window_field = geodesic.centred_window(following, agent_cell - following_origin, LOCAL_RADIUS, jnp.inf)
        path_cells = window_field[LOCAL_RADIUS, LOCAL_RADIUS]
    else:
        fine_frontiers = jnp.where(any_frontier, near.frontier_goal, near.open_goal)
        near_rows = window_indices(near_first[0] * stride, near.navigable.shape[0], shape[0])
        near_cols = window_indices(near_first[1] * stride, near.navigable.shape[1], shape[1])
        fine_goal = (near_rows == goal_cell[0])[:, None] & (near_cols == goal_cell[1])[None, :]
        fine_sources = jnp.where(following_goal == NO_GOAL, fine_frontiers, fine_goal) & near.navigable_goal
        coarse = geodesic.centred_window(following, planning_cell - following_origin,
                                         planners.coarse_window_radius(stride), jnp.inf)
        sources_here = geodesic.centred_window(fine_sources, near_local, LOCAL_RADIUS, False)
        window_field = planners.local_path_window(coarse, free_here, sources_here, agent_cell, stride)
        path_cells = window_field[LOCAL_RADIUS, LOCAL_RADIUS]
    action = geodesic.navigation_action(window_field * world.cell_size, local_position, pose.body_heading,
                                        core_config, obstacles=obstacles_here)

    collisions, found_trigger = planners.found_call(state.collisions, episode_start, collided, goal_seen, goal_index,
                                                    following_goal, target_goal, complete, building, planning_cell,
                                                    path_cells, world, agent_config)
    new_state = IncrementalPlannerState(
        building=building, following=following, following_origin=following_origin, age=age,
        building_goal=target_goal, settled_goal=settled_goal, following_goal=following_goal, collisions=collisions,
        blocks=blocks, frontier_blocks=frontier_blocks, marks=marks, episode_tag=tag)
    return new_state, action, found_trigger
