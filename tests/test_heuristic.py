"""Tests for jaxcam.heuristic: hand-built maps (corridor, dead end, open room, explored map,
tie-break, agent beside a corner), the binning, distances against the full-grid kernel, and
jit/vmap."""

from __future__ import annotations

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxcam import geodesic, heuristic
from jaxcam.config import CoreConfig, HeuristicConfig
from jaxcam.kinematics import FORWARD, TURN_LEFT, TURN_RIGHT, Pose

CONFIG = CoreConfig()
CELL = CONFIG.world.cell_size
UNEXPLORED, FREE, OCCUPIED = 0, 1, 2
SIZE = 121
CENTRE = SIZE // 2
AGENT = np.array([CENTRE + 0.5, CENTRE + 0.5]) * CELL  # (x, y) at the centre cell's centre


_direction = jax.jit(heuristic.heuristic_direction, static_argnums=3)
_distance_field = jax.jit(geodesic.distance_field)


def run(global_map, camera_heading, body_heading=0, action=FORWARD, position=AGENT, config=CONFIG):
    pose = Pose.create(jnp.asarray(position, jnp.float32), body_heading, camera_heading)
    return _direction(jnp.asarray(global_map, jnp.uint8), pose, jnp.int32(action), config)


def degrees(angle) -> float:
    return round(math.degrees(float(angle))) % 360


def corridor(half_width=3, dead_end_cells=None) -> np.ndarray:
    """Known walls everywhere but an unexplored corridor along x through the agent."""
    global_map = np.full((SIZE, SIZE), OCCUPIED, np.uint8)
    global_map[CENTRE - half_width : CENTRE + half_width + 1, :] = UNEXPLORED
    if dead_end_cells is not None:
        global_map[:, CENTRE + dead_end_cells :] = OCCUPIED
    return global_map


def test_search_order_is_nearest_first_left_before_right():
    np.testing.assert_array_equal(heuristic.search_order(8), [0, 1, 7, 2, 6, 3, 5, 4])
    np.testing.assert_array_equal(heuristic.search_order(5), [0, 1, 4, 2, 3])
    np.testing.assert_array_equal(heuristic.search_order(1), [0])


def test_corridor_only_the_corridor_axis_is_explorable():
    result = run(corridor(), camera_heading=0)
    np.testing.assert_array_equal(np.asarray(result.explorable), [1, 0, 0, 0, 1, 0, 0, 0])
    assert degrees(result.theta_star) == 0 and int(result.relative_bin) == 0
    np.testing.assert_allclose(np.asarray(result.point_distances)[[0, 4]], 2.4, atol=CELL)
    assert np.isinf(np.asarray(result.point_distances)[[2, 6]]).all()  # inside the walls
    np.testing.assert_allclose(np.degrees(np.asarray(result.point_angles)), np.arange(8) * 45.0, atol=1e-4)


def test_tie_break_goes_to_the_left():
    # Camera across the corridor: both corridor points are 90 deg away; the left one
    # (counter-clockwise, at 180 deg world) wins.
    result = run(corridor(), camera_heading=3)  # camera at 90 deg
    np.testing.assert_array_equal(np.asarray(result.explorable), [0, 0, 1, 0, 0, 0, 1, 0])
    assert degrees(result.theta_star) == 180
    assert int(result.relative_bin) == 9  # +90 deg relative, bins of 10 deg
    # Mirrored camera (270 deg): the left one is now at 0 deg world.
    result = run(corridor(), camera_heading=9)
    assert degrees(result.theta_star) == 0 and int(result.relative_bin) == 9


def test_dead_end_turns_the_heuristic_around():
    # The corridor ends 1.6 m ahead (before the 2.4 m point): only the way back is open.
    result = run(corridor(dead_end_cells=20), camera_heading=0)
    np.testing.assert_array_equal(np.asarray(result.explorable), [0, 0, 0, 0, 1, 0, 0, 0])
    assert degrees(result.theta_star) == 180 and int(result.relative_bin) == 18


def test_open_room_picks_the_camera_direction():
    for camera_heading in (0, 1, 5, 11):
        result = run(np.zeros((SIZE, SIZE), np.uint8), camera_heading=camera_heading, body_heading=4)
        assert np.asarray(result.explorable).all()
        assert degrees(result.theta_star) == camera_heading * 30
        assert int(result.relative_bin) == 0


