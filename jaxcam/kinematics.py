"""The agent's pose and how actions move it on the occupancy grid (paper Sec. 3.4 and 4.1; ``WorldConfig``).

The agent is a disc of radius ``agent_radius`` at a continuous position ``(x, y)`` in metres.
Its body and its camera each point along one of ``heading_count`` (12) discrete headings; an
index ``k`` means the world angle ``k * heading_step_degrees`` measured from +x toward +y
(``config.heading_radians``). A navigation action moves or turns the body; a camera action keeps
or turns the camera's *world* heading. Everything here is a pure function of arrays for one
agent, so callers ``jax.vmap`` and ``jax.jit`` it; the ``WorldConfig`` is static.

Collision geometry: a position is valid when no obstacle cell's closed square lies within
``agent_radius`` (distance <= radius collides) and the point is inside the grid (cells outside
the grid are obstacles). FORWARD tests the whole swept disc (a capsule) exactly: the minimum
distance from the move's segment to every nearby obstacle square is computed in closed form,
so no wall, however thin, can be tunnelled through and no sampling tolerance is involved.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from flax import struct

from jaxcam.config import WorldConfig, heading_radians

# Navigation actions (body).
FORWARD = 0
TURN_LEFT = 1
TURN_RIGHT = 2
NUM_NAVIGATION_ACTIONS = 3
# The agent calls FOUND (``EpisodeConfig.found_rule == "agent"``, ref): the body stays where it is.
# Not one of the policies' NUM_NAVIGATION_ACTIONS: the planners emit it, networks never see it.
CALL_FOUND = 3

# Camera actions (world frame: KEEP holds the camera's world heading while the body turns).
KEEP = 0
TURN_CAMERA_LEFT = 1
TURN_CAMERA_RIGHT = 2
NUM_CAMERA_ACTIONS = 3


@struct.dataclass
class Pose:
    """Where one agent is and where it looks.

    position: float32[2], (x, y) in metres.
    body_heading: int32[], heading index in [0, heading_count).
    camera_heading: int32[], heading index in [0, heading_count), world frame.
    """

    position: jax.Array
    body_heading: jax.Array
    camera_heading: jax.Array

    @classmethod
    def create(cls, position, body_heading=0, camera_heading=None) -> Pose:
        """A pose with the canonical dtypes; the camera looks along the body unless told."""
        body = jnp.asarray(body_heading, dtype=jnp.int32)
        camera = body if camera_heading is None else jnp.asarray(camera_heading, dtype=jnp.int32)
        return cls(
            position=jnp.asarray(position, dtype=jnp.float32), body_heading=body, camera_heading=camera
        )


def position_cell(position, cell_size: float, shape) -> jax.Array:
    """int32[2] (row, col) of the cell holding ``position`` (x, y metres), clipped to the grid."""
    cell = jnp.floor(jnp.asarray(position, jnp.float32)[::-1] / cell_size).astype(jnp.int32)
    return jnp.clip(cell, 0, jnp.array(shape, jnp.int32) - 1)


def cell_centres(cells, cell_size: float) -> jax.Array:
    """float32[..., 2] (x, y) metres of the centres of (row, col) cells ``int[..., 2]``: the inverse
    of ``position_cell`` at a cell's centre."""
    cells = jnp.asarray(cells, jnp.float32)
    return jnp.stack([(cells[..., 1] + 0.5) * cell_size, (cells[..., 0] + 0.5) * cell_size], axis=-1)


def wrap_angle(angle) -> jax.Array:
    """Radians wrapped into [-pi, pi): the signed difference of two world directions is
    ``wrap_angle(a - b)``, its size ``abs(wrap_angle(a - b))`` (in [0, pi])."""
    return jnp.mod(angle + math.pi, 2.0 * math.pi) - math.pi


def relative_camera_heading(pose: Pose, world_config: WorldConfig) -> jax.Array:
    """int32[]: camera heading relative to the body, in [0, heading_count) (the motor's angle)."""
    return jnp.mod(pose.camera_heading - pose.body_heading, world_config.heading_count)


def heading_unit_vector(heading_index, world_config: WorldConfig) -> jax.Array:
    """float32[..., 2]: the unit vector (cos, sin) of a heading index."""
    angle = heading_radians(jnp.asarray(heading_index, dtype=jnp.float32), world_config)
    return jnp.stack([jnp.cos(angle), jnp.sin(angle)], axis=-1)


