"""Tests for jaxcam.mapping: registration, the three mappers against NumPy references, the
area count and the egocentric crop's orientation and resize."""

from __future__ import annotations

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy import ndimage

from jaxcam import mapping
from jaxcam.config import CoreConfig, MapConfig
from jaxcam.kinematics import Pose
from jaxcam.sensors import column_angle_offsets, depth_scan

CONFIG = CoreConfig()
CELL = CONFIG.world.cell_size
SENSOR = CONFIG.sensor
LOCAL = CONFIG.map.local_map_size
CONFIGS = {name: CONFIG.replace(map=MapConfig(mapper=name)) for name in ("depth", "anticipated", "noisy")}
KEY = jax.random.key(0)


def room(size=90, seed=None) -> np.ndarray:
    """A walled square room, optionally with random blocks inside (bool, True = obstacle)."""
    occupancy = np.zeros((size, size), bool)
    occupancy[0, :] = occupancy[-1, :] = occupancy[:, 0] = occupancy[:, -1] = True
    if seed is not None:
        rng = np.random.default_rng(seed)
        for _ in range(8):
            row, col = rng.integers(2, size - 8, 2)
            height, width = rng.integers(1, 7, 2)
            occupancy[row : row + height, col : col + width] = True
    return occupancy


def free_position(occupancy, rng) -> np.ndarray:
    """A random (x, y) in metres at least two cells from any obstacle cell."""
    size = occupancy.shape[0]
    while True:
        row, col = rng.integers(2, size - 2, 2)
        if not occupancy[row - 2 : row + 3, col - 2 : col + 3].any():
            return (np.array([col, row]) + rng.uniform(0.05, 0.95, 2)) * CELL


def pose(position, camera_heading, body_heading=0) -> Pose:
    return Pose.create(jnp.asarray(position, jnp.float32), body_heading, camera_heading)


def observe(occupancy, position, heading, config=CONFIG, key=KEY, global_map=None):
    occupancy = jnp.asarray(occupancy)
    the_pose = pose(position, heading)
    depths = depth_scan(occupancy, the_pose, config)
    if global_map is None:
        global_map = jnp.zeros(occupancy.shape, jnp.uint8)
    return np.asarray(
        mapping.update_global_map(occupancy, global_map, the_pose, depths, key, config)
    ), np.asarray(depths)


def camera_frame(shape, position, heading):
    """(forward, lateral, distance) float64[H, W] of every cell centre, in cells."""
    rows, cols = np.mgrid[0 : shape[0], 0 : shape[1]]
    x = cols + 0.5 - position[0] / CELL
    y = rows + 0.5 - position[1] / CELL
    angle = heading * math.radians(CONFIG.world.heading_step_degrees)
    forward = x * math.cos(angle) + y * math.sin(angle)
    lateral = -x * math.sin(angle) + y * math.cos(angle)
    return forward, lateral, np.hypot(forward, lateral)


