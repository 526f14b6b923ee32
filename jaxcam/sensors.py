"""What the camera sees: depth scan, column-rendered RGB-D image, object visibility (paper Suppl. D; ``SensorConfig``).

All sensing is ray casting on the occupancy grid (True = obstacle; cells outside the grid are
obstacles). ``cast_rays`` is loop-free: a ray from ``o`` along ``u`` crosses the vertical cell
boundaries at parameters ``t_k = t_0 + k / |u_x|`` and the horizontal ones likewise, so all
crossings within range are computed at once, the cell *entered* at each crossing is gathered,
and the hit is the smallest crossing parameter that enters an obstacle. This beat a
fixed-trip ``fori_loop`` DDA on CPU (docs/design/sensors.md).

Camera model: a pinhole camera with square pixels at ``camera_height``, horizontal field of
view ``field_of_view_degrees``, looking along the camera's world heading. Image column ``c``
(left edge of the view first, i.e. the larger angle first) looks along the pinhole ray through
its centre, so column angles are ``atan`` spaced, not equally spaced; the depth scan uses the
same rays, one per column. The depth scan reports the Euclidean distance along each ray; the
image's depth channel reports z-depth (distance along the optical axis), as depth cameras and
Habitat do.

Frames: cell (row i, col j) covers x in [j, j+1) * cell, y in [i, i+1) * cell; angles are
radians from +x toward +y.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxcam.config import CoreConfig, SensorConfig, WorldConfig, field_of_view_radians, heading_radians
from jaxcam.grid import as_grid, grid_cells
from jaxcam.kinematics import Pose, wrap_angle

GOAL_COLOR_NAMES = ("red", "green", "blue", "yellow", "white", "pink", "black", "cyan")
# uint8[8, 3] RGB, in the order of GOAL_COLOR_NAMES (MultiON's 8 goal colours).
GOAL_COLORS = np.array(
    [
        [255, 0, 0],
        [0, 255, 0],
        [0, 0, 255],
        [255, 255, 0],
        [255, 255, 255],
        [255, 105, 180],
        [0, 0, 0],
        [0, 255, 255],
    ],
    dtype=np.uint8,
)

# The render palette (cosmetic; not config numbers). Walls are shaded by the face they show
# and everything fades toward the fog colour with distance, which is what makes a column
# render read as 3-D.
WALL_COLOR = np.array([205, 190, 160], dtype=np.float32)
FLOOR_COLOR = np.array([125, 100, 80], dtype=np.float32)
FLOOR_TILE_COLOR = np.array([110, 88, 70], dtype=np.float32)
CEILING_COLOR = np.array([215, 215, 220], dtype=np.float32)
FOG_COLOR = np.array([70, 70, 80], dtype=np.float32)
Y_FACE_SHADE = 0.75  # walls seen across a y boundary (facing +-y) are darker than x faces
FLOOR_TILE_SIZE = 0.5  # metres; a checker pattern on the floor gives motion and depth cues
FOG_STRENGTH = 0.7  # share of fog colour at render_distance (linear in distance)
GOAL_AMBIENT = 0.55  # goal brightness at grazing incidence; 1.0 where seen head-on

_DISTANCE_EPSILON = 1e-6


def _static_float(value):
    """``value`` as a Python float when it is concrete, else None (it is traced)."""
    try:
        return float(value)
    except (TypeError, jax.errors.ConcretizationTypeError):
        return None


def _static_array(value):
    """``value`` as a NumPy array when it is concrete, else None (it is traced)."""
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, jax.errors.ConcretizationTypeError):
        return None


def _crossing_counts(shape, cell_size, max_range) -> tuple[int, int]:
    """How many x and y boundary crossings can lie within range (static).

    With concrete ``cell_size`` and ``max_range`` a ray travels at most max_range / cell_size
    cells; with traced ones it can still cross at most W + 1 (H + 1) boundaries before it
    leaves the grid, where it stops because outside cells are obstacles.
    """
    height, width = shape
    cell = _static_float(cell_size)
    reach = _static_float(max_range)
    if cell is None or reach is None:
        return width + 1, height + 1
    cells = int(math.ceil(reach / cell)) + 1
    return min(cells, width + 1), min(cells, height + 1)


def _first_hits(occupancy, origin_cells, directions, count_x: int, count_y: int, limit_cells):
    """Ray parameter (in cells) at which each ray first enters an obstacle cell.

    occupancy bool[H, W]; origin_cells float32[2] (x, y in cell units); directions float32[R, 2]
    unit vectors. Returns (t_hit float32[R]: 0 where the origin cell is an obstacle or outside
    the grid; values above ``limit_cells`` mean nothing was hit within it. hit_x_face bool[R]:
    True where the hit crossing is a vertical (x = const) boundary).
    """
    height, width = occupancy.shape
    size = jnp.array([width, height], dtype=jnp.float32)
    first_cell = jnp.floor(origin_cells)
    safe_directions = jnp.where(directions != 0, directions, 1.0)
    # Leaving the grid counts as a hit (outside is obstacle), and the grid is convex: every
    # crossing before the exit enters a cell inside the grid, so gathered indices may simply
    # be clamped (a clamped, wrong cell only ever appears at or after the exit).
    far_side = jnp.where(directions > 0, size, 0.0)
    exit_t = jnp.where(directions != 0, (far_side - origin_cells) / safe_directions, jnp.inf)  # [R, 2]
    k = jnp.arange(max(count_x, count_y), dtype=jnp.float32)

    def occupied(rows, columns):
        rows = jnp.clip(rows, 0, height - 1).astype(jnp.int32)
        columns = jnp.clip(columns, 0, width - 1).astype(jnp.int32)
        return grid_cells(occupancy, rows, columns)

    # Coordinates relative to the origin's cell keep float32 precision where it matters: a ray
    # running along a cell boundary stays within a few ulps of 0 there, not of e.g. 15.0.
    fraction = origin_cells - first_cell

    def axis_hit(along: int, count: int):
        """First obstacle crossing of the boundaries perpendicular to axis ``along`` (0 = x)."""
        across = 1 - along
        direction_along = directions[:, along : along + 1]
        direction_across = directions[:, across : across + 1]
        positive = direction_along > 0
        boundary = jnp.where(positive, 1.0 + k[:count], -k[:count])  # relative to the origin cell
        entered_along = first_cell[along] + jnp.where(positive, boundary, boundary - 1.0)
        parallel = direction_along == 0
        t = jnp.where(parallel, jnp.inf, (boundary - fraction[along]) / safe_directions[:, along : along + 1])
        # Clamp t so far-away (irrelevant) crossings cannot overflow the coordinate.
        coordinate = fraction[across] + jnp.minimum(t, limit_cells + 1.0) * direction_across
        # The cell entered is the one the ray occupies just after the crossing: a coordinate
        # exactly on a boundary while moving toward smaller values belongs to the lower cell
        # (so a ray through a cell corner steps diagonally).
        entered_across = first_cell[across] + jnp.where(
            direction_across < 0, jnp.ceil(coordinate) - 1.0, jnp.floor(coordinate)
        )
        if along == 0:
            hit = occupied(entered_across, entered_along)
        else:
            hit = occupied(entered_along, entered_across)
        return jnp.minimum(jnp.min(jnp.where(hit, t, jnp.inf), axis=-1), exit_t[:, along])

    hit_x = axis_hit(0, count_x)
    hit_y = axis_hit(1, count_y)
    inside = jnp.all((origin_cells >= 0) & (origin_cells < size))
    origin_blocked = ~inside | occupied(first_cell[1], first_cell[0])
    t_hit = jnp.where(origin_blocked, 0.0, jnp.minimum(hit_x, hit_y))
    return t_hit, hit_x <= hit_y


def _cast(occupancy, origin, angles, cell_size, max_range):
    """(distance float32[R] capped at max_range, hit_x_face bool[R]) for flat ``angles`` [R]."""
    count_x, count_y = _crossing_counts(occupancy.shape, cell_size, max_range)
    origin = jnp.asarray(origin, dtype=jnp.float32)
    directions = jnp.stack([jnp.cos(angles), jnp.sin(angles)], axis=-1)
    limit_cells = jnp.asarray(max_range, dtype=jnp.float32) / cell_size
    t_hit, hit_x_face = _first_hits(occupancy, origin / cell_size, directions, count_x, count_y, limit_cells)
    distance = jnp.clip(t_hit * cell_size, 0.0, max_range).astype(jnp.float32)  # also turns -0.0 into 0
    return distance, hit_x_face


def _check_grid(occupancy) -> None:
    if occupancy.ndim != 2:
        raise ValueError(
            f"occupancy must be a 2-D bool[H, W] grid for one environment, got shape {occupancy.shape}; "
            "vmap over environments instead of passing a batch"
        )


def cast_rays(occupancy, origin, angles, cell_size, max_range) -> jax.Array:
    """float32[R]: distance (metres) along each ray to where it enters the first obstacle cell.

    occupancy: bool[H, W], True = obstacle; origin: float[2], (x, y) metres; angles: float[R]
    (any shape works; the result has the same shape), world radians. Rays that hit nothing
    nearer read ``max_range``; an origin inside an obstacle (or outside the grid) reads 0.
    ``cell_size`` and ``max_range`` may be Python floats (fast: the number of boundary
    crossings examined is fixed by max_range / cell_size) or traced scalars (then up to the
    grid size).

    Concrete bad numbers raise ValueError: a NaN or infinite angle, a cell_size or max_range that
    is not a finite number > 0. Traced ones can not be checked; they read NaN instead of a
    plausible-looking depth: a NaN or infinite angle on its own ray, a bad cell_size or
    max_range on every ray (never a negative depth such as a max_range of -1).
    """
    occupancy = jnp.asarray(occupancy)
    _check_grid(occupancy)
    origin = jnp.asarray(origin, dtype=jnp.float32)
    if origin.shape != (2,):
        raise ValueError(f"origin must be float[2] (x, y) metres, got shape {origin.shape}")
    reach = _static_float(max_range)
    if reach is not None and not (math.isfinite(reach) and reach > 0):
        raise ValueError(f"max_range must be a finite number of metres > 0, got {reach}")
    cell = _static_float(cell_size)
    if cell is not None and not (math.isfinite(cell) and cell > 0):
        raise ValueError(f"cell_size must be a finite number of metres > 0, got {cell}")
    concrete_angles = _static_array(angles)
    if concrete_angles is not None and not np.isfinite(concrete_angles).all():
        raise ValueError(f"angles must be finite radians, got {np.count_nonzero(~np.isfinite(concrete_angles))} "
                         "NaN or infinite value(s)")
    angles = jnp.asarray(angles, dtype=jnp.float32)
    distance, _ = _cast(occupancy.astype(bool), origin, angles.reshape(-1), cell_size, max_range)
    valid = jnp.bool_(True)
    for value, concrete in ((cell_size, cell), (max_range, reach)):
        if concrete is None:
            value = jnp.asarray(value, jnp.float32)
            valid = valid & jnp.isfinite(value) & (value > 0)
    if concrete_angles is None:
        valid = valid & jnp.isfinite(angles.reshape(-1))
    return jnp.where(valid, distance, jnp.nan).reshape(angles.shape)


def column_angle_offsets(sensor_config: SensorConfig) -> np.ndarray:
    """float32[W]: each image column's ray angle relative to the optical axis, left edge first.

    Pinhole camera: column c's centre lies at lateral image coordinate
    (1 - 2 (c + 0.5) / W) * tan(fov / 2), so its angle is the arctan of that.
    """
    width = sensor_config.image_width
    half_width = math.tan(field_of_view_radians(sensor_config) / 2.0)
    lateral = (1.0 - 2.0 * (np.arange(width, dtype=np.float64) + 0.5) / width) * half_width
    return np.arctan(lateral).astype(np.float32)


def row_vertical_tangents(sensor_config: SensorConfig) -> np.ndarray:
    """float32[H]: per image row (top first), height gained per metre of z-depth by its ray.

    Square pixels: the vertical half-extent of the image plane is tan(hfov/2) * H / W.
    """
    height, width = sensor_config.image_height, sensor_config.image_width
    half_height = math.tan(field_of_view_radians(sensor_config) / 2.0) * height / width
    return ((1.0 - 2.0 * (np.arange(height, dtype=np.float64) + 0.5) / height) * half_height).astype(
        np.float32
    )


def scan_angles(camera_heading, sensor_config: SensorConfig, world_config: WorldConfig) -> jax.Array:
    """float32[R] (R = image_width): world angle of each column's ray, left edge first.

    The view spans camera angle + fov/2 (left) to camera angle - fov/2 (right); each ray goes
    through its column's centre (pinhole spacing, see ``column_angle_offsets``).
    """
    camera_angle = heading_radians(jnp.asarray(camera_heading, dtype=jnp.float32), world_config)
    return (camera_angle + jnp.asarray(column_angle_offsets(sensor_config))).astype(jnp.float32)


def noisy_depths(depths, key, sensor_config: SensorConfig) -> jax.Array:
    """float32[R]: ``depths`` with N(0, ``depth_noise``) added to every reading that hit a wall
    (below ``max_depth``), kept in [0, max_depth). Readings of nothing stay ``max_depth``: a depth
    camera's noise is on what it measures, it does not invent a wall at the end of its range."""
    noise = sensor_config.depth_noise * jax.random.normal(key, depths.shape, jnp.float32)
    hit = depths < sensor_config.max_depth
    noisy = jnp.clip(depths + noise, 0.0, jnp.nextafter(jnp.float32(sensor_config.max_depth), 0.0))
    return jnp.where(hit, noisy, depths)