def test_explored_points_are_not_explorable_and_the_next_one_is_chosen():
    # The point straight ahead lies on explored (free) ground: the next nearest, left first.
    global_map = np.zeros((SIZE, SIZE), np.uint8)
    ahead = np.floor((AGENT + np.array([2.4, 0.0])) / CELL).astype(int)
    global_map[ahead[1] - 2 : ahead[1] + 3, ahead[0] - 2 : ahead[0] + 3] = FREE
    result = run(global_map, camera_heading=0)
    assert not bool(result.explorable[0]) and np.asarray(result.explorable)[1:].all()
    assert degrees(result.theta_star) == 45 and int(result.relative_bin) == 4


@pytest.mark.parametrize(
    "action, body_heading, camera_heading, expected_degrees",
    [
        (FORWARD, 2, 2, 60),
        (TURN_LEFT, 2, 2, 90),
        (TURN_RIGHT, 2, 2, 30),
        (TURN_LEFT, 0, 6, 30),
        (TURN_RIGHT, 0, 3, 330),
    ],
)
def test_fully_explored_map_falls_back_to_the_body_turned_by_the_upcoming_turn(
    action, body_heading, camera_heading, expected_degrees
):
    result = run(np.full((SIZE, SIZE), FREE, np.uint8), camera_heading, body_heading, action)
    assert not np.asarray(result.explorable).any()
    assert degrees(result.theta_star) == expected_degrees
    relative = (expected_degrees - camera_heading * 30) % 360
    assert int(result.relative_bin) == relative // 10


def test_points_beyond_gamma_are_not_explorable():
    # A wall across the way with a gap: the detour to the point behind it exceeds gamma.
    global_map = np.zeros((SIZE, SIZE), np.uint8)
    global_map[:, CENTRE + 10] = OCCUPIED
    global_map[CENTRE + 20 : CENTRE + 23, CENTRE + 10] = UNEXPLORED  # gap 20 cells to the side
    result = run(global_map, camera_heading=0)
    assert not bool(result.explorable[0])
    assert float(result.point_distances[0]) > 2.88 or np.isinf(float(result.point_distances[0]))
    assert bool(result.explorable[4])  # behind is open
    # Widen the gap to straight ahead: explorable again.
    global_map[CENTRE - 3 : CENTRE + 4, CENTRE + 10] = UNEXPLORED
    assert bool(run(global_map, camera_heading=0).explorable[0])


def test_agent_diagonal_to_a_corner_still_sees_the_way():
    # A valid position in the cell diagonal to an obstacle corner: that cell's centre is within
    # the agent radius of the obstacle, yet the agent stands there and its way is open.
    global_map = np.zeros((SIZE, SIZE), np.uint8)
    global_map[CENTRE - 1, CENTRE - 1] = OCCUPIED
    position = (np.array([CENTRE, CENTRE]) + 0.95) * CELL  # 0.108 m from the obstacle corner
    result = run(global_map, camera_heading=0, position=position)
    assert bool(result.explorable[0])
    assert degrees(result.theta_star) == 0


def test_grid_edges_and_small_grids():
    # Points off the grid are not explorable; a grid smaller than the window works.
    small = np.zeros((40, 50), np.uint8)
    position = np.array([5.5, 20.5]) * CELL
    result = run(small, camera_heading=6, position=position)  # camera toward -x, off the grid
    explorable = np.asarray(result.explorable)
    assert not explorable[0]  # 2.4 m toward -x leaves the grid
    assert explorable[4]  # toward +x stays inside
    assert degrees(result.theta_star) == 0 and int(result.relative_bin) == 18


