"""Procedural houses made in JAX: thousands of floors in one jitted call (``ProcgenConfig``).

One house (``ProcgenConfig``, all knobs ours), on a static H x W grid:

1. Footprint: a rectangle covering a random share (>= ``footprint_min_fraction``) of the grid
   inside an outer wall; with ``notch_probability`` the first split's second half is shortened
   along its wall, which makes the house L-shaped.
2. Rooms: a binary space partition of fixed depth (so shapes are static): at each level every
   room that is large enough is split, across its longer side, at a random position that
   leaves both halves at least ``min_room_size``; rooms above ``max_room_area`` always split,
   others with ``split_probability``. The first split may instead be a corridor (two walls
   ``corridor_width`` apart) with extra doors to the rooms on both sides.
3. Doors: every split wall gets a door in the part of the wall the two halves share, so by
   induction over the tree every room is reachable (the house is connected). Door positions
   are chosen once the floor is drawn, among the positions where no later wall meets the door
   on either side (a door hit by walls from both sides can be left with two impassable gaps);
   a second door may add a loop; ``open_wall_probability`` turns a split wall into a wide
   opening with short wall stubs at its ends (open plan).
4. Clutter: ``clutter_pieces_per_room`` slots per room, each maybe a piece of furniture either
   against a wall or free-standing at least ``island_wall_margin`` from the walls (so a ring of
   free floor always runs round the room), never within ``door_clearance`` of a door.

Everything is carved as rectangles: the grid starts as obstacle, rooms, corridors and doors
are cut free, furniture is put back; rectangles are rasterised with one scatter-add of their
corners into a difference array and two cumulative sums. Navigable cells come from
``jaxcam.grid`` (inflation by the agent radius, largest component), in the same call.

Families and splits: ``procgen`` (``ProcgenConfig()``; train/val/test) and ``transfer``
(``ProcgenConfig.open_plan()``: fewer, larger rooms, wide openings, more furniture, no
corridor; test only). Scene i of a split uses the seed ``SceneConfig.first_seed(family,
split) + i``; the seed ranges are disjoint, and a split's first scenes do not change when more
are asked for.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxcam.config import ProcgenConfig, SceneConfig, WorldConfig
from jaxcam.grid import navigable_cells
from jaxcam.scenes.bank import SceneBank
from jaxcam.scenes.families import PROCGEN_FAMILIES, TEST_ONLY_FAMILIES


class _Cells(NamedTuple):
    """The generator's lengths in whole cells (fixed at trace time)."""

    outer_wall: int
    wall: int
    min_room: int
    max_room_area: int  # cells^2
    corridor: int
    door_min: int
    door_max: int
    door_margin: int
    stub_min: int
    stub_max: int
    island_min: int
    island_max: int
    island_margin: int
    piece_depth_min: int
    piece_depth_max: int
    piece_length_min: int
    piece_length_max: int
    door_clearance: int


def _to_cells(config: ProcgenConfig, cell_size: float) -> _Cells:
    def size(metres):  # a length that must exist: at least one cell
        return max(1, round(metres / cell_size))

    def gap(metres):  # a margin may round to zero
        return max(0, round(metres / cell_size))

    return _Cells(
        outer_wall=size(config.outer_wall_thickness),
        wall=size(config.wall_thickness),
        min_room=size(config.min_room_size),
        max_room_area=max(1, round(config.max_room_area / cell_size**2)),
        corridor=size(config.corridor_width),
        door_min=size(config.door_width_min),
        door_max=size(config.door_width_max),
        door_margin=gap(config.door_end_margin),
        stub_min=size(config.open_wall_stub_min),
        stub_max=size(config.open_wall_stub_max),
        island_min=size(config.island_size_min),
        island_max=size(config.island_size_max),
        island_margin=size(config.island_wall_margin),
        piece_depth_min=size(config.wall_piece_depth_min),
        piece_depth_max=size(config.wall_piece_depth_max),
        piece_length_min=size(config.wall_piece_length_min),
        piece_length_max=size(config.wall_piece_length_max),
        door_clearance=gap(config.door_clearance),
    )