def depth_scan(occupancy, pose: Pose, core_config: CoreConfig) -> jax.Array:
    """float32[R]: Euclidean distance along each column's ray to the first obstacle cell.

    Capped at ``max_depth`` (no wall within range reads max_depth). Readings below
    ``min_depth`` are returned as they are; the consumer decides whether they count. ``occupancy``:
    bool[H, W] or a ``grid.SceneOfBank``.
    """
    occupancy = as_grid(occupancy)
    _check_grid(occupancy)
    angles = scan_angles(pose.camera_heading, core_config.sensor, core_config.world)
    distance, _ = _cast(
        occupancy, pose.position, angles, core_config.world.cell_size, core_config.sensor.max_depth
    )
    return distance


def _goal_rgb(goal_colors, count: int) -> jax.Array:
    """float32[N, 3] from uint8[N, 3] RGB or integer indices [N] into GOAL_COLORS."""
    goal_colors = jnp.asarray(goal_colors)
    if goal_colors.ndim == 1:
        if not jnp.issubdtype(goal_colors.dtype, jnp.integer):
            raise ValueError(
                "goal_colors of shape [N] must be integer indices into GOAL_COLORS, "
                f"got dtype {goal_colors.dtype}"
            )
        rgb = jnp.asarray(GOAL_COLORS)[jnp.clip(goal_colors, 0, len(GOAL_COLORS) - 1)]
    elif goal_colors.ndim == 2 and goal_colors.shape[-1] == 3:
        rgb = goal_colors
    else:
        raise ValueError(
            "goal_colors must be uint8[N, 3] RGB or int[N] indices into GOAL_COLORS, "
            f"got shape {goal_colors.shape}"
        )
    if rgb.shape[0] != count:
        raise ValueError(
            f"goal_colors has {rgb.shape[0]} entries but goal_positions has {count}; pass one per goal"
        )
    return rgb.astype(jnp.float32)