def reference_columns(forward, lateral) -> np.ndarray:
    """The pinhole image column each point projects into (float64)."""
    tan_half = math.tan(math.radians(SENSOR.field_of_view_degrees) / 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        column = np.floor((1 - (lateral / forward) / tan_half) * SENSOR.num_rays / 2)
    return np.clip(np.nan_to_num(column), 0, SENSOR.num_rays - 1).astype(int)


def in_view(forward, lateral, distance) -> np.ndarray:
    """Inside the local window, the wedge and the sensor reach (float64)."""
    half_fov = math.radians(SENSOR.field_of_view_degrees) / 2
    reach = SENSOR.max_depth / CELL + math.sqrt(0.5)
    return (
        (forward > 0)
        & (forward < LOCAL)
        & (np.abs(lateral) <= LOCAL / 2)
        & (np.abs(np.arctan2(lateral, forward)) <= half_fov)
        & (distance <= reach)
    )


def reference_depth_mapper(occupancy, position, heading, depths) -> np.ndarray:
    """The depth mapper's rule, cell by cell over the whole grid, in float64."""
    forward, lateral, distance = camera_frame(occupancy.shape, position, heading)
    columns = reference_columns(forward, lateral)
    depths = np.asarray(depths, np.float64)
    hit = depths[columns] / CELL
    surface = np.where(depths < SENSOR.max_depth, depths / CELL + math.sqrt(0.5), depths / CELL)
    # The surface struck by the cell's ray or either ray beside it.
    padded = np.concatenate([[-np.inf], surface, [-np.inf]])
    beside = np.maximum(np.maximum(padded[:-2], padded[1:-1]), padded[2:])
    candidate = in_view(forward, lateral, distance) & (distance >= SENSOR.min_depth / CELL)
    free = candidate & ~occupancy & (distance < hit)
    occupied = candidate & occupancy & (distance <= beside[columns])
    return np.where(occupied, 2, np.where(free, 1, 0)).astype(np.uint8)


def ray_segment_distance(occupancy, position, heading, depths) -> np.ndarray:
    """float64[H, W]: distance (cells) from each cell centre to the nearest visible ray segment
    (from min_depth to the ray's surface), the definition of the anticipated mapper."""
    forward, lateral, _ = camera_frame(occupancy.shape, position, heading)
    offsets = column_angle_offsets(SENSOR).astype(np.float64)
    depths = np.asarray(depths, np.float64)
    surface = np.where(depths < SENSOR.max_depth, depths / CELL + math.sqrt(0.5), depths / CELL)
    best = np.full(occupancy.shape, np.inf)
    for offset, end in zip(offsets, surface, strict=True):
        start = SENSOR.min_depth / CELL
        if end < start:
            continue
        along = forward * math.cos(offset) + lateral * math.sin(offset)
        across = -forward * math.sin(offset) + lateral * math.cos(offset)
        clipped = np.clip(along, start, end)
        best = np.minimum(best, np.hypot(along - clipped, across))
    return best


# ---------------------------------------------------------------- registration


observations = st.lists(
    st.tuples(
        st.lists(st.integers(-3, 12), min_size=1, max_size=12),
        st.lists(st.integers(-3, 12), min_size=1, max_size=12),
        st.lists(st.integers(0, 2), min_size=1, max_size=12),
    ).map(lambda t: tuple(np.array(v[: min(map(len, t))]) for v in t)),
    min_size=1,
    max_size=6,
)


def numpy_register(global_map, rows, cols, values):
    out = global_map.copy()
    inside = (rows >= 0) & (rows < out.shape[0]) & (cols >= 0) & (cols < out.shape[1])
    np.maximum.at(out, (rows[inside], cols[inside]), values[inside].astype(np.uint8))
    return out


@settings(max_examples=40, deadline=None)
@given(observations, st.randoms(use_true_random=False))
def test_register_is_order_independent_monotone_and_matches_numpy(sequence, random):
    start = np.zeros((10, 10), np.uint8)
    register = jax.jit(mapping.register)
    maps, expected = [], start
    current = jnp.asarray(start)
    for rows, cols, values in sequence:
        previous = np.asarray(current)
        current = register(current, rows, cols, values)
        now = np.asarray(current)
        assert (now >= previous).all()  # known stays known, occupied stays occupied
        expected = numpy_register(expected, rows, cols, values)
        maps.append(now)
    np.testing.assert_array_equal(maps[-1], expected)
    # Any other order of the observations, and of the cells inside each: the same map.
    shuffled = list(sequence)
    random.shuffle(shuffled)
    current = jnp.asarray(start)
    for rows, cols, values in shuffled:
        permutation = np.array(random.sample(range(len(rows)), len(rows)))
        current = register(current, rows[permutation], cols[permutation], values[permutation])
    np.testing.assert_array_equal(np.asarray(current), maps[-1])


def test_register_drops_cells_outside_instead_of_wrapping():
    out = mapping.register(
        jnp.zeros((4, 5), jnp.uint8),
        jnp.array([-1, 0, 4, 3]),
        jnp.array([0, -1, 0, 5]),
        jnp.array([2, 2, 2, 2]),
    )
    assert int(jnp.count_nonzero(out)) == 0


def test_register_user_errors():
    with pytest.raises(ValueError, match="share one shape"):
        mapping.register(
            jnp.zeros((4, 4), jnp.uint8), jnp.zeros(3, int), jnp.zeros(2, int), jnp.zeros(3, int)
        )
    with pytest.raises(ValueError, match="2-D"):
        mapping.register(
            jnp.zeros((2, 4, 4), jnp.uint8), jnp.zeros(3, int), jnp.zeros(3, int), jnp.zeros(3, int)
        )


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from(["depth", "anticipated", "noisy"]))
def test_map_updates_are_order_independent_and_monotone(seed, mapper):
    rng = np.random.default_rng(seed)
    occupancy = room(80, seed)
    config = CONFIGS[mapper]
    poses = [(free_position(occupancy, rng), int(rng.integers(0, 12))) for _ in range(4)]
    update = jax.jit(mapping.update_global_map, static_argnums=5)
    scans = [depth_scan(jnp.asarray(occupancy), pose(p, k), config) for p, k in poses]

    def run(order):
        current = jnp.zeros(occupancy.shape, jnp.uint8)
        for index in order:
            previous = np.asarray(current)
            position, heading = poses[index]
            current = update(
                jnp.asarray(occupancy), current, pose(position, heading), scans[index], KEY, config
            )
            now = np.asarray(current)
            assert (now >= previous).all()  # never forgets, occupied never turns free
        return np.asarray(current)

    forward_order = run([0, 1, 2, 3])
    np.testing.assert_array_equal(run([3, 1, 0, 2]), forward_order)