def _obstacle_window(occupancy: jax.Array, lower_corner: jax.Array, size: int, cell_size: float):
    """The size x size block of cells whose lowest corner cell holds ``lower_corner`` (x, y metres).

    Returns (obstacle bool[size, size], low_x float32[1, size], low_y float32[size, 1]): cells
    outside the grid are obstacles; a cell's square is [low_x, low_x + cell] x [low_y, low_y + cell].
    x and y are kept as separate arrays (not a trailing axis of 2), which XLA vectorises far better.
    """
    occupancy = jnp.asarray(occupancy, dtype=bool)
    height, width = occupancy.shape
    # Clamp before the int cast so absurd coordinates cannot overflow int32; a clamped window
    # lies wholly outside the grid, and callers reject points outside the grid separately.
    first_column = jnp.floor(jnp.clip(lower_corner[0] / cell_size, -size - 2.0, width + 2.0)).astype(
        jnp.int32
    )
    first_row = jnp.floor(jnp.clip(lower_corner[1] / cell_size, -size - 2.0, height + 2.0)).astype(jnp.int32)
    offsets = jnp.arange(size, dtype=jnp.int32)
    rows = (first_row + offsets)[:, None]
    columns = (first_column + offsets)[None, :]
    inside = (rows >= 0) & (rows < height) & (columns >= 0) & (columns < width)
    values = occupancy[jnp.clip(rows, 0, height - 1), jnp.clip(columns, 0, width - 1)]
    obstacle = jnp.where(inside, values, True)
    return obstacle, columns.astype(jnp.float32) * cell_size, rows.astype(jnp.float32) * cell_size


def _inside_grid(occupancy: jax.Array, position: jax.Array, cell_size: float) -> jax.Array:
    height, width = occupancy.shape
    x, y = position[0], position[1]
    # Written so that NaN fails the test.
    return (x >= 0) & (x < width * cell_size) & (y >= 0) & (y < height * cell_size)


def _point_box_distance_squared(x, y, low_x, low_y, cell_size: float):
    gap_x = jnp.maximum(jnp.maximum(low_x - x, x - (low_x + cell_size)), 0.0)
    gap_y = jnp.maximum(jnp.maximum(low_y - y, y - (low_y + cell_size)), 0.0)
    return gap_x * gap_x + gap_y * gap_y


def _segment_box_distance_squared(start, delta, low_x, low_y, cell_size: float):
    """Squared minimum distance between the segment start + t*delta (t in [0, 1]) and cell squares.

    The squared distance to a box is a convex piecewise quadratic in t. Its minimum over [0, 1]
    lies at an end of the segment, at a breakpoint (where x or y crosses a box face) or at the
    stationary point of a piece, which is the projection of a box corner on the line. So the
    minimum over these ten candidates is exact.
    start, delta: float32[2]; low_x, low_y: broadcastable float32 arrays of square corners.
    """
    start_x, start_y = start[0], start[1]
    delta_x, delta_y = delta[0], delta[1]
    high_x, high_y = low_x + cell_size, low_y + cell_size
    safe_x = jnp.where(delta_x != 0, delta_x, 1.0)
    safe_y = jnp.where(delta_y != 0, delta_y, 1.0)
    length_squared = jnp.maximum(delta_x * delta_x + delta_y * delta_y, 1e-30)

    def projection(corner_x, corner_y):
        return ((corner_x - start_x) * delta_x + (corner_y - start_y) * delta_y) / length_squared

    candidates = [
        jnp.zeros(()),
        jnp.ones(()),
        jnp.where(delta_x != 0, (low_x - start_x) / safe_x, 0.0),
        jnp.where(delta_x != 0, (high_x - start_x) / safe_x, 0.0),
        jnp.where(delta_y != 0, (low_y - start_y) / safe_y, 0.0),
        jnp.where(delta_y != 0, (high_y - start_y) / safe_y, 0.0),
        projection(low_x, low_y),
        projection(low_x, high_y),
        projection(high_x, low_y),
        projection(high_x, high_y),
    ]
    best = None
    for t in candidates:
        t = jnp.clip(t, 0.0, 1.0)
        distance = _point_box_distance_squared(
            start_x + t * delta_x, start_y + t * delta_y, low_x, low_y, cell_size
        )
        best = distance if best is None else jnp.minimum(best, distance)
    return best


def _window_size(span: float, cell_size: float) -> int:
    """Cells per side that cover any interval of ``span`` metres (static)."""
    return int(math.floor(span / cell_size)) + 2


def is_valid_position(occupancy: jax.Array, position: jax.Array, world_config: WorldConfig) -> jax.Array:
    """bool[]: True where the agent disc at ``position`` (float[2], x, y metres) touches no obstacle.

    occupancy: bool[H, W], True = obstacle. A cell counts when its closed square is within
    ``agent_radius`` (distance <= radius) of the point; points outside the grid are invalid.
    """
    radius = world_config.agent_radius
    size = _window_size(2.0 * radius, world_config.cell_size)
    position = jnp.asarray(position, dtype=jnp.float32)
    obstacle, low_x, low_y = _obstacle_window(occupancy, position - radius, size, world_config.cell_size)
    distance_squared = _point_box_distance_squared(
        position[0], position[1], low_x, low_y, world_config.cell_size
    )
    touching = distance_squared <= radius * radius
    return _inside_grid(occupancy, position, world_config.cell_size) & ~jnp.any(obstacle & touching)