# The reference's heuristic map (occupied cells block, a 3-cell patch free around each point) and
# the navigation planners' map (obstacles inflated by the agent radius, no patch).
REFERENCE_MAP = CONFIG
INFLATED_MAP = CONFIG.replace(heuristic=HeuristicConfig(inflate_obstacles=True, target_free_cells=0))


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([REFERENCE_MAP, INFLATED_MAP]))
def test_distances_match_the_full_grid_kernel_and_the_bin_matches_theta(seed, config):
    rng = np.random.default_rng(seed)
    global_map = rng.choice(np.array([0, 1, 2], np.uint8), size=(90, 90), p=[0.55, 0.35, 0.10])
    global_map[40:50, 40:50] = FREE
    position = (np.array([45, 45]) + rng.uniform(0.05, 0.95, 2)) * CELL
    camera, body = int(rng.integers(0, 12)), int(rng.integers(0, 12))
    action = int(rng.integers(0, 3))
    result = run(global_map, camera, body, action, position, config=config)
    angles = camera * math.pi / 6 + 2 * math.pi * np.arange(8) / 8
    cells = np.floor((position + 2.4 * np.stack([np.cos(angles), np.sin(angles)], -1)) / CELL).astype(int)
    # Distances: the full-grid wavefront on the heuristic's map, where below gamma.
    if config.heuristic.inflate_obstacles:
        free = np.array(geodesic.built_map_free(jnp.asarray(global_map), CONFIG.world.agent_radius, CELL))
    else:
        free = global_map != OCCUPIED
    patch = config.heuristic.target_free_cells
    for col, row in cells if patch else ():
        free[max(0, row - patch): row + patch + 1, max(0, col - patch): col + patch + 1] = True
    agent_cell = (int(position[1] / CELL), int(position[0] / CELL))
    free[agent_cell] = True
    sources = np.zeros_like(free)
    sources[agent_cell] = True
    field = np.asarray(_distance_field(jnp.asarray(free), jnp.asarray(sources), CELL))
    expected = field[cells[:, 1], cells[:, 0]]
    got = np.asarray(result.point_distances)
    if not (global_map[cells[:, 1], cells[:, 0]] == UNEXPLORED).any():
        expected = np.full_like(expected, np.inf)  # nothing to look at: the wavefront is left out
    below = expected < CONFIG.heuristic.gamma - 1e-4
    np.testing.assert_allclose(got[below], expected[below], rtol=1e-4)
    assert (~np.isfinite(got[~below]) | (got[~below] >= CONFIG.heuristic.gamma - 1e-4)).all()
    explorable = below & (global_map[cells[:, 1], cells[:, 0]] == UNEXPLORED)
    np.testing.assert_array_equal(np.asarray(result.explorable), explorable)
    # theta* and its bin.
    relative = math.degrees(float(result.theta_star) - camera * math.pi / 6) % 360
    assert int(result.relative_bin) == int(round(relative, 3) // 10) % 36
    if explorable.any():
        first = next(int(i) for i in heuristic.search_order(8) if explorable[i])
        assert abs(relative - 45 * first) < 1e-3 or abs(relative - 45 * first) > 360 - 1e-3
    else:
        shift = {FORWARD: 0, TURN_LEFT: 30, TURN_RIGHT: -30}[action]
        assert degrees(result.theta_star) == (body * 30 + shift) % 360


def test_an_explored_circle_leaves_the_wavefront_out():
    # Every circle point explored (an open, known room): nothing is explorable whatever the distances, so
    # they are not computed (+inf); one unexplored point brings them back.
    room = np.full((SIZE, SIZE), FREE, np.uint8)
    result = run(room, camera_heading=0)
    assert not np.asarray(result.explorable).any() and np.isinf(np.asarray(result.point_distances)).all()
    point_cells = np.asarray(heuristic.circle_points(Pose.create(jnp.asarray(AGENT, jnp.float32), 0, 0), CONFIG)[1])
    room[tuple(point_cells[4])] = UNEXPLORED
    result = run(room, camera_heading=0)
    np.testing.assert_array_equal(np.asarray(result.explorable), np.arange(8) == 4)
    np.testing.assert_allclose(np.asarray(result.point_distances), 2.4, atol=CELL)


def test_user_errors_and_empty_result():
    with pytest.raises(ValueError, match="2-D"):
        run(np.zeros((2, SIZE, SIZE), np.uint8), 0)
    too_far = CONFIG.replace(heuristic=HeuristicConfig(radius=2.4, gamma_factor=1.0001))
    run(np.zeros((SIZE, SIZE), np.uint8), 0, config=too_far)  # gamma just above r is fine
    empty = heuristic.empty_result(CONFIG)
    full = run(np.zeros((SIZE, SIZE), np.uint8), 0)
    assert jax.tree.map(lambda a: (a.shape, a.dtype), empty) == jax.tree.map(
        lambda a: (a.shape, a.dtype), full
    )


@pytest.mark.parametrize("backend", ["cpu", "gpu"])
def test_traces_once_and_vmap_matches_loop(backend):
    # Maps 1 and 3 are explored (no unexplored cell): the batch mixes envs that run the wavefront with envs
    # that leave it out (geodesic.active_only, in the backend's layout: chunks on the CPU, the whole batch
    # in place on the GPU).
    rng = np.random.default_rng(5)
    maps = rng.choice(np.array([0, 1, 2], np.uint8), size=(4, 100, 110), p=[0.6, 0.3, 0.1])
    maps[[1, 3]] = np.where(maps[[1, 3]] == 0, 1, maps[[1, 3]])
    maps = jnp.asarray(maps)
    poses = Pose(
        position=jnp.asarray(rng.uniform(1.0, 7.0, (4, 2)), jnp.float32),
        body_heading=jnp.asarray([0, 3, 7, 11], jnp.int32),
        camera_heading=jnp.asarray([2, 3, 9, 0], jnp.int32),
    )
    actions = jnp.asarray([0, 1, 2, 1], jnp.int32)

    def direction(global_map, pose, action):
        return heuristic.heuristic_direction(global_map, pose, action, CONFIG)

    chex.clear_trace_counter()
    single = jax.jit(chex.assert_max_traces(direction, n=1))
    with geodesic.layout_override(geodesic.backend_sweep_layout(backend)):
        batched = jax.jit(jax.vmap(direction))(maps, poses, actions)
    assert np.isinf(np.asarray(batched.point_distances)[[1, 3]]).all()
    assert np.isfinite(np.asarray(batched.point_distances)[[0, 2]]).any()
    for index in range(4):
        one = single(maps[index], jax.tree.map(lambda x, i=index: x[i], poses), actions[index])
        for got, expected in zip(jax.tree.leaves(one), jax.tree.leaves(batched), strict=True):
            np.testing.assert_array_equal(np.asarray(got), np.asarray(expected[index]))


def test_coarse_distance_stride_is_a_close_conservative_variant():
    """distance_stride > 1 (the faster variant) keeps the open-room answer and never opens a
    wall: its distances are the exact ones up to its block size, or +inf."""
    import dataclasses

    import jax.numpy as jnp
    import numpy as np

    from jaxcam import heuristic as heuristic_module
    from jaxcam import kinematics
    from jaxcam.config import CoreConfig

    exact_config = CoreConfig()
    room = np.zeros((120, 120), np.uint8)
    room[:2], room[-2:], room[:, :2], room[:, -2:] = 2, 2, 2, 2
    walled = room.copy()
    walled[60, :] = 2  # a wall with no door: nothing beyond it is reachable
    pose = kinematics.Pose.create(jnp.array([4.8, 3.9]), 0)
    for stride in (2, 3):
        coarse_config = exact_config.replace(
            heuristic=dataclasses.replace(exact_config.heuristic, distance_stride=stride))
        for grid in (room, walled):
            exact = heuristic_module.heuristic_direction(jnp.asarray(grid), pose, 0, exact_config)
            coarse = heuristic_module.heuristic_direction(jnp.asarray(grid), pose, 0, coarse_config)
            exact_d = np.asarray(exact.point_distances)
            coarse_d = np.asarray(coarse.point_distances)
            assert np.all(np.isinf(coarse_d[np.isinf(exact_d)])), "a coarse path where none exists"
            both = np.isfinite(exact_d) & np.isfinite(coarse_d)
            assert np.all(np.abs(coarse_d[both] - exact_d[both]) <= 2 * stride * exact_config.world.cell_size)
        open_exact = heuristic_module.heuristic_direction(jnp.asarray(room * 0), pose, 0, exact_config)
        open_coarse = heuristic_module.heuristic_direction(jnp.asarray(room * 0), pose, 0, coarse_config)
        np.testing.assert_array_equal(np.asarray(open_exact.explorable), np.asarray(open_coarse.explorable))


@pytest.mark.parametrize("camera_heading", [0, 5, 17])
def test_circle_points_start_at_the_camera_and_turn_counter_clockwise(camera_heading):
    pose = Pose.create(jnp.asarray(AGENT, jnp.float32), 0, camera_heading)
    angles, cells = heuristic.circle_points(pose, CONFIG)
    step = 360.0 / CONFIG.heuristic.num_points
    camera_degrees = camera_heading * CONFIG.world.heading_step_degrees
    for index in range(CONFIG.heuristic.num_points):
        assert degrees(angles[index]) == round(camera_degrees + index * step) % 360
        expected = AGENT + CONFIG.heuristic.radius * np.array([math.cos(angles[index]), math.sin(angles[index])])
        np.testing.assert_array_equal(np.asarray(cells[index]), np.floor(expected[::-1] / CELL).astype(int))
    # What heuristic_direction reports is the same circle.
    np.testing.assert_allclose(np.asarray(run(np.zeros((SIZE, SIZE), np.uint8), camera_heading).point_angles),
                               np.mod(np.asarray(angles), 2 * math.pi), atol=1e-6)