# ---------------------------------------------------------------- the depth mapper


def test_depth_mapper_marks_visible_floor_free_and_the_wall_occupied_and_nothing_else():
    # A room 50 cells deep ahead of the camera: the far wall is within range and window.
    occupancy = np.zeros((90, 90), bool)
    occupancy[:, 70] = True  # the wall ahead (x = 5.6 m), 50 cells from the camera
    position = np.array([20.5, 45.5]) * CELL
    global_map, depths = observe(occupancy, position, heading=0)
    forward, lateral, distance = camera_frame(occupancy.shape, position, 0)
    view = in_view(forward, lateral, distance)
    # Nothing outside the field of view, the window or the reach.
    assert not global_map[~view].any()
    # Free where the floor is visible: every cell in view, past min_depth and before the wall.
    floor = view & (distance >= SENSOR.min_depth / CELL) & ~occupancy & (forward < 49)
    assert (global_map[floor] == 1).all()
    # The wall cells inside the view are occupied; beyond the wall nothing.
    wall_in_view = view & occupancy
    assert wall_in_view.sum() > 30
    assert (global_map[wall_in_view] == 2).all()
    assert not global_map[:, 71:].any()
    # Nearer than min_depth nothing is written.
    assert not global_map[distance < SENSOR.min_depth / CELL].any()
    assert global_map.max() == 2 and ((global_map == 1) & occupancy).sum() == 0


@pytest.mark.parametrize("seed", range(6))
def test_depth_mapper_equals_cellwise_reference_for_every_heading(seed):
    # The whole grid is checked, so the box must hold every cell the rule writes.
    rng = np.random.default_rng(seed)
    occupancy = room(140, seed)
    written = 0
    for heading in range(12):
        position = free_position(occupancy, rng)
        global_map, depths = observe(occupancy, position, heading)
        expected = reference_depth_mapper(occupancy, position, heading, depths)
        mismatched = np.argwhere(global_map != expected)
        # float32 vs float64 can flip a cell lying exactly on a column or window boundary.
        assert len(mismatched) <= 2, (heading, mismatched[:5])
        written += (expected != 0).sum()
    assert written > 12 * 300