def is_clear_segment(
    occupancy: jax.Array,
    start: jax.Array,
    end: jax.Array,
    world_config: WorldConfig,
    max_length: float | None = None,
) -> jax.Array:
    """bool[]: True where the disc swept from ``start`` to ``end`` (float[2] each) touches no obstacle.

    Exact capsule test against every obstacle square near the segment. The segment must be at
    most ``max_length`` metres long (static; default ``forward_step``): the block of cells
    examined is sized for it, and longer segments would miss cells.
    """
    radius = world_config.agent_radius
    cell_size = world_config.cell_size
    max_length = world_config.forward_step if max_length is None else max_length
    if not max_length > 0:
        raise ValueError(f"max_length must be > 0 metres, got {max_length}")
    size = _window_size(max_length + 2.0 * radius, cell_size)
    start = jnp.asarray(start, dtype=jnp.float32)
    end = jnp.asarray(end, dtype=jnp.float32)
    lower_corner = jnp.minimum(start, end) - radius
    obstacle, low_x, low_y = _obstacle_window(occupancy, lower_corner, size, cell_size)
    distance_squared = _segment_box_distance_squared(start, end - start, low_x, low_y, cell_size)
    touching = distance_squared <= radius * radius
    inside = _inside_grid(occupancy, start, cell_size) & _inside_grid(occupancy, end, cell_size)
    return inside & ~jnp.any(obstacle & touching)


NOISE_CLIP = 3.0  # actuation errors are clipped to this many standard deviations (bounds the collision window)


def actuation_errors(key: jax.Array, world_config: WorldConfig) -> jax.Array:
    """float32[2]: one step's (forward error in metres, turn error in radians), drawn from N(0, scale)
    per ``WorldConfig.forward_noise`` / ``turn_noise_degrees`` and clipped to ``NOISE_CLIP`` scales."""
    scale = jnp.array([world_config.forward_noise, math.radians(world_config.turn_noise_degrees)], jnp.float32)
    return jnp.clip(jax.random.normal(key, (2,), jnp.float32), -NOISE_CLIP, NOISE_CLIP) * scale


def step_pose(
    occupancy: jax.Array,
    pose: Pose,
    navigation_action: jax.Array,
    camera_action: jax.Array,
    world_config: WorldConfig,
    errors: jax.Array | None = None,
) -> tuple[Pose, jax.Array, jax.Array]:
    """Apply one joint action (``WorldConfig``). Returns (new pose, collided bool[], motor_moved bool[]).

    FORWARD moves ``forward_step`` along the body heading if the swept disc is clear, else the
    agent stays and ``collided`` is True (no sliding). TURN_LEFT/RIGHT turn the body one heading
    step (+/-). The camera action turns the camera's world heading (KEEP holds it), independent
    of the body. ``motor_moved`` is True iff the camera's heading relative to the body changed;
    the relative angle wraps (no joint limit). Action values outside the defined ones neither
    move nor turn anything (jit code cannot raise on traced values). ``errors`` (float32[2] from
    ``actuation_errors``, None = exact): a FORWARD then moves ``forward_step + errors[0]`` along the
    body heading turned by ``errors[1]``; headings stay on the lattice.
    """
    heading_count = world_config.heading_count
    navigation_action = jnp.asarray(navigation_action, dtype=jnp.int32)
    camera_action = jnp.asarray(camera_action, dtype=jnp.int32)

    if errors is None:
        target = pose.position + world_config.forward_step * heading_unit_vector(pose.body_heading, world_config)
        max_length = None
    else:
        angle = heading_radians(pose.body_heading.astype(jnp.float32), world_config) + errors[1]
        length = jnp.maximum(world_config.forward_step + errors[0], 0.0)
        target = pose.position + length * jnp.stack([jnp.cos(angle), jnp.sin(angle)])
        max_length = world_config.forward_step + NOISE_CLIP * world_config.forward_noise
    wants_forward = navigation_action == FORWARD
    clear = is_clear_segment(occupancy, pose.position, target, world_config, max_length)
    moved = wants_forward & clear
    collided = wants_forward & ~clear
    position = jnp.where(moved, target, pose.position).astype(jnp.float32)

    body_turn = jnp.where(
        navigation_action == TURN_LEFT, 1, jnp.where(navigation_action == TURN_RIGHT, -1, 0)
    )
    camera_turn = jnp.where(
        camera_action == TURN_CAMERA_LEFT, 1, jnp.where(camera_action == TURN_CAMERA_RIGHT, -1, 0)
    )
    body_heading = jnp.mod(pose.body_heading + body_turn, heading_count).astype(jnp.int32)
    camera_heading = jnp.mod(pose.camera_heading + camera_turn, heading_count).astype(jnp.int32)

    new_pose = Pose(position=position, body_heading=body_heading, camera_heading=camera_heading)
    motor_moved = relative_camera_heading(new_pose, world_config) != relative_camera_heading(
        pose, world_config
    )
    return new_pose, collided, motor_moved
