"""A NumPy/SciPy baseline of the full "occant + heuristic camera" environment step.

This is the step ``benchmarks/env.py`` times in jaxcam, written the way a researcher would
write it without jaxcam: plain NumPy and SciPy, one environment at a time in a Python loop,
vectorised inside an environment where that is natural (rays in lockstep, the mapper's box,
the headings of the path follower) and ``scipy.sparse.csgraph.dijkstra`` for every geodesic.
``benchmarks/env.py`` divides jaxcam's env-steps/s by ``time_numpy_step``'s to report the
speed-up, so this is meant as a fair, reasonably efficient baseline, not a strawman.

One step, in the order ``jaxcam.agents.PlannerCameraEnv.step`` runs it:

1. the heuristic camera turns toward theta* unless it is within 15 deg (``agents/cameras.py``);
2. the body executes the planner's upcoming navigation action: FORWARD 0.25 m with an exact
   swept-disc (capsule) collision test, no sliding; turns of 30 deg (``kinematics.py``);
3. FOUND from the episode's precomputed ground-truth goal field (within 1.5 m); a finished
   or out-of-budget episode is replaced by a random one (auto-reset);
4. depth scan: one Amanatides-Woo DDA per image column (64 pinhole-spaced rays, 5 m),
   run for all rays in lockstep (``sensors.py``);
5. the ``anticipated`` mapper: ground truth of the cells within 3 cells of what is visible,
   inside the 61 x 61 local window, the field-of-view wedge and the sensor reach, registered
   by max into the uint8 global map 0/1/2 (``mapping.py``); goal visibility by one ray each;
6. the frontier planner (``agents/planners.py``): collision map, visited cells, and every
   ``replan_interval`` steps (or when the target switches to the goal) a multi-source
   Dijkstra on the built map from the frontier cells (or the goal once seen); the path
   follower of ``geodesic.navigation_action`` picks the next navigation action. As in jaxcam
   (``plan(scene_extent=)``, ``heuristic_direction(extent=)``), cells past the scene's true extent
   count as occupied, and each scene is kept on its own grid (its extent plus the buckets' margin,
   ``jaxcam.buckets.BUCKET_MARGIN``, which holds what the mapper writes past the extent), as one
   writes it without a padded bank;
7. the heuristic module (``heuristic.py``): K = 8 points at 2.4 m, geodesic distances by a
   Dijkstra with ``limit`` on the window of the built map around the agent, explorable if
   unexplored and nearer than 2.88 m, theta* the explorable point nearest the camera.

Numbers come from ``jaxcam.config`` (the one source of truth) and ``jaxcam.buckets.BUCKET_MARGIN``;
nothing else of jaxcam is used.
Semantic differences from the JAX step are listed in ``SEMANTIC_DIFFERENCES``.
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from jaxcam.buckets import BUCKET_MARGIN
from jaxcam.config import AgentConfig, CoreConfig, EpisodeConfig, MapConfig

FORWARD, TURN_LEFT, TURN_RIGHT = 0, 1, 2
KEEP, TURN_CAMERA_LEFT, TURN_CAMERA_RIGHT = 0, 1, 2
UNEXPLORED, FREE, OCCUPIED = 0, 1, 2
SQRT2 = math.sqrt(2.0)
HALF_CELL_DIAGONAL = 0.5 * SQRT2
# Neighbour order of jaxcam.geodesic (orthogonal first, so that ties prefer a straight step).
ORTHOGONALS = ((-1, 0), (1, 0), (0, -1), (0, 1))
DIAGONALS = ((-1, -1), (-1, 1), (1, -1), (1, 1))
NEIGHBOURS = ORTHOGONALS + DIAGONALS

SEMANTIC_DIFFERENCES = (
    "planner: the field is recomputed exactly (Dijkstra) on the replan step and followed at once; "
    "jaxcam relaxes it one round per step and swaps it in after replan_interval steps (or at once "
    "when the old one does not reach the agent); built map and frontiers only on replan steps",
    "anticipated mapper: binary dilation (disc of 3 cells) of the cells seen along the rays, "
    "where jaxcam tests a per-cell column band (a slight superset, within 2 rho)",
    "depth DDA: at an exact cell corner the DDA steps through a side cell; jaxcam steps diagonally",
    "no observation: the egocentric network crop and the reward/metric bookkeeping beyond the "
    "camera and navigation rewards are not computed (the heuristic camera does not read them)",
)


# ----------------------------------------------------------------------------- small helpers


def default_config() -> CoreConfig:
    """The CoreConfig of the ``occant`` agent (anticipated mapper)."""
    return CoreConfig(map=MapConfig(mapper="anticipated")).validate()


def wrap_angle(angle):
    """Into [-pi, pi)."""
    return np.mod(angle + math.pi, 2.0 * math.pi) - math.pi


def heading_table(config: CoreConfig) -> np.ndarray:
    """float64[K, 2]: (cos, sin) of each heading index, with exact 0, 1/2 and 1."""
    angles = np.arange(config.world.heading_count) * math.radians(config.world.heading_step_degrees)
    table = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    table[np.abs(table) < 1e-12] = 0.0
    return table


def column_angle_offsets(config: CoreConfig) -> np.ndarray:
    """float64[R]: pinhole ray angle of each image column, left edge first."""
    width = config.sensor.image_width
    half_width = math.tan(math.radians(config.sensor.field_of_view_degrees) / 2.0)
    return np.arctan((1.0 - 2.0 * (np.arange(width) + 0.5) / width) * half_width)


def inflation_structure(agent_radius: float, cell_size: float) -> np.ndarray:
    """bool[2n+1, 2n+1]: obstacle offsets that invalidate a cell centre (square within radius)."""
    reach = math.floor(agent_radius / cell_size + 0.5)
    offsets = np.arange(-reach, reach + 1)
    gap = np.maximum(np.abs(offsets) - 0.5, 0.0) * cell_size
    return np.hypot(gap[:, None], gap[None, :]) <= agent_radius * (1.0 + 1e-9) + 1e-12


def built_map_free(occupied: np.ndarray, structure: np.ndarray) -> np.ndarray:
    """bool: navigable on a built map (occupied inflated by the agent; outside = obstacle)."""
    return ~ndimage.binary_dilation(occupied, structure=structure, border_value=1)


# ----------------------------------------------------------------------------- kinematics


def _obstacle_squares(occupancy: np.ndarray, lower_corner, size: int, cell_size: float):
    """(low_x, low_y) float[n] of the obstacle squares in the size x size block whose lowest
    cell holds ``lower_corner`` (x, y metres); cells outside the grid are obstacles."""
    height, width = occupancy.shape
    first_col = math.floor(lower_corner[0] / cell_size)
    first_row = math.floor(lower_corner[1] / cell_size)
    rows = first_row + np.arange(size)
    cols = first_col + np.arange(size)
    block = np.ones((size, size), bool)
    row_in = (rows >= 0) & (rows < height)
    col_in = (cols >= 0) & (cols < width)
    if row_in.any() and col_in.any():
        block[np.ix_(row_in, col_in)] = occupancy[rows[row_in][:, None], cols[col_in][None, :]]
    block_rows, block_cols = np.nonzero(block)
    return cols[block_cols] * cell_size, rows[block_rows] * cell_size


def _point_box_distance_squared(x, y, low_x, low_y, cell_size):
    gap_x = np.maximum(np.maximum(low_x - x, x - (low_x + cell_size)), 0.0)
    gap_y = np.maximum(np.maximum(low_y - y, y - (low_y + cell_size)), 0.0)
    return gap_x * gap_x + gap_y * gap_y


def segment_box_distance_squared(start_x, start_y, delta_x, delta_y, low_x, low_y, cell_size):
    """Squared distance between segments start + t delta (t in [0, 1]) and axis-aligned squares,
    exact: the convex piecewise quadratic in t is minimal at an end, a face crossing or the
    projection of a corner (arguments broadcast, e.g. segments [S, 1] against squares [n])."""
    high_x, high_y = low_x + cell_size, low_y + cell_size
    with np.errstate(divide="ignore", invalid="ignore"):
        candidates = [np.zeros(1), np.ones(1)]
        for low, high, start, delta in ((low_x, high_x, start_x, delta_x), (low_y, high_y, start_y, delta_y)):
            safe = np.where(delta != 0, delta, 1.0)
            candidates.append(np.where(delta != 0, (low - start) / safe, 0.0))
            candidates.append(np.where(delta != 0, (high - start) / safe, 0.0))
        length_squared = np.maximum(delta_x * delta_x + delta_y * delta_y, 1e-30)
        for corner_x in (low_x, high_x):
            for corner_y in (low_y, high_y):
                candidates.append(((corner_x - start_x) * delta_x + (corner_y - start_y) * delta_y) / length_squared)
    best = None
    for t in candidates:
        t = np.clip(t, 0.0, 1.0)
        distance = _point_box_distance_squared(start_x + t * delta_x, start_y + t * delta_y, low_x, low_y, cell_size)
        best = distance if best is None else np.minimum(best, distance)
    return best


def _inside_grid(shape, x, y, cell_size):
    height, width = shape
    return (x >= 0) & (x < width * cell_size) & (y >= 0) & (y < height * cell_size)


def clear_segments(occupancy: np.ndarray, start, ends: np.ndarray, config: CoreConfig) -> np.ndarray:
    """bool[S]: the disc swept from ``start`` (x, y) to each of ``ends`` float[S, 2] (each at most
    ``forward_step`` long) touches no obstacle square and stays inside the grid."""
    world = config.world
    radius, cell = world.agent_radius, world.cell_size
    ends = np.asarray(ends, np.float64).reshape(-1, 2)
    start = np.asarray(start, np.float64)
    lower = np.minimum(start, ends.min(axis=0)) - radius
    span = float(np.max(np.maximum(start, ends.max(axis=0)) + radius - lower))
    size = math.floor(span / cell) + 2
    low_x, low_y = _obstacle_squares(occupancy, lower, size, cell)
    inside = _inside_grid(occupancy.shape, ends[:, 0], ends[:, 1], cell) & bool(
        _inside_grid(occupancy.shape, start[0], start[1], cell))
    if low_x.size == 0:
        return inside
    delta = ends - start
    distance = segment_box_distance_squared(start[0], start[1], delta[:, :1], delta[:, 1:], low_x[None, :],
                                            low_y[None, :], cell)
    return inside & ~np.any(distance <= radius * radius, axis=1)


def is_valid_position(occupancy: np.ndarray, position, config: CoreConfig) -> bool:
    """True where the agent disc at ``position`` touches no obstacle (closed squares)."""
    return bool(clear_segments(occupancy, position, np.asarray(position)[None], config)[0])


def step_pose(occupancy, position, body_heading: int, camera_heading: int, navigation_action: int,
              camera_action: int, config: CoreConfig):
    """One joint action: (position, body_heading, camera_heading, collided, motor_moved)."""
    world = config.world
    count = world.heading_count
    collided = False
    if navigation_action == FORWARD:
        angle = body_heading * math.radians(world.heading_step_degrees)
        target = position + world.forward_step * np.array([math.cos(angle), math.sin(angle)])
        if clear_segments(occupancy, position, target[None], config)[0]:
            position = target
        else:
            collided = True
    body_turn = 1 if navigation_action == TURN_LEFT else -1 if navigation_action == TURN_RIGHT else 0
    camera_turn = 1 if camera_action == TURN_CAMERA_LEFT else -1 if camera_action == TURN_CAMERA_RIGHT else 0
    new_body = (body_heading + body_turn) % count
    new_camera = (camera_heading + camera_turn) % count
    motor_moved = (new_camera - new_body) % count != (camera_heading - body_heading) % count
    return position, new_body, new_camera, collided, motor_moved


# ----------------------------------------------------------------------------- sensors


def pad_occupancy(occupancy: np.ndarray) -> np.ndarray:
    """bool[H + 2, W + 2]: the grid with a border of obstacles (outside the grid is obstacle),
    so the DDA needs no bounds test: a ray leaving the grid stops in the border."""
    return np.pad(np.asarray(occupancy, bool), 1, constant_values=True)


def cast_rays(occupancy: np.ndarray, origin, angles, cell_size: float, max_range: float,
              padded: np.ndarray | None = None) -> np.ndarray:
    """float[R]: distance along each ray to the first obstacle cell (``max_range`` if none nearer;
    0 from inside an obstacle or outside the grid).

    Amanatides-Woo DDA: each ray steps from cell to cell across whichever boundary (x or y)
    comes first. All rays step in lockstep on compact arrays, and the arrays are compacted
    only on the iterations where some ray stops. ``padded``: ``pad_occupancy(occupancy)``, if
    the caller keeps it.
    """
    angles = np.asarray(angles, np.float64).reshape(-1)
    height, width = occupancy.shape
    padded = pad_occupancy(occupancy) if padded is None else padded
    flat_grid = padded.reshape(-1)
    stride = width + 2
    origin_x, origin_y = origin[0] / cell_size, origin[1] / cell_size
    col, row = math.floor(origin_x), math.floor(origin_y)
    if not (0 <= col < width and 0 <= row < height) or occupancy[row, col]:
        return np.zeros(angles.shape)
    direction_x, direction_y = np.cos(angles), np.sin(angles)
    limit = max_range / cell_size
    # Parallel rays (a zero direction component) never cross those boundaries: inf, and the
    # 0 * inf of the branch np.where discards is harmless.
    with np.errstate(divide="ignore", invalid="ignore"):
        delta_x = np.where(direction_x != 0, 1.0 / np.abs(direction_x), np.inf)
        delta_y = np.where(direction_y != 0, 1.0 / np.abs(direction_y), np.inf)
        next_x = np.where(direction_x > 0, (col + 1 - origin_x) * delta_x,
                          np.where(direction_x < 0, (origin_x - col) * delta_x, np.inf))
        next_y = np.where(direction_y > 0, (row + 1 - origin_y) * delta_y,
                          np.where(direction_y < 0, (origin_y - row) * delta_y, np.inf))
    step_x = np.sign(direction_x).astype(np.int64)
    step_y = np.sign(direction_y).astype(np.int64) * stride
    cell = np.full(angles.shape, (row + 1) * stride + col + 1, np.int64)
    ray = np.arange(angles.size)
    hit = np.full(angles.shape, limit)
    while ray.size:
        along_x = next_x <= next_y
        t = np.where(along_x, next_x, next_y)
        cell += np.where(along_x, step_x, step_y)
        next_x = np.where(along_x, next_x + delta_x, next_x)
        next_y = np.where(along_x, next_y, next_y + delta_y)
        beyond = t > limit
        blocked = flat_grid[cell] & ~beyond
        stopped = blocked | beyond
        if stopped.any():
            hit[ray[blocked]] = t[blocked]
            going = ~stopped
            ray, cell, next_x, next_y = ray[going], cell[going], next_x[going], next_y[going]
            delta_x, delta_y, step_x, step_y = delta_x[going], delta_y[going], step_x[going], step_y[going]
    return np.clip(hit * cell_size, 0.0, max_range)


def depth_scan(occupancy, position, camera_heading: int, config: CoreConfig, offsets=None,
               padded=None) -> np.ndarray:
    """float[R]: the depth of each image column (pinhole rays, left edge first), <= max_depth."""
    offsets = column_angle_offsets(config) if offsets is None else offsets
    angles = camera_heading * math.radians(config.world.heading_step_degrees) + offsets
    return cast_rays(occupancy, position, angles, config.world.cell_size, config.sensor.max_depth, padded)


def object_visibility(occupancy, position, camera_heading: int, objects: np.ndarray, config: CoreConfig,
                      padded=None):
    """bool[N]: objects (x, y) in the field of view, within max_depth and not occluded."""
    sensor = config.sensor
    relative = objects - position
    distance = np.hypot(relative[:, 0], relative[:, 1])
    bearing = np.arctan2(relative[:, 1], relative[:, 0])
    camera_angle = camera_heading * math.radians(config.world.heading_step_degrees)
    in_view = np.abs(wrap_angle(bearing - camera_angle)) <= math.radians(sensor.field_of_view_degrees) / 2.0
    at_camera = distance <= 1e-6
    visible = np.zeros(len(objects), bool)
    candidates = np.nonzero((in_view & (distance <= sensor.max_depth)) | at_camera)[0]
    if candidates.size:
        reach = cast_rays(occupancy, position, bearing[candidates], config.world.cell_size, sensor.max_depth,
                          padded)
        visible[candidates] = reach >= distance[candidates]
    return visible


# ----------------------------------------------------------------------------- mapper


class AnticipatedMapper:
    """The ``anticipated`` mapper: ground truth of every cell within ``anticipation_growth_cells``
    of the visible part of the depth rays, in the local window, the wedge and the reach."""

    def __init__(self, config: CoreConfig):
        self.config = config
        sensor = config.sensor
        self.size = config.map.local_map_size
        self.tan_half_fov = math.tan(math.radians(sensor.field_of_view_degrees) / 2.0)
        self.rho = float(config.map.anticipation_growth_cells)
        self.reach = sensor.max_depth / config.world.cell_size + HALF_CELL_DIAGONAL
        self.headings = heading_table(config)
        rho = config.map.anticipation_growth_cells
        offsets = np.arange(-rho, rho + 1)
        self.growth = offsets[:, None] ** 2 + offsets[None, :] ** 2 <= rho * rho
        # Per heading, the extent (cells, x and y from the camera) of the region written.
        half_fov = math.radians(sensor.field_of_view_degrees) / 2.0
        forward, lateral = np.meshgrid(np.linspace(0, self.size, 245), np.linspace(-self.size / 2, self.size / 2, 245))
        keep = (np.abs(lateral) <= forward * math.tan(half_fov)) & (np.hypot(forward, lateral) <= self.reach)
        forward, lateral = forward[keep], lateral[keep]
        self.extent = []
        for cos, sin in self.headings:
            x = forward * cos - lateral * sin
            y = forward * sin + lateral * cos
            self.extent.append((x.min() - 1.0, x.max() + 1.0, y.min() - 1.0, y.max() + 1.0))

    def observe(self, occupancy, position, camera_heading: int, depths):
        """(values uint8[h, w] 0/1/2, row0, col0): what the mapper writes on a box of the grid."""
        config = self.config
        cell = config.world.cell_size
        height, width = occupancy.shape
        px, py = position[0] / cell, position[1] / cell
        x_low, x_high, y_low, y_high = self.extent[camera_heading]
        col0, col1 = max(0, math.floor(px + x_low)), min(width, math.floor(px + x_high) + 1)
        row0, row1 = max(0, math.floor(py + y_low)), min(height, math.floor(py + y_high) + 1)
        x = np.arange(col0, col1) + 0.5 - px
        y = np.arange(row0, row1) + 0.5 - py
        cos, sin = self.headings[camera_heading]
        forward = x[None, :] * cos + y[:, None] * sin
        lateral = y[:, None] * cos - x[None, :] * sin
        in_region = ((forward > 0) & (forward < self.size) & (np.abs(lateral) <= self.size / 2)
                     & (np.abs(lateral) <= forward * self.tan_half_fov))
        distance_squared = forward * forward + lateral * lateral
        rays = config.sensor.num_rays
        slope = lateral / np.where(forward > 0, forward, 1.0)
        column = np.clip(np.floor((1.0 - slope / self.tan_half_fov) * (rays / 2)).astype(np.int64), 0, rays - 1)
        hit = depths / cell
        surface = np.where(depths < config.sensor.max_depth, hit + HALF_CELL_DIAGONAL, hit)
        min_depth = config.sensor.min_depth / cell
        # Cells nearer than min_depth are not seen, but those within rho of the seen part are
        # written; the seen part is a ray's segment up to its surface, so only the far limit is
        # tested here and the near one after the growth (as jaxcam's band rule does).
        visible = in_region & (distance_squared <= surface[column] ** 2)
        grown = ndimage.binary_dilation(visible, structure=self.growth)
        written = (grown & in_region & (distance_squared <= self.reach**2)
                   & (distance_squared >= max(0.0, min_depth - self.rho) ** 2))
        truth = occupancy[row0:row1, col0:col1]
        values = np.where(written, FREE + truth.astype(np.uint8), UNEXPLORED).astype(np.uint8)
        return values, row0, col0


# ----------------------------------------------------------------------------- geodesics


class GridGraphs:
    """CSR graphs of the 8-connected grid (no corner cutting), built from a free mask with the
    neighbour tables of each grid shape cached: the rows come out sorted, so no COO sort."""

    def __init__(self):
        self._tables = {}

    def _table(self, shape):
        if shape not in self._tables:
            height, width = shape
            rows, cols = np.indices(shape)
            neighbour_rows = rows[..., None] + np.array([o[0] for o in NEIGHBOURS])
            neighbour_cols = cols[..., None] + np.array([o[1] for o in NEIGHBOURS])
            inside = (neighbour_rows >= 0) & (neighbour_rows < height) & (neighbour_cols >= 0) & (
                neighbour_cols < width)
            index = np.where(inside, neighbour_rows * width + neighbour_cols, 0).reshape(-1, 8)
            costs = np.broadcast_to(np.array([1.0] * 4 + [SQRT2] * 4), index.shape)
            self._tables[shape] = (index, inside.reshape(-1, 8), costs)
        return self._tables[shape]

    def graph(self, free: np.ndarray) -> csr_matrix:
        index, inside, costs = self._table(free.shape)
        flat = free.reshape(-1)
        neighbour_free = inside & flat[index]
        edges = neighbour_free & flat[:, None]
        # A diagonal step needs both orthogonal cells beside it free.
        up, down, left, right = (neighbour_free[:, k] for k in range(4))
        edges[:, 4] &= up & left
        edges[:, 5] &= up & right
        edges[:, 6] &= down & left
        edges[:, 7] &= down & right
        indptr = np.concatenate([[0], np.cumsum(edges.sum(axis=1))])
        return csr_matrix((costs[edges], index[edges], indptr), shape=(flat.size, flat.size))


def descend(distance: np.ndarray, cell, steps: int):
    """The cell reached by ``steps`` moves to the lowest neighbour (stopping at a minimum)."""
    height, width = distance.shape
    current = (int(cell[0]), int(cell[1]))
    for _ in range(steps):
        values = []
        for row_offset, col_offset in NEIGHBOURS:
            r, c = current[0] + row_offset, current[1] + col_offset
            values.append(distance[r, c] if 0 <= r < height and 0 <= c < width else math.inf)
        for k, (row_offset, col_offset) in enumerate(DIAGONALS):
            row_open = math.isfinite(values[0] if row_offset < 0 else values[1])
            col_open = math.isfinite(values[2] if col_offset < 0 else values[3])
            if not (row_open and col_open):
                values[4 + k] = math.inf
        best = int(np.argmin(values))
        here = distance[current] if 0 <= current[0] < height and 0 <= current[1] < width else math.inf
        if not values[best] < here:
            break
        current = (current[0] + NEIGHBOURS[best][0], current[1] + NEIGHBOURS[best][1])
    return current


def navigation_action(distance, position, body_heading: int, obstacles, config: CoreConfig) -> int:
    """``jaxcam.geodesic.navigation_action``: aim down the field ``lookahead_cells`` cells, step
    only along headings whose FORWARD stays on finite cells and clears the known obstacles."""
    world, planner = config.world, config.planner
    count = world.heading_count
    cell_size = world.cell_size
    height, width = distance.shape
    cell = (math.floor(position[1] / cell_size), math.floor(position[0] / cell_size))
    reached = descend(distance, cell, planner.lookahead_cells)
    if reached == cell:
        return TURN_LEFT
    path_angle = math.atan2((reached[0] + 0.5) * cell_size - position[1], (reached[1] + 0.5) * cell_size - position[0])
    headings = np.arange(count)
    heading_angles = headings * math.radians(world.heading_step_degrees)
    gaps = np.abs(wrap_angle(path_angle - heading_angles))
    samples = max(2, math.ceil(world.forward_step / (0.5 * cell_size)) + 1)
    fractions = np.linspace(0.0, 1.0, samples) * world.forward_step
    units = np.stack([np.cos(heading_angles), np.sin(heading_angles)], axis=-1)
    points = position + fractions[None, :, None] * units[:, None, :]
    cells = np.floor(points[..., ::-1] / cell_size).astype(np.int64)
    inside = (cells[..., 0] >= 0) & (cells[..., 0] < height) & (cells[..., 1] >= 0) & (cells[..., 1] < width)
    values = distance[np.clip(cells[..., 0], 0, height - 1), np.clip(cells[..., 1], 0, width - 1)]
    clear = np.all(inside & np.isfinite(values), axis=1)
    if clear.any():
        clear[clear] = clear_segments(obstacles, position, position + world.forward_step * units[clear], config)
    body_angle = body_heading * math.radians(world.heading_step_degrees)
    difference = float(wrap_angle(path_angle - body_angle))
    tolerance = math.radians(planner.forward_tolerance_degrees)
    if clear[body_heading] and abs(difference) <= tolerance:
        return FORWARD
    if clear.any():
        score = np.where(clear, gaps, np.inf) - np.where(headings == body_heading, 1e-4, 0.0)
        turns = (int(np.argmin(score)) - body_heading) % count
        return FORWARD if turns == 0 else TURN_LEFT if turns * 2 < count else TURN_RIGHT
    if abs(difference) <= tolerance:
        return FORWARD
    return TURN_LEFT if difference >= 0 else TURN_RIGHT


# ----------------------------------------------------------------------------- the environment


class NumpyMultiON:
    """One MultiON environment with the occant planner and the heuristic camera, in NumPy.

    occupancy_bank: bool[S, H, W] (True = obstacle); episodes: dict of NumPy arrays with the
    keys of ``jaxcam.episodes.EpisodeBank`` that the step reads: ``scene_index`` int[E],
    ``start_position`` float[E, 2] (x, y metres), ``start_heading`` int[E], ``goal_cells``
    int[E, N, 2] (row, col) and ``goal_fields`` float[E, N, H, W] (ground-truth geodesic metres
    from each goal; they also encode the navigable cells). ``reset(episode)`` starts an episode,
    ``step()`` runs one full step (module docstring) and returns a dict of what happened.
    """

    def __init__(self, occupancy_bank, episodes: dict, seed: int = 0, config: CoreConfig | None = None,
                 agent_config: AgentConfig | None = None, episode_config: EpisodeConfig | None = None,
                 extents=None):
        self.config = default_config() if config is None else config
        self.agent_config = AgentConfig() if agent_config is None else agent_config
        self.episode_config = EpisodeConfig() if episode_config is None else episode_config
        occupancy_bank = np.asarray(occupancy_bank, bool)
        if occupancy_bank.ndim == 2:
            occupancy_bank = occupancy_bank[None]
        if occupancy_bank.ndim != 3:
            raise ValueError(f"occupancy_bank must be bool[S, H, W] (or one [H, W] grid), got {occupancy_bank.shape}")
        missing = {"scene_index", "start_position", "start_heading", "goal_cells", "goal_fields"} - set(episodes)
        if missing:
            raise ValueError(f"episodes lacks {sorted(missing)}; pass the EpisodeBank arrays as NumPy")
        self.occupancy_bank = occupancy_bank
        # Each scene's true (rows, cols) in the padded bank (``SceneBank.extent``; default the bank's).
        self.extents = (np.tile(np.asarray(occupancy_bank.shape[1:]), (occupancy_bank.shape[0], 1))
                        if extents is None else np.asarray(extents, np.int64))
        self.episodes = {name: np.asarray(value) for name, value in episodes.items()}
        if self.episodes["goal_fields"].shape[-2:] != occupancy_bank.shape[1:]:
            raise ValueError("goal_fields must be [E, N, H, W] on the scene grid "
                             f"{occupancy_bank.shape[1:]}, got {self.episodes['goal_fields'].shape}")
        self.num_episodes = self.episodes["scene_index"].shape[0]
        self.num_goals = self.episodes["goal_cells"].shape[1]
        self.rng = np.random.default_rng(seed)
        world = self.config.world
        self.cell_size = world.cell_size
        self.step_angle = math.radians(world.heading_step_degrees)
        self.offsets = column_angle_offsets(self.config)
        self.mapper = AnticipatedMapper(self.config)
        self.structure = inflation_structure(world.agent_radius, world.cell_size)
        self.graphs = GridGraphs()
        self.padded_scenes = {}
        self.heuristic_radius_cells = max(1, math.ceil(self.config.heuristic.gamma / world.cell_size - 1e-9))
        self.heuristic_margin = math.ceil(world.agent_radius / world.cell_size) + 1
        points = self.config.heuristic.num_points
        order = [0]
        for k in range(1, points // 2 + 1):
            order += [k] if points - k == k else [k, points - k]
        self.search_order = order[:points]

    @classmethod
    def from_scene(cls, occupancy, start_position, start_heading: int, goal_cells, goal_fields, **kwargs):
        """An environment of one scene and one episode (goal_fields float[N, H, W] metres)."""
        episodes = {
            "scene_index": np.zeros(1, np.int64),
            "start_position": np.asarray(start_position, np.float64)[None],
            "start_heading": np.asarray([start_heading]),
            "goal_cells": np.asarray(goal_cells)[None],
            "goal_fields": np.asarray(goal_fields)[None],
        }
        return cls(np.asarray(occupancy, bool)[None], episodes, **kwargs)

    # ------------------------------------------------------------------ episode life
    def reset(self, episode: int | None = None) -> None:
        """Start ``episode`` (an index into the episode arrays; random when None)."""
        self._blank(int(self.rng.integers(self.num_episodes)) if episode is None else int(episode))
        self._sense()
        self.upcoming = self._plan(episode_start=True, collided=False)
        self._heuristic(self.upcoming)

    def _blank(self, episode: int) -> None:
        self.episode = episode
        scene = int(self.episodes["scene_index"][episode])
        # The scene on its own grid: its extent and the margin the mapper can write past it.
        self.extent = tuple(int(value) for value in self.extents[scene])
        bank_rows, bank_cols = self.occupancy_bank.shape[1:]
        rows, cols = min(bank_rows, self.extent[0] + BUCKET_MARGIN), min(bank_cols, self.extent[1] + BUCKET_MARGIN)
        self.occupancy = self.occupancy_bank[scene, :rows, :cols]
        if scene not in self.padded_scenes:
            past = np.zeros((rows, cols), bool)
            past[self.extent[0]:, :] = True
            past[:, self.extent[1]:] = True
            self.padded_scenes[scene] = (pad_occupancy(self.occupancy), past)
        self.padded, self.past_extent = self.padded_scenes[scene]
        self.goal_fields = self.episodes["goal_fields"][episode][:, :rows, :cols]
        cells = np.asarray(self.episodes["goal_cells"][episode], np.int64)
        self.goal_cells = cells
        self.goal_positions = (cells[:, ::-1] + 0.5) * self.cell_size
        self.position = np.asarray(self.episodes["start_position"][episode], np.float64).copy()
        self.body_heading = int(self.episodes["start_heading"][episode]) % self.config.world.heading_count
        self.camera_heading = self.body_heading
        shape = self.occupancy.shape
        self.global_map = np.zeros(shape, np.uint8)
        self.explored_area = 0.0
        self.time = 0
        self.goal_index = 0
        self.goals_seen = np.zeros(self.num_goals, bool)
        self.goal_distance = self._goal_distance(0)
        self.path_length = 0.0
        self.motor_steps = 0
        self.theta_star = 0.0
        self.angle_to_heuristic = 0.0
        self.target_point = np.zeros(2)
        # Planner state.
        self.following = np.full(shape, np.inf)
        self.age = 0
        self.target_goal = -1  # the goal index the last plan was made for, -1 for frontiers
        self.following_goal = -1
        self.bumped = np.zeros(shape, bool)
        self.visited = np.zeros(shape, bool)

    def _cell(self, position):
        height, width = self.occupancy.shape
        return (min(max(math.floor(position[1] / self.cell_size), 0), height - 1),
                min(max(math.floor(position[0] / self.cell_size), 0), width - 1))

    def _goal_distance(self, goal_index: int) -> float:
        return float(self.goal_fields[goal_index][self._cell(self.position)])

    # ------------------------------------------------------------------ the step
    def camera_action(self) -> int:
        """The heuristic camera: turn toward theta* unless it is within the tolerance."""
        angle = float(wrap_angle(self.theta_star - self.camera_heading * self.step_angle))
        tolerance = math.radians(self.agent_config.heuristic_tolerance_degrees)
        return TURN_CAMERA_LEFT if angle > tolerance else TURN_CAMERA_RIGHT if angle < -tolerance else KEEP

    def step(self) -> dict:
        """One full environment step; returns what happened (rewards, flags)."""
        episode_config = self.episode_config
        navigation = self.upcoming
        camera = self.camera_action()
        previous_position = self.position
        self.position, self.body_heading, self.camera_heading, collided, motor_moved = step_pose(
            self.occupancy, self.position, self.body_heading, self.camera_heading, navigation, camera, self.config)
        self.path_length += float(np.hypot(*(self.position - previous_position)))
        # Eq. 1 as the reference computes it: the angle to the target fixed before the step.
        offset = self.target_point - self.position
        angle_after = abs(float(wrap_angle(math.atan2(offset[1], offset[0]) - self.camera_heading * self.step_angle)))
        goal_distance = self._goal_distance(self.goal_index)
        found = goal_distance <= episode_config.found_distance
        terminated = found and self.goal_index == self.num_goals - 1
        self.time += 1
        truncated = self.time >= self.config.world.step_budget and not terminated
        navigation_reward = -0.01 + (self.goal_distance - goal_distance) + (3.0 if found else 0.0) + (
            3.0 if terminated else 0.0)
        self.motor_steps += int(motor_moved)
        if found:
            self.goal_index = min(self.goal_index + 1, self.num_goals - 1)
            goal_distance = self._goal_distance(self.goal_index)
        self.goal_distance = goal_distance
        angle_before, previous_area = self.angle_to_heuristic, self.explored_area
        done = terminated or truncated
        if done:
            self._blank(int(self.rng.integers(self.num_episodes)))
        self._sense()
        self.upcoming = self._plan(episode_start=self.time == 0, collided=collided)
        self._heuristic(self.upcoming)
        view = 0.0 if done else 1.0
        camera_reward = (10.0 * (angle_before - angle_after)
                         + view * (self.explored_area - previous_area) - float(motor_moved))
        return {"navigation_action": navigation, "camera_action": camera, "collided": collided,
                "motor_moved": motor_moved, "found": found, "done": done,
                "navigation_reward": navigation_reward, "camera_reward": camera_reward}

    def _sense(self) -> None:
        """Depth scan, anticipated mapper, registration and goal visibility."""
        depths = depth_scan(self.occupancy, self.position, self.camera_heading, self.config, self.offsets,
                            self.padded)
        values, row0, col0 = self.mapper.observe(self.occupancy, self.position, self.camera_heading, depths)
        box = self.global_map[row0:row0 + values.shape[0], col0:col0 + values.shape[1]]
        newly = np.count_nonzero((box == UNEXPLORED) & (values != UNEXPLORED))
        np.maximum(box, values, out=box)
        self.explored_area += newly * self.cell_size**2
        self.goals_seen |= object_visibility(self.occupancy, self.position, self.camera_heading,
                                             self.goal_positions, self.config, self.padded)

    def _local_slices(self, centre, reach_cells: float):
        height, width = self.occupancy.shape
        cx, cy = centre[0] / self.cell_size, centre[1] / self.cell_size
        rows = slice(max(0, math.floor(cy - reach_cells)), min(height, math.floor(cy + reach_cells) + 1))
        cols = slice(max(0, math.floor(cx - reach_cells)), min(width, math.floor(cx + reach_cells) + 1))
        row_centres = (np.arange(rows.start, rows.stop) + 0.5)[:, None]
        col_centres = (np.arange(cols.start, cols.stop) + 0.5)[None, :]
        return rows, cols, row_centres - cy, col_centres - cx

    def _plan(self, episode_start: bool, collided: bool) -> int:
        """The frontier planner: bookkeeping every step, a Dijkstra every replan_interval steps."""
        world, agent = self.config.world, self.agent_config
        if episode_start:
            self.bumped[:] = False
            self.visited[:] = False
            self.following[:] = np.inf
        if collided:  # bump sensor: obstacle cells touching the disc around the move's midpoint
            reach = 0.5 * world.forward_step + world.agent_radius
            angle = self.body_heading * self.step_angle
            centre = self.position + 0.5 * world.forward_step * np.array([math.cos(angle), math.sin(angle)])
            rows, cols, dy, dx = self._local_slices(centre, reach / self.cell_size + 1)
            gap_x = np.maximum(np.abs(dx) - 0.5, 0.0)
            gap_y = np.maximum(np.abs(dy) - 0.5, 0.0)
            touched = gap_x**2 + gap_y**2 <= (reach / self.cell_size) ** 2
            self.bumped[rows, cols] |= touched & self.occupancy[rows, cols]
        rows, cols, dy, dx = self._local_slices(self.position, agent.visited_radius / self.cell_size + 1)
        self.visited[rows, cols] |= dx**2 + dy**2 <= (agent.visited_radius / self.cell_size) ** 2
        known = np.where(self.bumped | self.past_extent, np.uint8(OCCUPIED), self.global_map)
        known_obstacles = known == OCCUPIED
        goal_seen = bool(self.goals_seen[self.goal_index])
        target_goal = self.goal_index if goal_seen else -1
        restart = self.age >= agent.replan_interval or target_goal != self.target_goal or episode_start
        self.age = 1 if restart else self.age + 1
        self.target_goal = target_goal
        if self.following_goal not in (-1, self.goal_index):  # planned to the goal just found: plan afresh
            self.following[:] = np.inf
            self.following_goal = -1
        agent_cell = self._cell(self.position)
        if restart:
            free = built_map_free(known_obstacles, self.structure)
            if goal_seen:
                goal = tuple(self.goal_cells[self.goal_index])
                sources = np.zeros_like(free)
                sources[goal] = True
                free[goal] |= not known_obstacles[goal]  # the goal stays a source under an inflated obstacle
            else:
                sources = self._frontiers(known, free, agent_cell)
            source_index = np.flatnonzero(sources & free)
            field = np.full(free.shape, np.inf)
            if source_index.size:
                field = dijkstra(self.graphs.graph(free), indices=source_index, min_only=True).reshape(free.shape)
            if np.isfinite(field[agent_cell]) or not np.isfinite(self.following[agent_cell]):
                self.following, self.following_goal = field, target_goal
        return navigation_action(self.following * self.cell_size, self.position, self.body_heading,
                                 known_obstacles, self.config)

    def _frontiers(self, known, free, agent_cell):
        """Known-free cells beside an unexplored, unvisited one, far enough from the agent."""
        unexplored = (known == UNEXPLORED) & ~self.visited
        padded = np.pad(unexplored, 1)
        beside = padded[:-2, 1:-1] | padded[2:, 1:-1] | padded[1:-1, :-2] | padded[1:-1, 2:]
        rows = np.arange(known.shape[0])[:, None] - agent_cell[0]
        cols = np.arange(known.shape[1])[None, :] - agent_cell[1]
        far = rows**2 + cols**2 >= self.agent_config.frontier_min_distance_cells**2
        frontiers = (known == FREE) & beside & free & far
        if not frontiers.any():  # nothing left to explore but the goal unseen
            frontiers = unexplored & free
        return frontiers

    def _heuristic(self, upcoming_navigation_action: int) -> None:
        """theta* (paper Sec. 3.2, Alg. 1) by a Dijkstra with ``limit`` on the built-map window around the agent."""
        config = self.config
        heuristic_config = config.heuristic
        radius, margin = self.heuristic_radius_cells, self.heuristic_margin
        height, width = self.global_map.shape
        agent_row, agent_col = math.floor(self.position[1] / self.cell_size), math.floor(
            self.position[0] / self.cell_size)
        # The block of R + margin cells around the agent (off the grid is occupied).
        reach = radius + margin
        block = np.full((2 * reach + 1, 2 * reach + 1), OCCUPIED, np.uint8)
        r0, r1 = max(0, agent_row - reach), min(height, agent_row + reach + 1)
        c0, c1 = max(0, agent_col - reach), min(width, agent_col + reach + 1)
        # Past the scene's extent is off the grid (occupied).
        block[r0 - agent_row + reach:r1 - agent_row + reach, c0 - agent_col + reach:c1 - agent_col + reach] = (
            np.where(self.past_extent[r0:r1, c0:c1], np.uint8(OCCUPIED), self.global_map[r0:r1, c0:c1]))
        points = heuristic_config.num_points
        camera_angle = self.camera_heading * self.step_angle
        point_angles = camera_angle + 2 * math.pi * np.arange(points) / points
        point_x = self.position[0] + heuristic_config.radius * np.cos(point_angles)
        point_y = self.position[1] + heuristic_config.radius * np.sin(point_angles)
        point_rows = np.floor(point_y / self.cell_size).astype(np.int64)
        point_cols = np.floor(point_x / self.cell_size).astype(np.int64)
        local_rows, local_cols = point_rows - agent_row + radius, point_cols - agent_col + radius
        # As the reference: occupied cells block (inflated only with inflate_obstacles) and a patch
        # around each point is free, inside the grid.
        if heuristic_config.inflate_obstacles:
            free = built_map_free(block == OCCUPIED, self.structure)[margin:-margin, margin:-margin]
        else:
            free = (block != OCCUPIED)[margin:-margin, margin:-margin]
        patch = heuristic_config.target_free_cells
        window_rows = np.arange(free.shape[0])[:, None]
        window_cols = np.arange(free.shape[1])[None, :]
        in_grid = ((window_rows + agent_row - radius >= 0) & (window_rows + agent_row - radius < self.extent[0])
                   & (window_cols + agent_col - radius >= 0) & (window_cols + agent_col - radius < self.extent[1]))
        for row, col in zip(local_rows, local_cols, strict=True) if patch else ():
            free |= (np.abs(window_rows - row) <= patch) & (np.abs(window_cols - col) <= patch) & in_grid
        free[radius, radius] = True  # the agent stands there
        distances_cells = dijkstra(self.graphs.graph(free), indices=radius * (2 * radius + 1) + radius,
                                   limit=radius)
        window = distances_cells.reshape(free.shape) * self.cell_size
        in_window = (local_rows >= 0) & (local_rows < free.shape[0]) & (local_cols >= 0) & (local_cols < free.shape[1])
        distances = np.full(points, np.inf)
        distances[in_window] = window[local_rows[in_window], local_cols[in_window]]
        inside = (point_rows >= 0) & (point_rows < self.extent[0]) & (point_cols >= 0) & (point_cols < self.extent[1])
        unexplored = np.zeros(points, bool)
        unexplored[inside] = self.global_map[point_rows[inside], point_cols[inside]] == UNEXPLORED
        explorable = unexplored & (distances < heuristic_config.gamma)
        chosen = next((k for k in self.search_order if explorable[k]), None)
        if chosen is not None:
            relative_degrees = chosen * 360.0 / points
        else:
            shift = heuristic_config.fallback_shift_degrees
            shift = shift if upcoming_navigation_action == TURN_LEFT else (
                -shift if upcoming_navigation_action == TURN_RIGHT else 0.0)
            relative_degrees = (self.body_heading - self.camera_heading) * config.world.heading_step_degrees + shift
        self.theta_star = (camera_angle + math.radians(relative_degrees % 360.0)) % (2 * math.pi)
        self.angle_to_heuristic = abs(float(wrap_angle(camera_angle - self.theta_star)))
        self.target_point = self.position + heuristic_config.radius * np.array(
            [math.cos(self.theta_star), math.sin(self.theta_star)])
        self.explorable = explorable


# ----------------------------------------------------------------------------- timing


def make_envs(occupancy_bank, episodes: dict, num_envs: int, seed: int, extents=None) -> list[NumpyMultiON]:
    """``num_envs`` environments, each reset to a random episode of the bank."""
    rng = np.random.default_rng(seed)
    envs = []
    for index in range(num_envs):
        env = NumpyMultiON(occupancy_bank, episodes, seed=seed * 100_003 + index, extents=extents)
        env.reset(int(rng.integers(env.num_episodes)))
        envs.append(env)
    return envs


def time_numpy_step(occupancy_bank, episode_bank_numpy_dict: dict, num_envs: int, num_steps: int, seed: int,
                    extents=None) -> float:
    """Env-steps per second of the NumPy step over ``num_envs`` envs x ``num_steps`` steps
    (each step loops over the envs), excluding construction and the first reset. ``extents``: the
    scenes' true (rows, cols) (``SceneBank.extent``; default the bank's shape)."""
    if num_envs < 1 or num_steps < 1:
        raise ValueError(f"num_envs and num_steps must be >= 1, got {num_envs} and {num_steps}")
    envs = make_envs(occupancy_bank, episode_bank_numpy_dict, num_envs, seed, extents)
    start = time.perf_counter()
    for _ in range(num_steps):
        for env in envs:
            env.step()
    return num_envs * num_steps / (time.perf_counter() - start)


def profile_parts(occupancy_bank, episodes: dict, num_envs: int, num_steps: int, seed: int = 0) -> dict:
    """Seconds spent per part of the step (sense / plan / heuristic / move), for the report."""
    parts = {"sense": 0.0, "plan": 0.0, "heuristic": 0.0}
    envs = make_envs(occupancy_bank, episodes, num_envs, seed)
    for env in envs:
        for name in parts:
            method = getattr(env, "_" + name)

            def timed(*args, _method=method, _name=name, **kwargs):
                begin = time.perf_counter()
                result = _method(*args, **kwargs)
                parts[_name] += time.perf_counter() - begin
                return result

            setattr(env, "_" + name, timed)
    start = time.perf_counter()
    for _ in range(num_steps):
        for env in envs:
            env.step()
    total = time.perf_counter() - start
    parts["rest (camera, move, FOUND)"] = total - sum(parts.values())
    parts["total"] = total
    return parts


if __name__ == "__main__":
    from jaxcam.registry import make

    _, params = make(family="transfer", split="test", num_scenes=8, num_episodes=16, mapper="anticipated")
    bank = {name: np.asarray(getattr(params.episodes, name)) for name in
            ("scene_index", "start_position", "start_heading", "goal_cells", "goal_colors", "leg_distances",
             "goal_fields")}
    occupancy = np.asarray(params.scenes.occupancy)
    rate = time_numpy_step(occupancy, bank, num_envs=4, num_steps=20, seed=0)
    print(f"numpy baseline: {rate:.1f} env-steps/s (4 envs x 20 steps, grid {occupancy.shape[1:]})")