def test_pixel_column_is_the_ray_nearest_in_angle_but_for_slivers():
    forward, lateral = np.meshgrid(np.linspace(1, 60, 300), np.linspace(-30, 30, 300))
    half_fov = math.radians(SENSOR.field_of_view_degrees) / 2
    inside = np.abs(np.arctan2(lateral, forward)) <= half_fov
    offsets = column_angle_offsets(SENSOR).astype(np.float64)
    nearest = np.argmin(np.abs(np.arctan2(lateral, forward)[..., None] - offsets), axis=-1)
    ours = np.asarray(mapping.ray_columns(jnp.asarray(forward), jnp.asarray(lateral), SENSOR))
    agree = (ours == nearest)[inside].mean()
    assert agree > 0.99
    assert (np.abs(ours - nearest)[inside] <= 1).all()


def test_small_grid_is_padded_and_edges_are_dropped():
    # A grid smaller than the box, camera facing the grid edge: nothing wraps or leaks.
    occupancy = room(40)
    position = np.array([30.5, 20.5]) * CELL
    global_map, depths = observe(occupancy, position, heading=0)
    assert global_map.shape == (40, 40)
    expected = reference_depth_mapper(occupancy, position, 0, depths)
    assert (global_map != expected).sum() <= 2
    assert global_map[:, -1].max() == 2  # the wall at the grid's edge
    gained = mapping.update_global_map_with_gain(
        jnp.asarray(occupancy),
        jnp.zeros((40, 40), jnp.uint8),
        pose(position, 0),
        jnp.asarray(depths),
        KEY,
        CONFIG,
    )[1]
    assert float(gained) == pytest.approx(np.count_nonzero(global_map) * CELL**2, rel=1e-5)


def test_update_user_errors():
    occupancy = jnp.zeros((70, 70), bool)
    good = pose(np.array([2.0, 2.0]), 0)
    depths = jnp.ones(SENSOR.num_rays)
    with pytest.raises(ValueError, match="scene grid's shape"):
        mapping.update_global_map(occupancy, jnp.zeros((60, 70), jnp.uint8), good, depths, KEY, CONFIG)
    with pytest.raises(ValueError, match="one per image column"):
        mapping.update_global_map(occupancy, jnp.zeros((70, 70), jnp.uint8), good, depths[:5], KEY, CONFIG)
    with pytest.raises(ValueError, match="2-D"):
        mapping.update_global_map(
            occupancy[None], jnp.zeros((1, 70, 70), jnp.uint8), good, depths, KEY, CONFIG
        )
    with pytest.raises(ValueError, match="mapper must be one of"):
        mapping.update_global_map(
            occupancy,
            jnp.zeros((70, 70), jnp.uint8),
            good,
            depths,
            KEY,
            CONFIG.replace(map=MapConfig(mapper="x")),
        )


# ---------------------------------------------------------------- anticipated and noisy


@pytest.mark.parametrize("seed", range(5))
def test_anticipated_is_a_truthful_superset_of_depth_near_the_visible(seed):
    rng = np.random.default_rng(seed)
    occupancy = room(140, seed)
    growth = CONFIG.map.anticipation_growth_cells
    for heading in range(0, 12, 1 + seed % 3):
        position = free_position(occupancy, rng)
        depth_map, depths = observe(occupancy, position, heading, CONFIGS["depth"])
        anticipated, _ = observe(occupancy, position, heading, CONFIGS["anticipated"])
        written = anticipated != 0
        # A superset of the depth mapper, and the ground truth wherever it writes.
        assert (written >= (depth_map != 0)).all()
        np.testing.assert_array_equal(depth_map[depth_map != 0], anticipated[depth_map != 0])
        np.testing.assert_array_equal(anticipated[written], np.where(occupancy, 2, 1)[written])
        # Inside the view; within `growth` of a visible ray segment (all of those), and
        # within 2 * growth (none farther).
        forward, lateral, distance = camera_frame(occupancy.shape, position, heading)
        view = in_view(forward, lateral, distance)
        assert not written[~view].any()
        near = ray_segment_distance(occupancy, position, heading, depths)
        assert written[view & (near <= growth - 1e-6)].all()
        assert not written[near > 2 * growth].any()
        assert written.sum() > (depth_map != 0).sum()