def _interleave_rgb(channels) -> jax.Array:
    """uint8[h, w, 3] from three float [h, w] channels (rounded, clipped to 0..255).

    Packs each pixel into one uint32 (red in the lowest byte) and bitcasts it to four bytes:
    XLA's CPU backend interleaves a trailing axis of 3 several times slower than this. Byte
    order is little-endian on every platform jax runs on (x86, ARM, GPUs); a test checks it.
    """
    red, green, blue = (jnp.clip(value + 0.5, 0.0, 255.0).astype(jnp.uint32) for value in channels)
    packed = red | (green << 8) | (blue << 16)
    return jax.lax.bitcast_convert_type(packed, jnp.uint8)[..., :3]


def render_rgbd(
    occupancy,
    pose: Pose,
    goal_positions,
    goal_colors,
    goal_mask,
    core_config: CoreConfig,
) -> tuple[jax.Array, jax.Array]:
    """Column-rendered egocentric image: (rgb uint8[h, w, 3], depth float32[h, w]).

    occupancy bool[H, W]; goal_positions float32[N, 2] (x, y metres); goal_colors uint8[N, 3]
    RGB or int[N] indices into GOAL_COLORS; goal_mask bool[N] (False goals are not drawn).

    Per column one ray finds the wall (out to ``render_distance``; walls beyond it are fog).
    Per pixel row the pinhole ray rises ``row_vertical_tangents`` metres per metre of z-depth
    from ``camera_height``: it sees the wall (height 0..wall_height) where it meets the wall's
    z-depth within that band, else the floor (below the horizon) or the ceiling at wall_height
    (above). Goal cylinders (goal_radius, goal_height) are drawn where the column's ray meets
    the circle before the wall and the pixel's ray meets the cylinder's side or top.
    Depth is the z-depth of what the pixel sees, clipped to [min_depth, max_depth] (as
    Habitat's depth sensor clips: nearer surfaces read min_depth, farther ones max_depth).
    """
    sensor = core_config.sensor
    world = core_config.world
    occupancy = jnp.asarray(occupancy)
    _check_grid(occupancy)
    goal_positions = jnp.asarray(goal_positions, dtype=jnp.float32)
    if goal_positions.ndim != 2 or goal_positions.shape[-1] != 2:
        raise ValueError(
            f"goal_positions must be float32[N, 2] (x, y metres), got shape {goal_positions.shape}"
        )
    goal_count = goal_positions.shape[0]
    goal_rgb = _goal_rgb(goal_colors, goal_count)
    goal_mask = jnp.asarray(goal_mask, dtype=bool)
    if goal_mask.shape != (goal_count,):
        raise ValueError(f"goal_mask must be bool[{goal_count}] (one per goal), got shape {goal_mask.shape}")

    camera_height = sensor.camera_height
    render_distance = sensor.render_distance
    offsets = column_angle_offsets(sensor)
    cos_offsets = jnp.asarray(np.cos(offsets))[None, :]  # [1, w]: z-depth = Euclidean * cos(offset)
    vertical = jnp.asarray(row_vertical_tangents(sensor))[:, None]  # [h, 1]
    angles = heading_radians(pose.camera_heading.astype(jnp.float32), world) + jnp.asarray(offsets)
    direction_x, direction_y = jnp.cos(angles), jnp.sin(angles)  # [w]
    position_x, position_y = pose.position[0], pose.position[1]
    # Per-pixel work is written channel by channel on [h, w] arrays: trailing axes of 2 or 3
    # vectorise badly in XLA on CPU (several times slower).

    # Walls (one ray per column). A column with no wall in range shows a fog "wall" there.
    wall_distance, hit_x_face = _cast(occupancy, pose.position, angles, world.cell_size, render_distance)
    wall_found = (wall_distance < render_distance)[None, :]
    wall_z = wall_distance[None, :] * cos_offsets  # [1, w]
    height_at_wall = camera_height + vertical * wall_z  # [h, w]
    sees_wall = (height_at_wall >= 0.0) & (height_at_wall <= sensor.wall_height)
    below = vertical < 0.0  # [h, 1]
    plane_z = jnp.where(
        below,
        camera_height / jnp.maximum(-vertical, _DISTANCE_EPSILON),
        (sensor.wall_height - camera_height) / jnp.maximum(vertical, _DISTANCE_EPSILON),
    )  # [h, 1]: z-depth where the row's ray meets the floor (below) or the ceiling (above)
    surface_z = jnp.where(sees_wall, wall_z, plane_z)  # [h, w]
    surface_distance = surface_z / cos_offsets  # horizontal Euclidean distance

    # Surface colours.
    fog_share = FOG_STRENGTH * jnp.minimum(surface_distance / render_distance, 1.0)
    wall_shade = jnp.where(hit_x_face, 1.0, Y_FACE_SHADE)[None, :]
    floor_x = position_x + surface_distance * direction_x[None, :]
    floor_y = position_y + surface_distance * direction_y[None, :]
    tile_sum = jnp.floor(floor_x / FLOOR_TILE_SIZE) + jnp.floor(floor_y / FLOOR_TILE_SIZE)
    odd_tile = tile_sum - 2.0 * jnp.floor(0.5 * tile_sum) > 0.5
    surface_channels = []
    for channel in range(3):
        floor_value = jnp.where(odd_tile, FLOOR_TILE_COLOR[channel], FLOOR_COLOR[channel])
        plane_value = jnp.where(below, floor_value, CEILING_COLOR[channel])
        wall_value = jnp.where(wall_found, WALL_COLOR[channel] * wall_shade, FOG_COLOR[channel])
        value = jnp.where(sees_wall, wall_value, plane_value)
        surface_channels.append(value + (FOG_COLOR[channel] - value) * fog_share)

    # Goal cylinders: |o + s u - g| = r along each column's horizontal direction; the nearest
    # goal surface in front of the walls, floor and ceiling wins each pixel.
    best_z = surface_z
    pixel_channels = surface_channels
    for goal in range(goal_count):
        relative_x = goal_positions[goal, 0] - position_x
        relative_y = goal_positions[goal, 1] - position_y
        along = relative_x * direction_x + relative_y * direction_y  # [w]
        offset_squared = relative_x * relative_x + relative_y * relative_y - sensor.goal_radius**2
        discriminant = along * along - offset_squared
        root = jnp.sqrt(jnp.maximum(discriminant, 0.0))
        entry = jnp.maximum(along - root, 0.0)  # 0 when the camera is inside the cylinder
        meets = (discriminant >= 0.0) & (along + root > 0.0) & goal_mask[goal]
        entry_z = entry[None, :] * cos_offsets  # [1, w]
        leave_z = (along + root)[None, :] * cos_offsets
        height_at_entry = camera_height + vertical * entry_z  # [h, w]
        height_at_leave = camera_height + vertical * leave_z
        on_side = (height_at_entry >= 0.0) & (height_at_entry <= sensor.goal_height)
        # The top is visible only from above: the ray enters above the top and leaves below it.
        on_top = below & (height_at_entry > sensor.goal_height) & (height_at_leave <= sensor.goal_height)
        top_z = (sensor.goal_height - camera_height) / jnp.minimum(vertical, -_DISTANCE_EPSILON)
        goal_z = jnp.where(on_side, entry_z, top_z)
        wins = meets[None, :] & (on_side | on_top) & (goal_z < best_z)
        # Lambert-like shading of the side: head-on (root = r) is the full colour; the top is
        # lit from above.
        side_light = GOAL_AMBIENT + (1.0 - GOAL_AMBIENT) * jnp.clip(root / sensor.goal_radius, 0.0, 1.0)
        light = jnp.where(on_side, side_light[None, :], 1.0)
        pixel_channels = [
            jnp.where(wins, goal_rgb[goal, channel] * light, pixel_channels[channel]) for channel in range(3)
        ]
        best_z = jnp.where(wins, goal_z, best_z)

    rgb = _interleave_rgb(pixel_channels)
    depth = jnp.clip(best_z, sensor.min_depth, sensor.max_depth).astype(jnp.float32)
    return rgb, depth