@struct.dataclass
class HouseLayout:
    """What the generator built, per house [S]: exact counts, unlike the grid proxies of
    ``jaxcam.scenes.layout_statistics``."""

    room_count: jax.Array  # int32[S]
    door_count: jax.Array  # int32[S]: door openings, open walls included
    has_corridor: jax.Array  # bool[S]
    mean_room_area: jax.Array  # float32[S], m^2 (before furniture)
    mean_door_width: jax.Array  # float32[S], m
    clutter_share: jax.Array  # float32[S]: share of room floor covered by furniture
    clean_door_share: jax.Array  # float32[S]: doors at a position no other wall meets (ideally 1)


def _uniform_int(u, low, high):
    """An integer in [low, high] from a uniform draw u in [0, 1) (low when high < low)."""
    span = jnp.maximum(high - low + 1, 1)
    return low + jnp.minimum(jnp.floor(u * span).astype(jnp.int32), span - 1)


def _rect(split_rows, across_low, across_high, along_low, along_high):
    """(top, bottom, left, right) of a rectangle given across/along a split wall."""
    return jnp.stack(
        [
            jnp.where(split_rows, across_low, along_low),
            jnp.where(split_rows, across_high, along_high),
            jnp.where(split_rows, along_low, across_low),
            jnp.where(split_rows, along_high, across_high),
        ],
        axis=-1,
    )