def test_noisy_is_deterministic_per_key_and_flips_at_the_configured_rates():
    occupancy = room(160, 3)
    rng = np.random.default_rng(7)
    config = CONFIGS["noisy"]
    false_negative = false_positive = obstacles = frees = differing = 0
    for trial in range(24):
        position = free_position(occupancy, rng)
        heading = int(rng.integers(0, 12))
        key = jax.random.key(trial)
        anticipated, _ = observe(occupancy, position, heading, CONFIGS["anticipated"])
        noisy, _ = observe(occupancy, position, heading, config, key=key)
        again, _ = observe(occupancy, position, heading, config, key=key)
        np.testing.assert_array_equal(noisy, again)
        other, _ = observe(occupancy, position, heading, config, key=jax.random.key(trial + 1000))
        differing += (other != noisy).any()
        # Only flips, only where anticipated writes: 2 -> 1 (false negative), 1 -> 2.
        np.testing.assert_array_equal(noisy != 0, anticipated != 0)
        false_negative += ((anticipated == 2) & (noisy == 1)).sum()
        false_positive += ((anticipated == 1) & (noisy == 2)).sum()
        obstacles += (anticipated == 2).sum()
        frees += (anticipated == 1).sum()
    assert differing >= 20  # another key, other noise (unless the view is tiny)
    assert 0.08 < false_negative / obstacles < 0.24
    assert 0.03 < false_positive / frees < 0.08


