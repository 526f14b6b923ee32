"""Mappers, map registration and the egocentric crop (paper Sec. 3.2 and Suppl. D).

The global map is ``uint8[H, W]`` on the scene grid: 0 unexplored, 1 free, 2 occupied. Each
step the mapper turns what the camera sees into a *local map*, the 61 x 61 cell square in front
of the camera (camera at the middle of its near edge, aligned with the camera heading), and
registration writes it into the global map with a max at world cells, so occupied wins over
free and known never becomes unknown.

Rather than filling a 61 x 61 local grid and rotating it (a 30 deg rotation of a grid leaves
holes and double hits), every world cell of a small static *box* around the camera is
classified directly in the camera frame: the box is the bounding box, for the current heading,
of every cell the local map can touch within the sensor reach, so it holds all of it and little
else (64 x 64 cells with the defaults, against 129 x 129 for a square around the camera). The
box is cut out of the global map with one dynamic slice, maxed with the observation and
written back with one dynamic update slice: a step reads and writes the box only, never the
full map (inside a jitted scan the update is in place).

Mappers (``MapConfig.mapper``, static), all limited to the local window, the field-of-view
wedge and the sensor reach (max_depth plus half a cell diagonal):

- ``depth``: a box cell is observed when its centre lies at a distance in [min_depth, hit] of
  its depth ray (the image column it projects into, ``ray_columns``). Nearer than the hit it
  is free; a ground-truth obstacle cell whose centre is at most half a cell diagonal beyond
  the surface struck by its ray, or by one of the two rays beside it, is occupied (rays are
  1.2 deg apart: at 5 m, 1.3 cells, and an oblique wall would otherwise show gaps between
  them). An obstacle cell that a ray passed beside (nearer than the hit) is occupied too: it
  was seen between the rays.
- ``anticipated``: the ground truth (free 1, obstacle 2) of every cell within
  ``anticipation_growth_cells`` cells of the visible part of some depth ray (from min_depth to
  its surface): behind what the camera sees, and beside the edges of what it sees. A
  superset of ``depth`` that agrees with it where both write (see ``_anticipated_local``).
- ``noisy``: ``anticipated`` with square blobs of ``noise_blob_cells`` cells, fixed in world
  coordinates by the key, in which obstacles are reported free (false negatives, share
  ``noise_false_negative`` of the blobs; "a wall predicted as free space", paper) or free
  cells occupied (false positives, share ``noise_false_positive``). The noise is a pure
  function of (key, world cell): pass one key per episode for a persistent, consistent mapper
  error, a fresh key per step for fresh noise (false positives then accumulate under max
  registration).

Performance rules learned on XLA:CPU (docs/design/mapping.md): each mapper does exactly one gather
per box cell (from a small per-ray table) and its result feeds exactly one consumer; a second
consumer or a stencil over it makes XLA run the gather unfused, 10x slower. The box is a power
of two wide, where the vmapped write is 3 to 10 times faster.

Every function works on ONE environment and is jit- and vmap-able.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxcam.config import MAPPERS, CoreConfig, MapConfig, SensorConfig, WorldConfig
from jaxcam.grid import as_grid, grid_window, whole_grid, window_indices

UNEXPLORED = 0
FREE = 1
OCCUPIED = 2

# Half the diagonal of a cell, in cells: the centre of the cell a ray struck lies at most this
# far beyond the hit distance.
_HALF_CELL_DIAGONAL = 0.5 * math.sqrt(2.0)


# --------------------------------------------------------------------------- static geometry


def heading_unit_vectors(world_config: WorldConfig) -> np.ndarray:
    """float32[heading_count, 2]: (cos, sin) of every heading index, with exact 0, 1/2 and 1.

    A table instead of jnp.cos(angle): the 90 deg rotations then move sample points by exact
    whole cells, so a crop of a rot90-rotated map equals the rot90 of a crop bit for bit.
    """
    angles = np.arange(world_config.heading_count) * math.radians(world_config.heading_step_degrees)
    table = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    table[np.abs(table) < 1e-12] = 0.0
    return table.astype(np.float32)


@dataclass(frozen=True)
class _BoxGeometry:
    """Static shape and per-heading placement of the box of world cells a mapper classifies."""

    shape: tuple[int, int]  # (rows, cols) of the box
    origin_offsets: np.ndarray  # int32[heading_count, 2]: box (row, col) origin minus the camera cell


def _reach_cells(config: CoreConfig) -> float:
    """How far (cells) from the camera a cell any mapper writes can lie: the sensor range
    plus the half cell diagonal by which the centre of a struck cell can lie beyond the hit."""
    return config.sensor.max_depth / config.world.cell_size + _HALF_CELL_DIAGONAL


def _local_region_boundary(config: CoreConfig) -> np.ndarray:
    """float64[N, 2] (forward, lateral) cells: dense points on the boundary of the region a
    mapper may write, the local window cut by the field-of-view wedge and the sensor reach.

    The region is convex, so every linear function (a world axis, for any heading) takes its
    extremes on this boundary.
    """
    size = config.map.local_map_size
    half_fov = math.radians(config.sensor.field_of_view_degrees) / 2
    reach = _reach_cells(config)
    along = np.linspace(0.0, 1.0, 200_001)[:, None]
    segments = (
        ((0.0, -size / 2), (0.0, size / 2)),  # near edge of the window
        ((size, -size / 2), (size, size / 2)),  # far edge
        ((0.0, size / 2), (size, size / 2)),  # left edge
        ((0.0, -size / 2), (size, -size / 2)),  # right edge
        ((0.0, 0.0), (2 * reach * math.cos(half_fov), 2 * reach * math.sin(half_fov))),  # wedge, left
        ((0.0, 0.0), (2 * reach * math.cos(half_fov), -2 * reach * math.sin(half_fov))),  # wedge, right
    )
    pieces = [np.asarray(start) + along * (np.asarray(end) - np.asarray(start)) for start, end in segments]
    arc = np.linspace(-half_fov, half_fov, 200_001)
    pieces.append(reach * np.stack([np.cos(arc), np.sin(arc)], axis=1))
    points = np.concatenate(pieces)
    forward, lateral = points[:, 0], points[:, 1]
    tolerance = 1e-9
    inside = (
        (forward >= -tolerance)
        & (forward <= size + tolerance)
        & (np.abs(lateral) <= size / 2 + tolerance)
        & (np.abs(lateral) <= forward * math.tan(half_fov) + tolerance)
        & (np.hypot(forward, lateral) <= reach + tolerance)
    )
    return points[inside]


@functools.cache
def _box_geometry(config: CoreConfig) -> _BoxGeometry:
    """Bounding box, per camera heading, of the cells the local map can touch.

    A cell whose centre lies at offset d (cells, along one world axis) from the camera has an
    index offset in [d - 0.5, d + 0.5) from the camera cell, whatever the camera's sub-cell
    position; 0.01 cell of slack covers float32 rounding at the region's edge. The column
    count is rounded up to a power of two (64 with the defaults, exactly what is needed):
    under vmap the box's read and write become a gather and a scatter whose CPU kernels are
    3 to 10 times slower for other widths (docs/design/mapping.md).
    """
    slack = 0.01
    boundary = _local_region_boundary(config)
    spans = []
    for cos, sin in heading_unit_vectors(config.world).astype(np.float64):
        x = boundary[:, 0] * cos - boundary[:, 1] * sin
        y = boundary[:, 0] * sin + boundary[:, 1] * cos
        spans.append(
            (
                math.ceil(y.min() - slack - 0.5),
                math.ceil(y.max() + slack + 0.5) - 1,
                math.ceil(x.min() - slack - 0.5),
                math.ceil(x.max() + slack + 0.5) - 1,
            )
        )
    rows = max(high - low + 1 for low, high, _, _ in spans)
    needed_cols = max(high - low + 1 for _, _, low, high in spans)
    cols = 1 << (needed_cols - 1).bit_length()
    offsets = np.array(
        [
            (row_low, col_low - (cols - (col_high - col_low + 1)) // 2)
            for row_low, _, col_low, col_high in spans
        ],
        dtype=np.int32,
    )
    return _BoxGeometry(shape=(rows, cols), origin_offsets=offsets)


def box_shape(config: CoreConfig) -> tuple[int, int]:
    """(rows, cols) of the world-cell box the configured mapper classifies and writes each step."""
    return _box_geometry(config).shape


def box_origin(grid_shape, position, camera_heading, config: CoreConfig) -> jax.Array:
    """int32[2] (row, col): the grid cell of the box's first cell for a camera pose, the only
    cells ``update_global_map`` writes being the box (``box_shape``) from there (a grid smaller
    than the box holds part of it). The planners update what they derive from the map there.

    The box is slid inside the grid near the edges (one shape for all poses): the slid box
    still holds every in-grid cell of the wanted one.
    """
    geometry = _box_geometry(config)
    box_rows, box_cols = geometry.shape
    height, width = grid_shape
    position_cells = jnp.asarray(position, jnp.float32) / jnp.float32(config.world.cell_size)  # (x, y)
    camera_cell = jnp.floor(position_cells[::-1]).astype(jnp.int32)  # (row, col)
    heading = jnp.mod(jnp.asarray(camera_heading, jnp.int32), config.world.heading_count)
    wanted = camera_cell + jnp.asarray(geometry.origin_offsets)[heading]
    return jnp.clip(wanted, 0, jnp.array([max(0, height - box_rows), max(0, width - box_cols)], jnp.int32))


# --------------------------------------------------------------------------- registration


def register(global_map, rows, cols, values) -> jax.Array:
    """Scatter-max ``values`` (uint8 0/1/2) into ``global_map`` at cells (rows, cols).

    Occupied wins over free, free over unexplored, in whatever order the cells come;
    duplicates are fine, cells outside the grid are dropped. rows, cols, values share a shape.
    """
    global_map = jnp.asarray(global_map)
    rows = jnp.asarray(rows, jnp.int32)
    cols = jnp.asarray(cols, jnp.int32)
    values = jnp.asarray(values).astype(global_map.dtype)
    if global_map.ndim != 2:
        raise ValueError(
            f"global_map must be a 2-D grid [H, W], got shape {global_map.shape}; vmap over batches"
        )
    if not (rows.shape == cols.shape == values.shape):
        raise ValueError(
            f"rows, cols and values must share one shape, got {rows.shape}, {cols.shape}, {values.shape}"
        )
    height, width = global_map.shape
    inside = (rows >= 0) & (rows < height) & (cols >= 0) & (cols < width)
    # Negative indices would wrap around NumPy-style before mode="drop" sees them: move every
    # outside cell past the end instead.
    rows = jnp.where(inside, rows, height)
    return global_map.at[rows, cols].max(values, mode="drop")


def explored_area(global_map, cell_size) -> jax.Array:
    """float32 m^2: number of known (non-zero) cells times the cell area (``c`` of paper Eq. 1)."""
    global_map = jnp.asarray(global_map)
    known = jnp.count_nonzero(global_map).astype(jnp.float32)
    return known * jnp.asarray(cell_size, jnp.float32) ** 2


# --------------------------------------------------------------------------- mappers


@dataclass(frozen=True)
class _CameraBox:
    """The box for one camera pose: where it is and each of its cells in the camera frame."""

    origin: jax.Array  # int32[2] (row, col) of box[0, 0] in the (possibly padded) grid
    forward: jax.Array  # float32[rows, cols]: cell centre ahead of the camera, cells
    lateral: jax.Array  # float32[rows, cols]: cell centre to the camera's left, cells


def _camera_box(
    grid_shape, position, camera_heading, config: CoreConfig, geometry: _BoxGeometry
) -> _CameraBox:
    cell_size = config.world.cell_size
    box_rows, box_cols = geometry.shape
    position_cells = jnp.asarray(position, jnp.float32) / jnp.float32(cell_size)  # (x, y)
    heading = jnp.mod(jnp.asarray(camera_heading, jnp.int32), config.world.heading_count)
    origin = box_origin(grid_shape, position, camera_heading, config)
    # The cells' own indices (grid.window_indices: not the origin's arithmetic again in every cell).
    x = window_indices(origin[1], box_cols, grid_shape[1]).astype(jnp.float32) + (0.5 - position_cells[0])  # [cols]
    y = window_indices(origin[0], box_rows, grid_shape[0]).astype(jnp.float32) + (0.5 - position_cells[1])  # [rows]
    cos, sin = jnp.asarray(heading_unit_vectors(config.world))[heading]
    forward = x[None, :] * cos + y[:, None] * sin
    lateral = y[:, None] * cos - x[None, :] * sin
    return _CameraBox(origin=origin, forward=forward, lateral=lateral)


def _window_and_wedge(box: _CameraBox, config: CoreConfig) -> jax.Array:
    """bool[rows, cols]: centre inside the local window and the field-of-view wedge."""
    size = config.map.local_map_size
    tan_half_fov = math.tan(math.radians(config.sensor.field_of_view_degrees) / 2)
    in_window = (box.forward >= 0) & (box.forward < size) & (jnp.abs(box.lateral) <= size / 2)
    in_wedge = (box.forward > 0) & (jnp.abs(box.lateral) <= box.forward * tan_half_fov)
    return in_window & in_wedge


def ray_columns(forward, lateral, sensor_config: SensorConfig) -> jax.Array:
    """int32 image column (= depth ray) that camera-frame points (forward, lateral) project into.

    Pinhole camera, the convention of ``sensors.column_angle_offsets``: column c covers image
    coordinates lateral / forward in tan(fov/2) * (1 - 2 (c + [0, 1]) / W), left edge first, and
    its ray goes through the column centre. This is the ray nearest in angle up to a sliver at
    each column boundary (second order in the 1.2 deg column width), and costs a division
    instead of an arctan. Points outside the view are clipped to the edge columns.
    """
    rays = sensor_config.num_rays
    tan_half_fov = math.tan(math.radians(sensor_config.field_of_view_degrees) / 2)
    ahead = forward > 0
    slope = lateral / jnp.where(ahead, forward, 1.0)
    column = jnp.floor((1.0 - slope / tan_half_fov) * (rays / 2)).astype(jnp.int32)
    return jnp.where(ahead, jnp.clip(column, 0, rays - 1), 0)


def _sliding_max(profile: jax.Array, half_width: int) -> jax.Array:
    """``out[c] = max(profile[c - n : c + n + 1])`` (clipped at the ends), float[R]."""
    if half_width == 0:
        return profile
    rays = profile.shape[0]
    window = 2 * half_width + 1
    grown = jnp.pad(profile, (half_width, half_width), constant_values=-jnp.inf)
    covered = 1
    while covered < window:  # doubling: grown[i] holds the max of `covered` entries from i
        step = min(covered, window - covered)
        grown = jnp.maximum(grown[:-step], grown[step:])
        covered += step
    return grown[:rays]


def _depth_local(obstacle, box: _CameraBox, depths, config: CoreConfig) -> jax.Array:
    """uint8[rows, cols] 0/1/2: the ``depth`` mapper on the box."""
    cell_size = config.world.cell_size
    rays = config.sensor.num_rays
    distance_squared = box.forward**2 + box.lateral**2
    candidate = _window_and_wedge(box, config) & (
        distance_squared >= (config.sensor.min_depth / cell_size) ** 2
    )
    depths = jnp.asarray(depths, jnp.float32)
    hit = depths / jnp.float32(cell_size)
    # A ray that reached max_depth struck nothing: no surface lies beyond its end. An
    # obstacle cell may also be struck by either ray beside its own: at 5 m the rays are 1.3
    # cells apart, and a wall seen obliquely would otherwise show gaps between them.
    surface = _sliding_max(jnp.where(depths < config.sensor.max_depth, hit + _HALF_CELL_DIAGONAL, hit), 1)
    # One gather per cell from a [2R] table (free limit of each ray, then its surface limit),
    # picked by the cell's ground truth: measured 7x faster on CPU than gathering the hit and
    # deriving both limits per cell, which XLA duplicated into several fusions (docs/design/mapping.md).
    limits = jnp.concatenate([hit**2, surface**2])
    limit = limits[ray_columns(box.forward, box.lateral, config.sensor) + obstacle.astype(jnp.int32) * rays]
    seen = candidate & jnp.where(obstacle, distance_squared <= limit, distance_squared < limit)
    return jnp.where(seen, jnp.uint8(FREE) + obstacle.astype(jnp.uint8), jnp.uint8(UNEXPLORED))


@functools.cache
def _anticipation_bands(config: CoreConfig) -> tuple[tuple[int, ...], tuple[float, ...]]:
    """(half_widths, thresholds) of the ``anticipated`` mapper's column bands.

    Image columns are uniform in slope t = lateral / forward, width dt = 2 tan(fov/2) / R. The
    rays that can pass within rho of a cell at distance d and slope t have slopes within
    w = (1 + t^2) u / (1 - |t| u) of t, u = tan(asin(rho / d)); the cell lies in its own
    column, so they are at most floor(w / dt + 0.5) columns away. Half-width n serves the cells
    with w < (n + 0.5) dt, the threshold; band b serves the cells at or above threshold b - 1
    and below threshold b; the last band spans every column.
    """
    rays = config.sensor.num_rays
    rho = float(config.map.anticipation_growth_cells)
    slope_width = 2 * math.tan(math.radians(config.sensor.field_of_view_degrees) / 2) / rays
    farthest = _reach_cells(config)
    fewest = math.floor(rho / math.sqrt(max(farthest**2 - rho**2, 1e-9)) / slope_width + 0.5)
    half_widths = [min(max(fewest, 1), rays - 1)]
    while half_widths[-1] < rays - 1:
        half_widths.append(min(rays - 1, max(half_widths[-1] + 1, math.ceil(half_widths[-1] * 1.3))))
    thresholds = tuple((width + 0.5) * slope_width for width in half_widths[:-1])
    return tuple(half_widths), thresholds


def _anticipated_local(obstacle, box: _CameraBox, depths, config: CoreConfig) -> jax.Array:
    """uint8[rows, cols] 0/1/2: ground truth of the cells near the visible part of some ray.

    A cell of the window and the wedge, within the sensor reach, is written (with its ground
    truth) when it lies within rho = anticipation_growth_cells cells of the visible part of a
    depth ray, the segment from min_depth to the ray's surface: up to rho cells behind what
    the camera sees or beside its edge. Computed as a slight superset: from the cell's
    distance and slope, a band of n columns to either side holds every ray that can pass
    within rho (``_anticipation_bands``), and the cell is written when its distance is at most
    rho beyond the farthest surface in that band and at least min_depth - rho. Tested to hold
    every cell within rho of a visible ray segment and none farther than 2 rho
    (tests/test_mapping.py); it holds every cell the ``depth`` mapper writes.

    Cost: one gather per cell from a small [bands * R] table, as for ``depth``. Each further
    gather per cell costs about as much as the whole ``depth`` rule (a sparse-table range max
    with two gathers measured 1.5x this), and a grid dilation of the visible set 3 to 20
    times: its stencil made XLA either recompute the gather per neighbour or run it unfused
    (docs/design/mapping.md).
    """
    cell_size = config.world.cell_size
    rays = config.sensor.num_rays
    rho = float(config.map.anticipation_growth_cells)
    half_widths, thresholds = _anticipation_bands(config)
    depths = jnp.asarray(depths, jnp.float32)
    hit = depths / jnp.float32(cell_size)
    # The depth mapper's occupied cells reach the surface of the rays beside their own.
    surface = jnp.where(depths < config.sensor.max_depth, hit + _HALF_CELL_DIAGONAL, hit)
    limits = jnp.concatenate([_sliding_max(surface, max(width, 1)) + rho for width in half_widths]) ** 2
    distance_squared = box.forward**2 + box.lateral**2
    ahead = box.forward > 0
    slope = jnp.abs(box.lateral) / jnp.where(ahead, box.forward, 1.0)
    spread = rho / jnp.sqrt(jnp.maximum(distance_squared - rho**2, 1e-6))  # tan(asin(rho / d))
    denominator = 1.0 - slope * spread
    # Cells within rho of the camera, or whose cone of rays reaches sideways past 90 deg,
    # take the last band (every column).
    reaches_all = (distance_squared <= rho**2 * (1.0 + 1e-6)) | (denominator <= 0)
    width = (1.0 + slope**2) * spread / jnp.where(denominator > 0, denominator, 1.0)
    band = jnp.zeros(width.shape, jnp.int32)
    for threshold in thresholds:
        band = band + (width >= threshold).astype(jnp.int32)
    band = jnp.where(reaches_all, len(thresholds), band)
    limit = limits[band * rays + ray_columns(box.forward, box.lateral, config.sensor)]
    near_limit = max(0.0, config.sensor.min_depth / cell_size - rho) ** 2
    written = (
        _window_and_wedge(box, config)
        & (distance_squared <= _reach_cells(config) ** 2)
        & (distance_squared >= near_limit)
        & (distance_squared <= limit)
    )
    return jnp.where(written, jnp.uint8(FREE) + obstacle.astype(jnp.uint8), jnp.uint8(UNEXPLORED))


def _hash_bits(rows, cols, seed) -> jax.Array:
    """uint32 per cell: a cheap integer hash (lowbias32) of (row, col, seed)."""
    value = (
        seed
        ^ (rows.astype(jnp.uint32) * jnp.uint32(0x9E3779B1))
        ^ (cols.astype(jnp.uint32) * jnp.uint32(0x85EBCA77))
    )
    value = value ^ (value >> 16)
    value = value * jnp.uint32(0x7FEB352D)
    value = value ^ (value >> 15)
    value = value * jnp.uint32(0x846CA68B)
    return value ^ (value >> 16)


def blob_noise(rows, cols, key, map_config: MapConfig):
    """(false_negative bool, false_positive bool) at world cells (rows, cols), same shape.

    World cells are grouped in squares of ``noise_blob_cells`` (the square grid shifted by the
    key); a square is a false-negative blob with probability ``noise_false_negative`` and,
    independently, a false-positive blob with probability ``noise_false_positive`` (16-bit
    resolution: one hash per cell gives both). A pure function of (key, cell): the same key
    always gives the same blobs at the same world cells.
    """
    bits = jax.random.bits(key, (3,), jnp.uint32)
    blob = map_config.noise_blob_cells
    shift_rows = (bits[1] % jnp.uint32(blob)).astype(jnp.int32)
    shift_cols = (bits[2] % jnp.uint32(blob)).astype(jnp.int32)
    hashed = _hash_bits((rows + shift_rows) // blob, (cols + shift_cols) // blob, bits[0])
    scale = float(1 << 16)
    false_negative = (hashed & jnp.uint32(0xFFFF)) < jnp.uint32(
        round(map_config.noise_false_negative * scale)
    )
    false_positive = (hashed >> 16) < jnp.uint32(round(map_config.noise_false_positive * scale))
    return false_negative, false_positive


def _noisy_local(obstacle, box: _CameraBox, depths, key, config: CoreConfig) -> jax.Array:
    anticipated = _anticipated_local(obstacle, box, depths, config)
    box_rows, box_cols = anticipated.shape
    rows = box.origin[0] + jnp.arange(box_rows, dtype=jnp.int32)[:, None]
    cols = box.origin[1] + jnp.arange(box_cols, dtype=jnp.int32)[None, :]
    false_negative, false_positive = blob_noise(rows, cols, key, config.map)
    noisy = jnp.where((anticipated == OCCUPIED) & false_negative, jnp.uint8(FREE), anticipated)
    return jnp.where((anticipated == FREE) & false_positive, jnp.uint8(OCCUPIED), noisy)


def _check_inputs(occupancy, global_map, depths, config: CoreConfig) -> None:
    if occupancy.ndim != 2:
        raise ValueError(
            f"occupancy must be a 2-D bool grid [H, W], got shape {occupancy.shape}; vmap over batches"
        )
    if global_map.shape != occupancy.shape:
        raise ValueError(
            f"global_map must have the scene grid's shape {occupancy.shape}, got {global_map.shape}; "
            "start from jnp.zeros(occupancy.shape, jnp.uint8)"
        )
    if depths.shape != (config.sensor.num_rays,):
        raise ValueError(
            f"depths must be float32[{config.sensor.num_rays}] (one per image column), "
            f"got shape {depths.shape}"
        )
    if config.map.mapper not in MAPPERS:
        raise ValueError(f"mapper must be one of {MAPPERS}, got {config.map.mapper!r}")


def local_observation(occupancy, pose, depths, key, config: CoreConfig):
    """The configured mapper's observation on its box: (values uint8[rows, cols], origin int32[2]).

    ``values[a, b]`` is what the mapper reports for world cell ``origin + (a, b)`` (0 = nothing).
    The grid must be at least the box (``box_shape(config)``); ``update_global_map`` pads
    smaller grids.
    """
    geometry = _box_geometry(config)
    box = _camera_box(occupancy.shape, pose.position, pose.camera_heading, config, geometry)
    obstacle = grid_window(as_grid(occupancy), box.origin, geometry.shape)
    if config.map.mapper == "depth":
        values = _depth_local(obstacle, box, depths, config)
    elif config.map.mapper == "anticipated":
        values = _anticipated_local(obstacle, box, depths, config)
    else:
        values = _noisy_local(obstacle, box, depths, key, config)
    return values, box.origin


def registration_offset(key, config: CoreConfig) -> jax.Array:
    """int32[2] (rows, cols): the cells a mapper with pose noise misplaces its view by this step.

    The position error is N(0, ``MapConfig.pose_noise``) metres per axis, drawn afresh each step
    (a localisation error, not a drift), rounded to whole cells: the local observation is made at
    the true pose and registered at the erroneous one, so the map gets shifted walls and free space.
    """
    error = config.map.pose_noise * jax.random.normal(key, (2,), jnp.float32)  # (x, y) metres
    return jnp.round(error[::-1] / config.world.cell_size).astype(jnp.int32)


def shifted(values, offset) -> jax.Array:
    """``values`` [R, C] moved by ``offset`` (rows, cols) within its box; what leaves the box is lost.

    The view moves inside the mapper's box rather than the box on the grid, so grids no larger than
    the box (which are padded to it) get the error too; the box has a margin around the wedge.
    """
    rows = jnp.arange(values.shape[0])[:, None] - offset[0]
    cols = jnp.arange(values.shape[1])[None, :] - offset[1]
    inside = (rows >= 0) & (rows < values.shape[0]) & (cols >= 0) & (cols < values.shape[1])
    moved = values[jnp.clip(rows, 0, values.shape[0] - 1), jnp.clip(cols, 0, values.shape[1] - 1)]
    return jnp.where(inside, moved, 0).astype(values.dtype)


def update_global_map_with_gain(occupancy, global_map, pose, depths, key, config: CoreConfig, offset=None):
    """``update_global_map`` and the area it newly explored (float32 m^2), in one pass.

    ``offset`` (int32[2] rows, cols; ``registration_offset``, None = exact): the view is written
    that many cells away from where it was seen (pose noise of the mapper).

    The gain equals ``explored_area(new) - explored_area(old)`` but is counted on the box
    only: reducing the whole 250 x 250 map every step costs 3 to 6 times the update (docs/design/mapping.md).
    ``occupancy``: bool[H, W] or a ``grid.SceneOfBank``.
    """
    occupancy = as_grid(occupancy)
    global_map = jnp.asarray(global_map, jnp.uint8)
    depths = jnp.asarray(depths, jnp.float32)
    _check_inputs(occupancy, global_map, depths, config)
    cell_area = jnp.float32(config.world.cell_size) ** 2
    height, width = occupancy.shape
    box_rows, box_cols = box_shape(config)
    if height < box_rows or width < box_cols:
        # Static shapes: only grids smaller than the box pay for padding (outside = obstacle,
        # and whatever lands outside is cut away again).
        padding = ((0, max(0, box_rows - height)), (0, max(0, box_cols - width)))
        padded_map, _ = update_global_map_with_gain(
            jnp.pad(whole_grid(occupancy), padding, constant_values=True),
            jnp.pad(global_map, padding),
            pose,
            depths,
            key,
            config,
            offset,
        )
        new_map = padded_map[:height, :width]
        gained = jnp.count_nonzero(new_map) - jnp.count_nonzero(global_map)
        return new_map, gained.astype(jnp.float32) * cell_area
    values, origin = local_observation(occupancy, pose, depths, key, config)
    if offset is not None:
        values = shifted(values, offset)
    old = lax.dynamic_slice(global_map, (origin[0], origin[1]), (box_rows, box_cols))
    # The mapper's values must feed one consumer only: a second one (say, counting them)
    # makes XLA run their gather unfused, 10x slower on CPU. The gain is counted on the box
    # read back from the updated map instead.
    new_map = lax.dynamic_update_slice(global_map, jnp.maximum(old, values), (origin[0], origin[1]))
    new = lax.dynamic_slice(new_map, (origin[0], origin[1]), (box_rows, box_cols))
    gained = jnp.count_nonzero((old == UNEXPLORED) & (new != UNEXPLORED))
    return new_map, gained.astype(jnp.float32) * cell_area


def update_global_map(occupancy, global_map, pose, depths, key, config: CoreConfig) -> jax.Array:
    """uint8[H, W]: ``global_map`` with the configured mapper's view from ``pose`` registered.

    occupancy: bool[H, W] ground truth (True = obstacle); global_map: uint8[H, W] 0/1/2;
    pose: ``kinematics.Pose`` (the camera pose is used); depths: float32[R] the depth scan of
    ``pose`` (``sensors.depth_scan``), left edge first; key: PRNG key (``noisy`` only);
    config: static ``CoreConfig``. Only the box around the camera is read and written.
    """
    return update_global_map_with_gain(occupancy, global_map, pose, depths, key, config)[0]


# --------------------------------------------------------------------------- egocentric crop


def _crop_sample_cells(position, camera_heading, crop_indices, config: CoreConfig):
    """(rows, cols) int32[n, n]: the map cell under crop cells (crop_indices x crop_indices).

    Crop cell (u, v) shows the point ``position + cell_size * ((C//2 - u) * heading +
    (C//2 - v) * left)``, ``left`` the heading turned +90 deg (nearest neighbour: the cell
    holding the point).
    """
    centre = config.map.crop_size // 2
    position_cells = jnp.asarray(position, jnp.float32) / jnp.float32(config.world.cell_size)
    heading = jnp.mod(jnp.asarray(camera_heading, jnp.int32), config.world.heading_count)
    cos, sin = jnp.asarray(heading_unit_vectors(config.world))[heading]
    offsets = jnp.asarray(centre - np.asarray(crop_indices), jnp.float32)
    ahead = offsets[:, None]  # crop rows: forward
    left = offsets[None, :]  # crop columns: to the left
    x = position_cells[0] + ahead * cos - left * sin
    y = position_cells[1] + ahead * sin + left * cos
    return jnp.floor(y).astype(jnp.int32), jnp.floor(x).astype(jnp.int32)


def _read_cells(global_map, rows, cols) -> jax.Array:
    """global_map[rows, cols], 0 (unexplored) outside the grid."""
    height, width = global_map.shape
    inside = (rows >= 0) & (rows < height) & (cols >= 0) & (cols < width)
    values = global_map.reshape(-1)[jnp.where(inside, rows * width + cols, 0)]
    return jnp.where(inside, values, jnp.zeros((), global_map.dtype))


def _check_map(global_map) -> None:
    if global_map.ndim != 2:
        raise ValueError(
            f"global_map must be a 2-D grid [H, W], got shape {global_map.shape}; vmap over batches"
        )


def egocentric_crop(global_map, position, camera_heading, config: CoreConfig) -> jax.Array:
    """uint8[C, C] (C = crop_size, 125): the global map around the agent, turned to the camera.

    Orientation: the agent is the centre cell (C // 2, C // 2); the camera heading points to
    row 0 ("up"); column 0 is the camera's left. Crop cell (u, v) shows the map cell holding the
    point ``position + cell_size * ((C//2 - u) * heading + (C//2 - v) * left)`` (nearest
    neighbour), ``left`` the heading turned +90 deg. Outside the grid reads 0 (unexplored): the
    map shows what the agent knows, and it never observed there.

    This is the reference crop (15,625 gathers, the dearest call here); the networks take
    ``network_crop``, which samples only what the resize keeps.
    """
    global_map = jnp.asarray(global_map)
    _check_map(global_map)
    rows, cols = _crop_sample_cells(position, camera_heading, np.arange(config.map.crop_size), config)
    return _read_cells(global_map, rows, cols)


@functools.cache
def _resize_footprints(source: int, size: int) -> np.ndarray:
    """int32[size, span]: the source cells each output cell's square overlaps, padded by repeats."""
    footprints = []
    for index in range(size):
        low = (index * source) // size
        high = -((-(index + 1) * source) // size)  # ceil((index + 1) * source / size)
        footprints.append(list(range(low, max(high, low + 1))))
    span = max(len(cells) for cells in footprints)
    return np.array([cells + [cells[0]] * (span - len(cells)) for cells in footprints], dtype=np.int32)


def _nearest_indices(source: int, size: int) -> np.ndarray:
    """int32[size]: the source cell under each output cell's centre."""
    return np.minimum(((np.arange(size) + 0.5) * source / size).astype(np.int32), source - 1)


def resize_crop(crop, size: int, pooling: str = "max") -> jax.Array:
    """uint8[size, size]: a square crop resized (e.g. 125 -> 50 for the networks); static args.

    pooling "max": each output cell is the max of the crop cells its square overlaps (2.5 ->
    3 cells for 125 -> 50), so a one-cell wall survives the resize and occupied wins over free
    over unexplored, as in registration. "nearest": the crop cell under the output cell's
    centre (crop index floor((u + 0.5) * C / size)); thin walls can fall between samples.
    """
    crop = jnp.asarray(crop)
    if crop.ndim != 2 or crop.shape[0] != crop.shape[1]:
        raise ValueError(f"crop must be a square 2-D map [C, C], got shape {crop.shape}; vmap over batches")
    if not isinstance(size, int) or size < 1:
        raise ValueError(f"size must be a static int >= 1, got {size!r}")
    if pooling == "nearest":
        indices = jnp.asarray(_nearest_indices(crop.shape[0], size))
        return crop[indices[:, None], indices[None, :]]
    if pooling != "max":
        raise ValueError(f"pooling must be 'max' or 'nearest', got {pooling!r}")
    footprints = jnp.asarray(_resize_footprints(crop.shape[0], size))
    rows_max = jnp.max(crop[footprints], axis=1)  # [size, C]
    return jnp.max(rows_max[:, footprints], axis=2)  # [size, size]


def network_crop(global_map, position, camera_heading, config: CoreConfig) -> jax.Array:
    """uint8[N, N] (N = network_crop_size, 50): the egocentric crop at the networks' size.

    Orientation as ``egocentric_crop``. ``crop_pooling`` "nearest" equals
    ``resize_crop(egocentric_crop(...), N, "nearest")`` exactly (same sample points, 2,500
    gathers instead of 15,625). "max" approximates ``resize_crop(..., "max")``: output cell
    (u, v) is the max over the 3 x 3 map cells around the cell under crop cell
    (floor((u + 0.5) C / N), floor((v + 0.5) C / N)); with 2.5-cell spacing these blocks
    overlap, so every map cell under the crop reaches some output cell and no wall is lost
    (tested to agree with the exact area max on most cells; 9 gathers per output, ~5x the
    cost of "nearest", docs/design/mapping.md).
    """
    global_map = jnp.asarray(global_map)
    _check_map(global_map)
    indices = _nearest_indices(config.map.crop_size, config.map.network_crop_size)
    rows, cols = _crop_sample_cells(position, camera_heading, indices, config)
    if config.map.crop_pooling == "nearest":
        return _read_cells(global_map, rows, cols)
    if config.map.crop_pooling != "max":
        raise ValueError(f"crop_pooling must be 'max' or 'nearest', got {config.map.crop_pooling!r}")
    pooled = _read_cells(global_map, rows, cols)
    for row_offset in (-1, 0, 1):
        for col_offset in (-1, 0, 1):
            if (row_offset, col_offset) != (0, 0):
                pooled = jnp.maximum(pooled, _read_cells(global_map, rows + row_offset, cols + col_offset))
    return pooled