def _split_level(rooms, valid, level, u, config: ProcgenConfig, cells: _Cells):
    """Split every room of one tree level (the body of a ``lax.scan`` over levels).

    rooms int32[N, 4] (top, bottom, left, right) and valid bool[N], N = 2**split_depth fixed:
    at level l only the first 2**l entries can be valid. u float32[N, draws] uniforms.
    Returns ((children, valid): first children stay in place, second children move up by
    2**l), and (door slots: dict of [N, slots] arrays for ``_place_doors``, corridors [N, 4],
    corridor activity [N]). The corridor and the notch only happen at level 0.
    """
    first_level = level == 0
    top, bottom, left, right = (rooms[:, index] for index in range(4))
    height, width = bottom - top, right - left
    can_rows = height >= 2 * cells.min_room + cells.wall
    can_cols = width >= 2 * cells.min_room + cells.wall
    large = height * width > cells.max_room_area
    split = valid & (can_rows | can_cols) & (large | (u[:, 0] < config.split_probability))
    # Split across the longer side; near-square rooms (ratio below 5:4) pick at random.
    prefer_rows = jnp.where(height * 4 > width * 5, True, (width * 4 <= height * 5) & (u[:, 1] < 0.5))
    split_rows = jnp.where(can_rows & can_cols, prefer_rows, can_rows)
    start = jnp.where(split_rows, top, left)
    length = jnp.where(split_rows, height, width)
    span_low = jnp.where(split_rows, left, top)
    span_high = jnp.where(split_rows, right, bottom)

    corridor_fits = length >= 2 * cells.min_room + 2 * cells.wall + cells.corridor
    corridor = first_level & corridor_fits & (u[:, 2] < config.corridor_probability)
    band = jnp.where(corridor, 2 * cells.wall + cells.corridor, cells.wall)
    position = start + cells.min_room + _uniform_int(u[:, 3], 0, length - 2 * cells.min_room - band)

    # The second child's extent along the wall; a notch shortens it (L-shaped house).
    span = span_high - span_low
    notch = first_level & (span >= 2 * cells.min_room) & (u[:, 4] < config.notch_probability)
    longest_cut = jnp.maximum(jnp.floor(span * config.notch_max_fraction).astype(jnp.int32), cells.min_room)
    cut = _uniform_int(u[:, 5], cells.min_room, jnp.minimum(longest_cut, span - cells.min_room))
    from_low = u[:, 6] < 0.5
    second_low = jnp.where(notch & from_low, span_low + cut, span_low)
    second_high = jnp.where(notch & ~from_low, span_high - cut, span_high)

    first_child = jnp.where(split[:, None], _rect(split_rows, start, position, span_low, span_high), rooms)
    second_child = jnp.where(
        split[:, None], _rect(split_rows, position + band, start + length, second_low, second_high), 0
    )
    count = jnp.left_shift(1, level)
    in_first_half = (jnp.arange(rooms.shape[0]) < count)[:, None]
    children = jnp.where(in_first_half, first_child, jnp.roll(second_child, count, axis=0))
    children_valid = jnp.where(in_first_half[:, 0], valid, jnp.roll(split, count))

    # Door slots of this split's wall(s): a segment of the wall to put a door in, the wall's
    # band (across), a width and whether the slot is used. Positions are chosen later, once
    # the floor is known (``_place_doors``).
    wall_a = (position, position + cells.wall)
    wall_b = (position + cells.wall + cells.corridor, position + band)
    # Slot 0: the split wall's door (corridor: the first wall, into the corridor).
    low0 = jnp.where(corridor, span_low, second_low)
    high0 = jnp.where(corridor, span_high, second_high)
    # A second door (no corridor): the shared wall is halved and each door takes one half.
    middle = (second_low + second_high) // 2
    halves_fit = (
        jnp.minimum(middle - second_low, second_high - middle) >= cells.door_max + 2 * cells.door_margin
    )
    second = ~corridor & halves_fit & (u[:, 9] < config.second_door_probability)
    # Open plan: most of the wall goes, short stubs stay at both ends (never with a second door).
    stub = _uniform_int(u[:, 8], cells.stub_min, cells.stub_max)
    open_width = high0 - low0 - 2 * stub
    is_open = (u[:, 7] < config.open_wall_probability) & ~corridor & ~second & (open_width >= cells.door_min)

    segment_low = [low0, jnp.where(corridor, second_low, middle)]
    segment_high = [jnp.where(second, middle, high0), second_high]
    across_low = [wall_a[0], jnp.where(corridor, wall_b[0], wall_a[0])]
    across_high = [wall_a[1], jnp.where(corridor, wall_b[1], wall_a[1])]
    used = [split, split & (corridor | second)]
    # Corridor extras: one slot in each of ``extra`` equal segments of both corridor walls.
    extra = config.corridor_doors_per_side
    draws = u[:, 10:].reshape(u.shape[0], -1, 4)
    for side, (side_low, side_high, across) in enumerate(
        ((span_low, span_high, wall_a), (second_low, second_high, wall_b))
    ):
        for slot in range(extra):
            segment_low.append(side_low + (side_high - side_low) * slot // extra)
            segment_high.append(side_low + (side_high - side_low) * (slot + 1) // extra)
            across_low.append(across[0])
            across_high.append(across[1])
            wanted = draws[:, 2 + side * extra + slot, 3] < config.corridor_door_probability
            used.append(split & corridor & wanted)
    segment_low, segment_high = jnp.stack(segment_low, axis=1), jnp.stack(segment_high, axis=1)
    widths = _uniform_int(draws[..., 0], cells.door_min, cells.door_max)
    widths = widths.at[:, 0].set(jnp.where(is_open, open_width, widths[:, 0]))
    # Where no clean position exists (or for open walls) the door goes here.
    room = segment_high - segment_low - 2 * cells.door_margin - widths
    fallback = segment_low + cells.door_margin + _uniform_int(draws[..., 1], 0, room)
    fallback = fallback.at[:, 0].set(jnp.where(is_open, low0 + stub, fallback[:, 0]))
    fixed = jnp.zeros(widths.shape, bool).at[:, 0].set(is_open)
    slots = dict(
        split_rows=jnp.broadcast_to(split_rows[:, None], widths.shape),
        across_low=jnp.stack(across_low, axis=1),
        across_high=jnp.stack(across_high, axis=1),
        segment_low=segment_low,
        segment_high=segment_high,
        width=widths,
        fallback=fallback,
        fixed=fixed,
        used=jnp.stack(used, axis=1) & ((room >= 0) | fixed),
        choice=draws[..., 2],
    )
    corridors = _rect(split_rows, wall_a[1], wall_b[0], span_low, span_high)
    return (children, children_valid), (slots, corridors, split & corridor)


def _level_draws(config: ProcgenConfig) -> int:
    """Uniform draws per room and level used by ``_split_level``: 10 + 4 per door slot."""
    return 10 + 4 * (2 + 2 * config.corridor_doors_per_side)


def _place_doors(slots: dict, floor, cells: _Cells):
    """Door rectangles [D, 4] for flattened door slots, given the floor bool[H, W] (rooms and
    corridors, before doors).

    A position is clean when the floor runs along the whole door on both sides of the wall:
    no later wall meets the wall inside the door, so the opening keeps its full width and
    connects a room on each side. A door takes a uniformly chosen clean position of its
    segment, or its fallback position when there is none (or when it is an open wall).
    """
    height, width = floor.shape
    # Prefix sums of floor along rows and along columns, for O(1) "all floor" tests.
    along_rows = jnp.pad(jnp.cumsum(floor, axis=1, dtype=jnp.int32), ((0, 0), (1, 0)))
    along_cols = jnp.pad(jnp.cumsum(floor, axis=0, dtype=jnp.int32), ((1, 0), (0, 0)))
    door_width = slots["width"][:, None]
    starts = slots["segment_low"][:, None] + cells.door_margin + jnp.arange(max(height, width))[None, :]
    ends = starts + door_width
    in_segment = ends + cells.door_margin <= slots["segment_high"][:, None]
    split_rows = slots["split_rows"][:, None]

    def floor_run(line):
        """Floor cells over [start, end) along the line next to the wall, per candidate."""
        line = jnp.broadcast_to(line[:, None], starts.shape)
        first = jnp.clip(starts, 0, max(height, width))
        last = jnp.clip(ends, 0, max(height, width))
        by_rows = (
            along_rows[jnp.clip(line, 0, height - 1), jnp.clip(last, 0, width)]
            - along_rows[jnp.clip(line, 0, height - 1), jnp.clip(first, 0, width)]
        )
        by_cols = (
            along_cols[jnp.clip(last, 0, height), jnp.clip(line, 0, width - 1)]
            - along_cols[jnp.clip(first, 0, height), jnp.clip(line, 0, width - 1)]
        )
        return jnp.where(split_rows, by_rows, by_cols)

    clean = (
        in_segment
        & (floor_run(slots["across_low"] - 1) == door_width)
        & (floor_run(slots["across_high"]) == door_width)
    )
    clean_count = jnp.sum(clean, axis=1)
    pick = jnp.floor(slots["choice"] * clean_count).astype(jnp.int32)
    chosen = jnp.argmax(jnp.cumsum(clean, axis=1) > pick[:, None], axis=1)
    clean_start = jnp.take_along_axis(starts, chosen[:, None], axis=1)[:, 0]
    start = jnp.where((clean_count > 0) & ~slots["fixed"], clean_start, slots["fallback"])
    doors = _rect(
        slots["split_rows"], slots["across_low"], slots["across_high"], start, start + slots["width"]
    )
    return doors, slots["used"], (clean_count > 0) | slots["fixed"]


def _furniture(key, rooms, valid, doors, door_active, config: ProcgenConfig, cells: _Cells):
    """Furniture rectangles [rooms * slots, 4] and their activity."""
    slots = config.clutter_pieces_per_room
    # A 2-D draw reshaped: XLA on CPU compiles 3-D threefry draws several times slower.
    u = jax.random.uniform(key, (rooms.shape[0] * slots, 10)).reshape(rooms.shape[0], slots, 10)
    top, bottom, left, right = (rooms[:, None, index] for index in range(4))
    wanted = valid[:, None] & (u[..., 0] < config.clutter_probability)
    is_island = u[..., 1] < config.island_share

    # Free-standing pieces keep island_margin to every wall.
    island_rows = _uniform_int(u[..., 2], cells.island_min, cells.island_max)
    island_cols = _uniform_int(u[..., 3], cells.island_min, cells.island_max)
    row_low, row_high = top + cells.island_margin, bottom - cells.island_margin - island_rows
    col_low, col_high = left + cells.island_margin, right - cells.island_margin - island_cols
    island_top = row_low + _uniform_int(u[..., 4], 0, row_high - row_low)
    island_left = col_low + _uniform_int(u[..., 5], 0, col_high - col_low)
    island = jnp.stack(
        [island_top, island_top + island_rows, island_left, island_left + island_cols], axis=-1
    )
    island_fits = (row_high >= row_low) & (col_high >= col_low)

    # Pieces against a wall: side 0 top, 1 bottom, 2 left, 3 right.
    side = jnp.minimum(jnp.floor(u[..., 6] * 4).astype(jnp.int32), 3)
    depth = _uniform_int(u[..., 7], cells.piece_depth_min, cells.piece_depth_max)
    along_wall_rows = side < 2
    along_low = jnp.where(along_wall_rows, left, top)
    along_high = jnp.where(along_wall_rows, right, bottom)
    length = jnp.minimum(
        _uniform_int(u[..., 8], cells.piece_length_min, cells.piece_length_max), along_high - along_low
    )
    along_start = along_low + _uniform_int(u[..., 9], 0, along_high - along_low - length)
    across_low = jnp.select([side == 0, side == 1, side == 2], [top, bottom - depth, left], right - depth)
    piece = _rect(along_wall_rows, across_low, across_low + depth, along_start, along_start + length)
    piece_fits = length >= cells.piece_length_min

    rectangles = jnp.where(is_island[..., None], island, piece).reshape(-1, 4)
    fits = jnp.where(is_island, island_fits, piece_fits).reshape(-1)
    # Keep every door and the floor in front of it clear.
    clearance = cells.door_clearance
    zones = doors + jnp.array([-clearance, clearance, -clearance, clearance])
    overlaps = (
        (rectangles[:, None, 0] < zones[None, :, 1])
        & (zones[None, :, 0] < rectangles[:, None, 1])
        & (rectangles[:, None, 2] < zones[None, :, 3])
        & (zones[None, :, 2] < rectangles[:, None, 3])
        & door_active[None, :]
    )
    active = wanted.reshape(-1) & fits & ~jnp.any(overlaps, axis=1)
    return rectangles, active


def _coverage(rectangles, channel, active, height: int, width: int, channels: int):
    """bool[H, W, channels]: cells covered by an active rectangle of each channel.

    rectangles int32[N, 4] (top, bottom, left, right), half-open, empty when bottom <= top.
    One scatter-add of the corners into a difference array, then two cumulative sums.
    """
    rectangles = jnp.where(active[:, None], rectangles, 0)
    top = jnp.clip(rectangles[:, 0], 0, height)
    left = jnp.clip(rectangles[:, 2], 0, width)
    bottom = jnp.clip(jnp.maximum(rectangles[:, 1], rectangles[:, 0]), 0, height)
    right = jnp.clip(jnp.maximum(rectangles[:, 3], rectangles[:, 2]), 0, width)
    one = jnp.ones_like(top)
    rows = jnp.concatenate([top, top, bottom, bottom])
    cols = jnp.concatenate([left, right, left, right])
    layers = jnp.tile(channel, 4)
    signs = jnp.concatenate([one, -one, -one, one])
    difference = jnp.zeros((height + 1, width + 1, channels), jnp.int32).at[rows, cols, layers].add(signs)
    counts = jnp.cumsum(jnp.cumsum(difference, axis=0), axis=1)
    return counts[:height, :width] > 0


def _house(key, height: int, width: int, config: ProcgenConfig, cell_size: float):
    """One house: (occupancy bool[H, W], layout fields as scalars)."""
    cells = _to_cells(config, cell_size)
    key_footprint, key_levels, key_furniture = jax.random.split(key, 3)
    u = jax.random.uniform(key_footprint, (4,))
    usable_rows = height - 2 * cells.outer_wall
    usable_cols = width - 2 * cells.outer_wall
    min_rows = min(usable_rows, max(math.ceil(config.footprint_min_fraction * usable_rows), cells.min_room))
    min_cols = min(usable_cols, max(math.ceil(config.footprint_min_fraction * usable_cols), cells.min_room))
    rows = _uniform_int(u[0], min_rows, usable_rows)
    cols = _uniform_int(u[1], min_cols, usable_cols)
    top = cells.outer_wall + _uniform_int(u[2], 0, usable_rows - rows)
    left = cells.outer_wall + _uniform_int(u[3], 0, usable_cols - cols)

    # The tree as a fixed array of 2**depth rooms, split level by level in a scan.
    capacity = 2**config.split_depth
    rooms = jnp.zeros((capacity, 4), jnp.int32).at[0].set(jnp.stack([top, top + rows, left, left + cols]))
    valid = jnp.zeros((capacity,), bool).at[0].set(True)
    draws = jax.random.uniform(key_levels, (config.split_depth * capacity, _level_draws(config)))
    draws = draws.reshape(config.split_depth, capacity, -1)

    def level_step(carry, inputs):
        level, level_draws = inputs
        return _split_level(*carry, level, level_draws, config, cells)

    levels = jnp.arange(config.split_depth, dtype=jnp.int32)
    (rooms, valid), (slots, corridors, corridor_active) = jax.lax.scan(
        level_step, (rooms, valid), (levels, draws)
    )
    # Keep only slots that can be used: level l has 2**l rooms, and only the first split (level
    # 0, room 0) can be a corridor with its extra doors; the rest are always empty. This cuts
    # the door slots from depth * 2**depth * slots (512 by default) to 36.
    def usable(value):
        parts = [value[0, :1].reshape(-1)]
        parts += [value[level, : 2**level, :2].reshape(-1) for level in range(1, config.split_depth)]
        return jnp.concatenate(parts)

    slots = {name: usable(value) for name, value in slots.items()}
    corridors, corridor_active = corridors[0, :1], corridor_active[0, :1]

    floor_rectangles = jnp.concatenate([rooms, corridors])
    floor_channel = jnp.concatenate(
        [jnp.zeros(rooms.shape[0], jnp.int32), jnp.ones(corridors.shape[0], jnp.int32)]
    )
    floor = _coverage(
        floor_rectangles, floor_channel, jnp.concatenate([valid, corridor_active]), height, width, 2
    )
    room_floor = floor[..., 0]
    doors, door_active, door_clean = _place_doors(slots, floor[..., 0] | floor[..., 1], cells)
    door_widths = slots["width"]

    furniture, furniture_active = _furniture(key_furniture, rooms, valid, doors, door_active, config, cells)
    # Channels: 0 doors, 1 furniture.
    rectangles = jnp.concatenate([doors, furniture])
    channel = jnp.concatenate([jnp.zeros(doors.shape[0], jnp.int32), jnp.ones(furniture.shape[0], jnp.int32)])
    covered = _coverage(
        rectangles, channel, jnp.concatenate([door_active, furniture_active]), height, width, 2
    )
    clutter = covered[..., 1]
    occupancy = ~(room_floor | floor[..., 1] | covered[..., 0]) | clutter

    room_count = jnp.sum(valid).astype(jnp.int32)
    door_count = jnp.sum(door_active).astype(jnp.int32)
    room_cells = jnp.sum(room_floor)
    layout = dict(
        room_count=room_count,
        door_count=door_count,
        has_corridor=jnp.any(corridor_active),
        mean_room_area=(room_cells * cell_size**2 / jnp.maximum(room_count, 1)).astype(jnp.float32),
        mean_door_width=(
            jnp.sum(jnp.where(door_active, door_widths, 0)) * cell_size / jnp.maximum(door_count, 1)
        ).astype(jnp.float32),
        clutter_share=(jnp.sum(clutter & room_floor) / jnp.maximum(room_cells, 1)).astype(jnp.float32),
        clean_door_share=(jnp.sum(door_active & door_clean) / jnp.maximum(door_count, 1)).astype(jnp.float32),
    )
    return occupancy, layout


def _check_shape(height: int, width: int, config: ProcgenConfig, cell_size: float) -> None:
    cells = _to_cells(config, cell_size)
    smallest = 2 * cells.outer_wall + cells.min_room
    if height < smallest or width < smallest:
        raise ValueError(
            f"a {height} x {width} grid cannot hold a house with {config.outer_wall_thickness} m outer "
            f"walls and {config.min_room_size} m rooms at {cell_size} m cells; use at least "
            f"{smallest} x {smallest} cells"
        )


def _generate_impl(
    keys, height: int, width: int, config: ProcgenConfig, cell_size: float, agent_radius: float
):
    def one(key):
        occupancy, layout = _house(key, height, width, config, cell_size)
        return occupancy, navigable_cells(occupancy, agent_radius, cell_size), layout

    occupancy, navigable, layout = jax.vmap(one)(keys)
    return occupancy, navigable, HouseLayout(**layout)


_generate = jax.jit(
    _generate_impl, static_argnames=("height", "width", "config", "cell_size", "agent_radius")
)


def generate_houses(keys, height: int, width: int, config: ProcgenConfig, world: WorldConfig):
    """Houses from per-house PRNG keys [S], in one jitted call.

    Returns (occupancy bool[S, H, W], navigable bool[S, H, W], HouseLayout). height, width,
    config and the world's cell size and agent radius are static (they fix the compiled code).
    """
    config.validate()
    height, width = int(height), int(width)
    _check_shape(height, width, config, world.cell_size)
    return _generate(keys, height, width, config, float(world.cell_size), float(world.agent_radius))


def _to_bank(occupancy, navigable, cell_size: float, names=()) -> SceneBank:
    count, height, width = occupancy.shape
    extent = jnp.broadcast_to(jnp.array([height, width], jnp.int32), (count, 2))
    return SceneBank(
        occupancy=occupancy, navigable=navigable, extent=extent, cell_size=cell_size, names=names
    )


def procgen(
    key,
    num_scenes: int,
    height: int | None = None,
    width: int | None = None,
    config: ProcgenConfig = ProcgenConfig(),
    *,
    world: WorldConfig,
    return_layout: bool = False,
):
    """``num_scenes`` houses from one key as a ``SceneBank`` (and the ``HouseLayout`` if asked),
    at the world's cell size and agent radius.

    height/width default to the procgen family's (``SceneConfig.procgen_shapes``, 128 cells).
    """
    default_height, default_width = SceneConfig().procgen_shape("procgen")
    height = default_height if height is None else height
    width = default_width if width is None else width
    if int(num_scenes) < 1:
        raise ValueError(f"num_scenes must be >= 1, got {num_scenes}")
    keys = jax.random.split(key, int(num_scenes))
    occupancy, navigable, layout = generate_houses(keys, height, width, config, world)
    bank = _to_bank(occupancy, navigable, float(world.cell_size))
    return (bank, layout) if return_layout else bank


def split_seeds(
    family: str, split: str, num_scenes: int, scene_config: SceneConfig = SceneConfig()
) -> np.ndarray:
    """uint32[S]: the seeds of the first ``num_scenes`` scenes of a family's split."""
    if family not in PROCGEN_FAMILIES:
        raise ValueError(f"unknown procedural family {family!r}; use one of {', '.join(PROCGEN_FAMILIES)}")
    if family in TEST_ONLY_FAMILIES and split != "test":
        raise ValueError(f"the {family} family is test only (no {split!r} split); use split='test'")
    first = scene_config.first_seed(family, split)
    firsts = sorted(seed for _, seed in scene_config.procgen_first_seeds)
    following = [seed for seed in firsts if seed > first]
    limit = (following[0] if following else 2**32) - first
    if not 1 <= int(num_scenes) <= limit:
        raise ValueError(
            f"num_scenes must be in [1, {limit}] for {family}/{split}, got {num_scenes}; more would "
            "overlap the next split's seeds"
        )
    return np.arange(first, first + int(num_scenes), dtype=np.uint32)


@jax.jit
def _keys_from_seeds(seeds):
    return jax.vmap(jax.random.PRNGKey)(seeds)


def procgen_split(
    split: str,
    num_scenes: int,
    height: int | None = None,
    width: int | None = None,
    *,
    family: str = "procgen",
    config: ProcgenConfig | None = None,
    world: WorldConfig,
    return_layout: bool = False,
):
    """The first ``num_scenes`` houses of a family's split as a ``SceneBank``, at the world's
    cell size and agent radius.

    family: ``procgen`` (train/val/test) or ``transfer`` (test only); config defaults to the
    family's (``PROCGEN_FAMILIES``). Scenes are named ``<family>/<split>/<seed>``.
    """
    seeds = split_seeds(family, split, num_scenes)
    config = PROCGEN_FAMILIES[family] if config is None else config
    default_height, default_width = SceneConfig().procgen_shape(family)
    height = default_height if height is None else height
    width = default_width if width is None else width
    occupancy, navigable, layout = generate_houses(
        _keys_from_seeds(jnp.asarray(seeds)), height, width, config, world
    )
    names = tuple(f"{family}/{split}/{seed}" for seed in seeds.tolist())
    bank = _to_bank(occupancy, navigable, float(world.cell_size), names)
    return (bank, layout) if return_layout else bank