def test_blob_noise_is_blobby_and_fixed_in_world_cells():
    rows, cols = np.mgrid[0:200, 0:200]
    negative, positive = mapping.blob_noise(jnp.asarray(rows), jnp.asarray(cols), KEY, CONFIG.map)
    negative = np.asarray(negative)
    blob = CONFIG.map.noise_blob_cells
    # Constant on squares of blob x blob cells (the square grid is shifted by the key).
    shift = next(s for s in range(blob) if (negative[:, s] == negative[:, s + 1]).mean() < 1)  # a block edge
    shift = (shift + 1) % blob
    blocks = negative[:, shift : shift + blob * ((200 - shift) // blob)]
    blocks = blocks.reshape(200, -1, blob)
    assert (blocks == blocks[..., :1]).all()
    assert 0.10 < negative.mean() < 0.20
    assert 0.02 < np.asarray(positive).mean() < 0.08
    # The same cells give the same noise wherever they are asked for.
    part, _ = mapping.blob_noise(
        jnp.asarray(rows[50:60, 70:90]), jnp.asarray(cols[50:60, 70:90]), KEY, CONFIG.map
    )
    np.testing.assert_array_equal(np.asarray(part), negative[50:60, 70:90])


# ---------------------------------------------------------------- explored area


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from(["depth", "anticipated", "noisy"]))
def test_explored_area_counts_and_the_gain_matches_it(seed, mapper):
    rng = np.random.default_rng(seed)
    occupancy = jnp.asarray(room(80, seed))
    config = CONFIGS[mapper]
    start = jnp.asarray(rng.integers(0, 3, (80, 80)) * (rng.random((80, 80)) < 0.1), jnp.uint8)
    assert float(mapping.explored_area(start, CELL)) == pytest.approx(
        np.count_nonzero(start) * CELL**2, rel=1e-6
    )
    the_pose = pose(free_position(np.asarray(occupancy), rng), int(rng.integers(0, 12)))
    depths = depth_scan(occupancy, the_pose, config)
    new, gain = jax.jit(mapping.update_global_map_with_gain, static_argnums=5)(
        occupancy, start, the_pose, depths, KEY, config
    )
    expected = mapping.explored_area(new, CELL) - mapping.explored_area(start, CELL)
    assert float(gain) == pytest.approx(float(expected), abs=1e-5)


# ---------------------------------------------------------------- egocentric crop


def shapes_in_agent_frame(ahead, left) -> np.ndarray:
    """Analytic shapes in the agent's frame (cells): an occupied disc ahead-left, a free
    half-plane far ahead, a free strip to the right; 0 elsewhere."""
    disc = (ahead - 25) ** 2 + (left - 12) ** 2 <= 9**2
    half_plane = ahead > 40
    strip = (left < -20) & (left > -35) & (ahead > -30)
    return np.where(disc, 2, np.where(half_plane | strip, 1, 0)).astype(np.uint8)


def rasterise_world(shape, position, heading):
    """The shapes drawn in the world, turned with the agent's heading, at cell centres."""
    rows, cols = np.mgrid[0 : shape[0], 0 : shape[1]]
    x = cols + 0.5 - position[0] / CELL
    y = rows + 0.5 - position[1] / CELL
    angle = heading * math.radians(CONFIG.world.heading_step_degrees)
    ahead = x * math.cos(angle) + y * math.sin(angle)
    left = -x * math.sin(angle) + y * math.cos(angle)
    return shapes_in_agent_frame(ahead, left)


def expected_crop():
    size = CONFIG.map.crop_size
    centre = size // 2
    u, v = np.mgrid[0:size, 0:size]
    return shapes_in_agent_frame((centre - u).astype(float), (centre - v).astype(float))


def crop(global_map, position, heading, config=CONFIG):
    return np.asarray(
        mapping.egocentric_crop(jnp.asarray(global_map), jnp.asarray(position, jnp.float32), heading, config)
    )


@pytest.mark.parametrize("heading", range(12))
def test_crop_turns_with_the_camera_for_every_heading(heading):
    position = np.array([100.37, 99.61]) * CELL
    world = rasterise_world((200, 200), position, heading)
    agreement = (crop(world, position, heading) == expected_crop()).mean()
    assert agreement >= 0.97
    # The test can fail: the crop at the wrong heading (or mirrored) disagrees clearly.
    assert (crop(world, position, (heading + 1) % 12) == expected_crop()).mean() < 0.95
    assert (crop(world, position, heading)[:, ::-1] == expected_crop()).mean() < 0.95


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([0, 3, 6, 9]))
def test_crop_of_a_rot90_map_matches_exactly(seed, heading):
    rng = np.random.default_rng(seed)
    height, width = 90, 70
    global_map = rng.integers(0, 3, (height, width)).astype(np.uint8)
    position = (rng.integers(0, [width, height]) + rng.uniform(0.1, 0.9, 2)) * CELL
    rotated = np.rot90(global_map)  # (x, y) -> (y, width - x); headings turn by -90 deg
    rotated_position = np.array([position[1], width * CELL - position[0]])
    np.testing.assert_array_equal(
        crop(global_map, position, heading), crop(rotated, rotated_position, (heading - 3) % 12)
    )


def test_crop_orientation_and_outside():
    size = CONFIG.map.crop_size
    centre = size // 2
    global_map = np.ones((200, 200), np.uint8)
    position = np.array([100.5, 100.5]) * CELL
    for heading, ahead_cell, left_cell in [(0, (100, 110), (110, 100)), (3, (110, 100), (100, 90))]:
        marked = global_map.copy()
        marked[ahead_cell] = 2  # 10 cells along the camera heading
        marked[left_cell] = 2  # 10 cells to the camera's left
        view = crop(marked, position, heading)
        assert view[centre - 10, centre] == 2  # ahead is up (row 0 side)
        assert view[centre, centre - 10] == 2  # left is column 0 side
        assert (view == 2).sum() == 2
    # Near the grid's corner, outside reads 0 (unexplored).
    corner = crop(np.ones((200, 200), np.uint8), np.array([1.0, 1.0]) * CELL, 0)
    assert corner[centre, centre] == 1 and corner[0, 0] == 1  # ahead-left lies inside
    assert corner[-1, -1] == 0 and corner[centre, -1] == 0 and corner[-1, centre] == 0  # behind, right
    assert (corner == 0).mean() > 0.7


