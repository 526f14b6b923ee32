"""The heuristic module: the direction worth looking at (paper Sec. 3.2 and Alg. 1; ``HeuristicConfig``).

K points lie on a circle of radius r around the agent, at world angles camera + 2 pi i / K
(i = 0 is the camera direction; ref). A point is *explorable* when its cell of the built global
map is unexplored and its geodesic distance from the agent on the built map (free and
unexplored cells navigable; as in the reference, occupied cells block without inflation, and a
small patch around each point is free) is below gamma = gamma_factor * r: nothing blocks the
way there, and looking at it shows unknown space.
theta* is the explorable point nearest to the camera direction, searched both ways: i = 0,
then i = 1 (left, counter-clockwise) before i = K - 1 (right), then 2 before K - 2, and so on;
a tie between the two sides goes to the left. If no point is explorable, theta* is the body
direction shifted by +fallback_shift for an upcoming TURN_LEFT, -fallback_shift for TURN_RIGHT,
and not shifted otherwise (ref; the paper uses the body direction).

theta* is also kept as a world point, ``target_point``: the chosen circle point, or for the
fallback the point at radius r in the fallback direction (ref: ``camera_he_goal_action_before``).
The camera reward measures the angle from the camera to that same point before and after the
step (paper Eq. 1 as the reference code computes it; ``jaxcam.rewards.heuristic_term``).

The geodesic distances need only the window of cells within gamma of the agent: the bounded
wavefront (``geodesic.bounded_distance_field``, R = ceil(gamma / cell) relaxations) on the
built map of that window alone, and only when some circle point is unexplored (otherwise no
point can be explorable; under vmap ``geodesic.active_only`` runs it for those envs alone).

The networks receive theta* relative to the camera, discretised: ``relative_bin`` is
floor((theta* - camera angle, wrapped to [0, 2 pi)) / (2 pi / direction_bins)), i.e. with the
defaults 36 bins of 10 deg, bin 0 = [0, 10) deg counter-clockwise from the camera.

Everything works on ONE environment and is jit- and vmap-able.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from jax import lax

from jaxcam import geodesic, kinematics
from jaxcam.config import CoreConfig
from jaxcam.grid import coarse_cells, window_indices


@struct.dataclass
class HeuristicResult:
    """What the heuristic module found for one environment.

    theta_star: float32[] world angle (radians, in [0, 2 pi)) of the heuristic direction.
    relative_bin: int32[] in [0, direction_bins): theta* relative to the camera, discretised.
    explorable: bool[K] per point (i = 0 at the camera direction, counter-clockwise).
    point_distances: float32[K] geodesic distance (m) from the agent on the built map; +inf
        where unreachable or at least gamma away (only distances below gamma are computed), and
        at every point when none is unexplored (then nothing is explorable, and the wavefront is
        left out).
    point_angles: float32[K] world angle (radians, in [0, 2 pi)) of each point.
    target_point: float32[2] world (x, y) metres of theta*'s point, ``radius`` from the agent.
    """

    theta_star: jax.Array
    relative_bin: jax.Array
    explorable: jax.Array
    point_distances: jax.Array
    point_angles: jax.Array
    target_point: jax.Array


def empty_result(config: CoreConfig) -> HeuristicResult:
    """A result of the right shapes and dtypes (nothing explorable, theta* = 0), e.g. for the
    initial state of a scan carry."""
    points = config.heuristic.num_points
    return HeuristicResult(
        theta_star=jnp.float32(0.0),
        relative_bin=jnp.int32(0),
        explorable=jnp.zeros((points,), bool),
        point_distances=jnp.full((points,), jnp.inf, jnp.float32),
        point_angles=jnp.zeros((points,), jnp.float32),
        target_point=jnp.zeros((2,), jnp.float32),
    )


def search_order(num_points: int) -> np.ndarray:
    """int32[K]: the point indices in the order theta* tries them: 0, 1, K-1, 2, K-2, ...
    (nearest to the camera first; at equal angles the left, counter-clockwise, side first)."""
    order = [0]
    for step in range(1, num_points // 2 + 1):
        order.append(step)
        if num_points - step != step:
            order.append(num_points - step)
    return np.array(order[:num_points], dtype=np.int32)


def radius_cells(config: CoreConfig) -> int:
    """R of the bounded wavefront: every distance below gamma is exact (R * cell >= gamma)."""
    return max(1, math.ceil(config.heuristic.gamma / config.world.cell_size - 1e-9))


def _wrap_angle(angle):
    return jnp.mod(angle, 2 * math.pi).astype(jnp.float32)


def _check_inputs(global_map) -> None:
    if global_map.ndim != 2:
        raise ValueError(
            f"global_map must be a 2-D uint8 grid [H, W], got shape {global_map.shape}; vmap over batches"
        )


def _navigable_block(global_map, agent_cell, point_cells, config: CoreConfig, extent):
    """(free bool[size, size], the agent's cell in it, the circle points' cells in it int32[K, 2]):
    the cells of the built map around the agent that the heuristic's wavefront may cross.

    Only a block of R + margin cells around the agent is read and turned into the navigable
    cells, so the cost does not grow with the grid. As in the reference (``planner/test.py``)
    the occupied cells alone block (``HeuristicConfig.inflate_obstacles`` inflates them by the
    agent radius, as the navigation planners do, which needs the margin), and a patch of
    ``target_free_cells`` around each circle point (``point_cells`` int32[K, 2]) is free: the
    reference frees it around the target of each plan. The patches are freed together, for one
    wavefront from the agent; they lie some 23 cells apart, so a patch opens no way to another
    point. The agent's own cell counts as free: the agent stands there, and a valid position can
    lie in a cell whose centre is within the agent radius of an obstacle (diagonally next to a
    corner), which would otherwise hide every point.
    """
    world = config.world
    radius = radius_cells(config)
    margin = math.ceil(world.agent_radius / world.cell_size) + 1
    size = 2 * (radius + margin) + 1
    height, width = global_map.shape
    if height < size or width < size:
        # Static shapes: only grids smaller than the block pay for padding (off the grid is an
        # obstacle for the built map).
        global_map = jnp.pad(
            global_map, ((0, max(0, size - height)), (0, max(0, size - width))), constant_values=2
        )
        height, width = global_map.shape
    # Slid inside the grid near its edges: the slid block still holds every in-grid cell
    # within R + margin of the agent, and its cut edges stay more than R cells away.
    origin = jnp.clip(agent_cell - (radius + margin), 0, jnp.array([height - size, width - size], jnp.int32))
    block = lax.dynamic_slice(global_map, (origin[0], origin[1]), (size, size))
    # Past the scene's extent is off the grid (occupied), however much padding the bank has.
    rows, cols = window_indices(origin[0], size, height), window_indices(origin[1], size, width)
    in_scene = (rows < extent[0])[:, None] & (cols < extent[1])[None, :]
    block = jnp.where(in_scene, block, jnp.uint8(2))
    local_agent = agent_cell - origin
    is_agent = (rows == agent_cell[0])[:, None] & (cols == agent_cell[1])[None, :]
    if config.heuristic.inflate_obstacles:
        free = geodesic.built_map_free(block, world.agent_radius, world.cell_size)
    else:
        free = block != 2
    patch = config.heuristic.target_free_cells
    if patch:
        near_row = jnp.abs(rows[None, :] - point_cells[:, :1]) <= patch  # [K, size]
        near_col = jnp.abs(cols[None, :] - point_cells[:, 1:]) <= patch
        free = free | (jnp.any(near_row[:, :, None] & near_col[:, None, :], axis=0) & in_scene)
    free = free | is_agent
    return free, local_agent, point_cells - origin


def _point_distances(free, local_agent, local_points, config: CoreConfig):
    """float32[K]: the geodesic distance (m) from the agent to each circle point on the block ``free``,
    exact below R cells (``geodesic.bounded_distance_field``), +inf beyond."""
    world = config.world
    radius, stride = radius_cells(config), config.heuristic.distance_stride
    if stride == 1:
        window, window_origin = geodesic.bounded_distance_field(free, local_agent, radius, world.cell_size)
    else:
        window, window_origin = _coarse_distance_window(free, local_agent, radius, stride, world.cell_size), 0
    return geodesic.lookup_window(window, window_origin, local_points).astype(jnp.float32)


def _coarse_distance_window(free, local_agent, radius: int, stride: int, cell_size: float):
    """The faster, approximate variant (``distance_stride`` > 1): the bounded wavefront on
    blocks of stride x stride cells, a block free only where all its cells are (so no wall
    opens), the agent's block free. Returns the distances broadcast back to the fine block
    (float32[size, size] metres, +inf beyond R), in the frame of ``free``."""
    size = free.shape[0]
    coarse_size = -(-size // stride)
    padded = jnp.pad(free, ((0, coarse_size * stride - size),) * 2, constant_values=False)
    coarse = padded.reshape(coarse_size, stride, coarse_size, stride).all(axis=(1, 3))
    agent_block = coarse_cells(local_agent, stride)
    indices = jnp.arange(coarse_size)
    is_agent = (indices[:, None] == agent_block[0]) & (indices[None, :] == agent_block[1])
    coarse_radius = -(-radius // stride)
    window, window_origin = geodesic.bounded_distance_field(coarse | is_agent, agent_block, coarse_radius,
                                                            cell_size * stride)
    cells = jnp.stack(jnp.meshgrid(jnp.arange(coarse_size), jnp.arange(coarse_size), indexing="ij"), axis=-1)
    coarse_distances = geodesic.lookup_window(window, window_origin, cells)
    fine = jnp.repeat(jnp.repeat(coarse_distances, stride, axis=0), stride, axis=1)[:size, :size]
    return jnp.where(fine <= radius * cell_size + 1e-6, fine, jnp.inf)


def camera_angle_of(camera_heading, world):
    """float32 world angle (radians) of a camera heading index in [0, heading_count)."""
    return camera_heading.astype(jnp.float32) * math.radians(world.heading_step_degrees)


def circle_points(pose, config: CoreConfig):
    """(world angles float32[K], cells int32[K, 2] as (row, col)) of the K points on the circle of
    radius r around the agent, point 0 in the camera direction, counter-clockwise."""
    world, points = config.world, config.heuristic.num_points
    camera_heading = jnp.mod(jnp.asarray(pose.camera_heading, jnp.int32), world.heading_count)
    offsets = jnp.asarray(2 * math.pi * np.arange(points) / points, jnp.float32)
    point_angles = camera_angle_of(camera_heading, world) + offsets
    point_positions = jnp.asarray(pose.position, jnp.float32) + config.heuristic.radius * jnp.stack(
        [jnp.cos(point_angles), jnp.sin(point_angles)], -1)
    return point_angles, jnp.floor(point_positions[:, ::-1] / world.cell_size).astype(jnp.int32)


def unexplored_points(global_map, point_cells, extent):
    """bool[K]: whether each circle point (``circle_points``' cells) lies on an unexplored cell of the
    scene (inside its ``extent``, int32[2] rows and cols)."""
    width = global_map.shape[1]
    inside = (
        (point_cells[:, 0] >= 0)
        & (point_cells[:, 0] < extent[0])
        & (point_cells[:, 1] >= 0)
        & (point_cells[:, 1] < extent[1])
    )
    flat = jnp.where(inside, point_cells[:, 0] * width + point_cells[:, 1], 0)
    return inside & (global_map.reshape(-1)[flat] == 0)


def heuristic_direction(global_map, pose, upcoming_navigation_action, config: CoreConfig,
                        extent=None) -> HeuristicResult:
    """theta* for one environment (paper Alg. 1).

    global_map: uint8[H, W] (0 unexplored, 1 free, 2 occupied); pose: ``kinematics.Pose``;
    upcoming_navigation_action: int32 (FORWARD, TURN_LEFT or TURN_RIGHT), used only when no
    point is explorable; config: static ``CoreConfig``; extent: int32[2], the scene's true
    (rows, cols) in a padded bank (default the grid's): cells past it count as off the grid,
    so the direction does not depend on how much padding the bank has (``jaxcam.buckets``).
    """
    global_map = jnp.asarray(global_map)
    _check_inputs(global_map)
    heuristic_config = config.heuristic
    world = config.world
    cell_size = world.cell_size
    points = heuristic_config.num_points
    height, width = global_map.shape

    position = jnp.asarray(pose.position, jnp.float32)
    camera_heading = jnp.mod(jnp.asarray(pose.camera_heading, jnp.int32), world.heading_count)
    body_heading = jnp.mod(jnp.asarray(pose.body_heading, jnp.int32), world.heading_count)
    point_angles, point_cells = circle_points(pose, config)
    # The camera's own angle, not point 0's: read from the point angles, XLA's fusion moved theta* by an ulp
    # and changed episodes (the README's transfer run: occant+heuristic SPL 65.5 -> 65.3).
    camera_angle = camera_angle_of(camera_heading, world)

    extent = jnp.asarray((height, width) if extent is None else extent, jnp.int32)
    agent_cell = jnp.floor(position[::-1] / cell_size).astype(jnp.int32)
    unexplored = unexplored_points(global_map, point_cells, extent)

    # The wavefront only where a point is unexplored: elsewhere no point can be explorable whatever its
    # distance (34-41 % of the envs at a step of training, benchmarks/results/settled.md).
    block = _navigable_block(global_map, agent_cell, point_cells, config, extent)
    distances = geodesic.active_only(
        lambda *block: _point_distances(*block, config),
        lambda *block: jnp.full(points, jnp.inf, jnp.float32))(*block, jnp.any(unexplored))
    explorable = unexplored & (distances < heuristic_config.gamma)

    order = jnp.asarray(search_order(points))
    ordered = explorable[order]
    chosen = order[jnp.argmax(ordered)]
    found = jnp.any(explorable)

    # Relative angles in degrees from integers where possible, so that the bins are exact.
    shift = heuristic_config.fallback_shift_degrees
    action = jnp.asarray(upcoming_navigation_action, jnp.int32)
    fallback_shift = jnp.where(
        action == kinematics.TURN_LEFT, shift, jnp.where(action == kinematics.TURN_RIGHT, -shift, 0.0)
    )
    fallback_relative = (body_heading - camera_heading).astype(
        jnp.float32
    ) * world.heading_step_degrees + fallback_shift
    point_relative = chosen.astype(jnp.float32) * (360.0 / points)
    relative_degrees = jnp.mod(jnp.where(found, point_relative, fallback_relative), 360.0)
    bins = heuristic_config.direction_bins
    relative_bin = jnp.mod(jnp.floor(relative_degrees * (bins / 360.0) + 1e-4).astype(jnp.int32), bins)
    theta_star = _wrap_angle(camera_angle + jnp.radians(relative_degrees))
    target_point = position + heuristic_config.radius * jnp.stack([jnp.cos(theta_star), jnp.sin(theta_star)])

    return HeuristicResult(
        theta_star=theta_star,
        relative_bin=relative_bin,
        explorable=explorable,
        point_distances=distances,
        point_angles=_wrap_angle(point_angles),
        target_point=target_point.astype(jnp.float32),
    )