def object_visibility(occupancy, pose: Pose, object_positions, core_config: CoreConfig) -> jax.Array:
    """bool[N]: which objects (float32[N, 2] centres, x, y metres) the camera sees.

    An object is visible when its centre lies inside the horizontal field of view around the
    camera heading (edges included), within ``max_depth`` (Euclidean), and the ray from the
    camera to the centre enters no obstacle cell before reaching it. Objects themselves never
    block rays. An object at the camera's own position counts as visible. ``occupancy``: bool[H, W] or a
    ``grid.SceneOfBank``.
    """
    sensor = core_config.sensor
    world = core_config.world
    occupancy = as_grid(occupancy)
    _check_grid(occupancy)
    object_positions = jnp.asarray(object_positions, dtype=jnp.float32)
    if object_positions.ndim != 2 or object_positions.shape[-1] != 2:
        raise ValueError(
            f"object_positions must be float32[N, 2] (x, y metres), got shape {object_positions.shape}"
        )
    relative = object_positions - pose.position
    distance = jnp.sqrt(jnp.sum(relative * relative, axis=-1))
    bearing = jnp.arctan2(relative[:, 1], relative[:, 0])
    camera_angle = heading_radians(pose.camera_heading.astype(jnp.float32), world)
    off_axis = jnp.abs(wrap_angle(bearing - camera_angle))
    in_view = off_axis <= field_of_view_radians(sensor) / 2.0
    in_range = distance <= sensor.max_depth
    count_x, count_y = _crossing_counts(occupancy.shape, world.cell_size, sensor.max_depth)
    directions = jnp.stack([jnp.cos(bearing), jnp.sin(bearing)], axis=-1)
    origin_cells = jnp.asarray(pose.position, dtype=jnp.float32) / world.cell_size
    t_hit, _ = _first_hits(
        occupancy, origin_cells, directions, count_x, count_y, sensor.max_depth / world.cell_size
    )
    unoccluded = t_hit * world.cell_size >= distance
    at_camera = distance <= _DISTANCE_EPSILON
    return (in_view & in_range & unoccluded) | (at_camera & unoccluded)