def test_resize_crop_max_keeps_one_cell_walls_and_nearest_samples_centres():
    size = CONFIG.map.crop_size
    source = np.ones((size, size), np.uint8)
    source[:, 61] = 2  # a one-cell wall
    source[10, 10] = 2
    pooled = np.asarray(mapping.resize_crop(jnp.asarray(source), 50))
    assert pooled.shape == (50, 50)
    assert (pooled[:, 24] == 2).all()  # crop column 61 lies under output column 24 (2.5 * 24 = 60..62.5)
    assert pooled[4, 4] == 2  # crop cell 10 lies under output cell 4 (10..12.5)
    assert (pooled == 2).sum() == 50 + 1
    nearest = np.asarray(mapping.resize_crop(jnp.asarray(source), 50, "nearest"))
    indices = ((np.arange(50) + 0.5) * size / 50).astype(int)
    np.testing.assert_array_equal(nearest, source[np.ix_(indices, indices)])
    with pytest.raises(ValueError, match="pooling"):
        mapping.resize_crop(jnp.asarray(source), 50, "mean")
    with pytest.raises(ValueError, match="square"):
        mapping.resize_crop(jnp.zeros((4, 5), jnp.uint8), 2)


@pytest.mark.parametrize("heading", [0, 1, 2, 5])
def test_network_crop_matches_the_resized_crop(heading):
    rng = np.random.default_rng(heading)
    global_map = np.ones((200, 200), np.uint8)
    global_map[rng.random((200, 200)) < 0.3] = 0
    global_map[100, 60:150] = 2  # one-cell walls
    global_map[40:160, 120] = 2
    position = np.array([100.2, 97.7]) * CELL
    for pooling, at_least in [("nearest", 1.0), ("max", 0.97)]:
        config = CONFIG.replace(map=MapConfig(crop_pooling=pooling))
        full = mapping.egocentric_crop(
            jnp.asarray(global_map), jnp.asarray(position, jnp.float32), heading, config
        )
        expected = np.asarray(mapping.resize_crop(full, 50, pooling))
        got = np.asarray(
            mapping.network_crop(jnp.asarray(global_map), jnp.asarray(position, jnp.float32), heading, config)
        )
        assert got.shape == (50, 50)
        assert (got == expected).mean() >= at_least
        if pooling == "max":
            # No wall is lost: every wall cell of the exact area max has a wall cell of ours
            # at most one output cell away.
            near_wall = ndimage.binary_dilation(got == 2, structure=np.ones((3, 3), bool))
            assert near_wall[expected == 2].all()
            assert (got == 2).sum() >= 0.7 * (expected == 2).sum()


def test_the_network_crop_keeps_unexplored_cells_unexplored_by_default():
    """The reference resizes the crop with nearest-neighbour sampling: columns of unexplored
    cells between free ones stay unexplored (about half the crop), where the max pooling shows
    them as free."""
    global_map = np.ones((200, 200), np.uint8)
    global_map[:, ::2] = 0
    position = jnp.asarray(np.array([100.5, 100.5]) * CELL, jnp.float32)
    assert CONFIG.map.crop_pooling == "nearest"
    crop = np.asarray(mapping.network_crop(jnp.asarray(global_map), position, 0, CONFIG))
    assert 0.3 < (crop == 0).mean() < 0.7
    pooled = np.asarray(mapping.network_crop(jnp.asarray(global_map), position, 0,
                                             CONFIG.replace(map=MapConfig(crop_pooling="max"))))
    assert (pooled == 0).mean() < 0.05


# ---------------------------------------------------------------- jit and vmap


def _batch(occupancy, count, seed):
    rng = np.random.default_rng(seed)
    positions = np.stack([free_position(occupancy, rng) for _ in range(count)])
    headings = rng.integers(0, 12, count)
    return Pose(
        position=jnp.asarray(positions, jnp.float32),
        body_heading=jnp.asarray(headings, jnp.int32),
        camera_heading=jnp.asarray(headings, jnp.int32),
    )


@pytest.mark.parametrize("mapper", ["depth", "anticipated", "noisy"])
def test_update_traces_once_and_vmap_matches_loop(mapper):
    config = CONFIGS[mapper]
    occupancy = jnp.asarray(room(80, 1))
    poses = _batch(np.asarray(occupancy), 3, 2)
    depths = jax.vmap(lambda p: depth_scan(occupancy, p, config))(poses)
    keys = jax.random.split(KEY, 3)
    maps = jnp.zeros((3, 80, 80), jnp.uint8).at[:, 40:50, 40:50].set(1)

    def step(global_map, the_pose, scan, key):
        return mapping.update_global_map_with_gain(occupancy, global_map, the_pose, scan, key, config)

    chex.clear_trace_counter()
    single = jax.jit(chex.assert_max_traces(step, n=1))
    batched = jax.jit(jax.vmap(step))(maps, poses, depths, keys)
    for index in range(3):  # same shapes, other values: one trace
        one = single(*jax.tree.map(lambda x, i=index: x[i], (maps, poses, depths, keys)))
        np.testing.assert_array_equal(np.asarray(one[0]), np.asarray(batched[0][index]))
        assert float(one[1]) == pytest.approx(float(batched[1][index]))


def test_crops_area_and_register_trace_once_and_vmap_matches_loop():
    rng = np.random.default_rng(3)
    maps = jnp.asarray(rng.integers(0, 3, (3, 120, 100)), jnp.uint8)
    positions = jnp.asarray(rng.uniform(0.5, 7.5, (3, 2)), jnp.float32)
    headings = jnp.asarray([0, 5, 10], jnp.int32)
    chex.clear_trace_counter()
    for function in (
        lambda m, p, k: mapping.egocentric_crop(m, p, k, CONFIG),
        lambda m, p, k: mapping.network_crop(m, p, k, CONFIG),
        lambda m, p, k: mapping.resize_crop(mapping.egocentric_crop(m, p, k, CONFIG), 50),
        lambda m, p, k: mapping.explored_area(m, CELL),
        lambda m, p, k: mapping.register(
            m, jnp.array([k, 3 * k, -1]), jnp.array([2, k, 4]), jnp.array([1, 2, 2])
        ),
    ):
        single = jax.jit(chex.assert_max_traces(function, n=1))
        batched = jax.jit(jax.vmap(function))(maps, positions, headings)
        for index in range(3):
            np.testing.assert_array_equal(
                np.asarray(single(maps[index], positions[index], headings[index])), np.asarray(batched[index])
            )


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), mapper=st.sampled_from(sorted(CONFIGS)), size=st.sampled_from([40, 90]))
def test_the_map_changes_only_inside_the_box_at_box_origin(seed, mapper, size):
    """What the incremental planner relies on: a map update writes only the box (``box_shape``) at
    ``box_origin`` of the camera pose, including grids smaller than the box."""
    config = CONFIGS[mapper]
    rng = np.random.default_rng(seed)
    occupancy = room(size, seed)
    position = free_position(occupancy, rng)
    pose = Pose(position=jnp.asarray(position, jnp.float32), body_heading=jnp.int32(0),
                camera_heading=jnp.int32(rng.integers(0, 12)))
    depths = depth_scan(jnp.asarray(occupancy), pose, config)
    # Facing a wall nearer than min_depth, every reading is invalid and the map rightly stays empty (seed 700467,
    # depth, 40: readings of 0.36-0.40 m); such a pose says nothing about where a write lands.
    assume(bool((np.asarray(depths) >= config.sensor.min_depth).any()))
    before = jnp.zeros(occupancy.shape, jnp.uint8)
    after = np.asarray(mapping.update_global_map(jnp.asarray(occupancy), before, pose, depths, KEY, config))
    origin = np.asarray(mapping.box_origin(occupancy.shape, pose.position, pose.camera_heading, config))
    rows, cols = mapping.box_shape(config)
    inside = np.zeros(occupancy.shape, bool)
    inside[origin[0]: origin[0] + rows, origin[1]: origin[1] + cols] = True
    assert after.any()
    assert not after[~inside].any()
