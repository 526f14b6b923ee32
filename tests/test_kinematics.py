"""Tests for jaxcam.kinematics: collision geometry, FORWARD sweeps, headings and the motor flag."""

from __future__ import annotations

import functools
import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxcam.config import WorldConfig
from jaxcam.kinematics import (
    FORWARD,
    KEEP,
    NUM_CAMERA_ACTIONS,
    NUM_NAVIGATION_ACTIONS,
    TURN_CAMERA_LEFT,
    TURN_CAMERA_RIGHT,
    TURN_LEFT,
    TURN_RIGHT,
    Pose,
    is_clear_segment,
    is_valid_position,
    relative_camera_heading,
    step_pose,
)

WORLD = WorldConfig()
# Jitted once per module: eager op-by-op dispatch would dominate the test time.
step = jax.jit(functools.partial(step_pose, world_config=WORLD))
clear_segment = jax.jit(functools.partial(is_clear_segment, world_config=WORLD))
valid = jax.jit(functools.partial(is_valid_position, world_config=WORLD))
valid_points = jax.jit(jax.vmap(functools.partial(is_valid_position, world_config=WORLD), in_axes=(None, 0)))


# ---------------------------------------------------------------- brute-force references


def reference_points_clear(occupancy: np.ndarray, points, radius: float, cell: float) -> np.ndarray:
    """bool[N]: distance from each point to every obstacle square of the grid and of a ring outside it."""
    height, width = occupancy.shape
    points = np.asarray(points, np.float64).reshape(-1, 2)
    x, y = points[:, :1], points[:, 1:]
    padded = np.pad(occupancy, 2, constant_values=True)
    rows, columns = np.nonzero(padded)
    low_x, low_y = (columns - 2) * cell, (rows - 2) * cell
    gap_x = np.maximum(np.maximum(low_x - x, x - (low_x + cell)), 0.0)
    gap_y = np.maximum(np.maximum(low_y - y, y - (low_y + cell)), 0.0)
    # Contact (distance <= radius) collides; a point in a closed obstacle square always does.
    clear = np.all(np.sqrt(gap_x**2 + gap_y**2) > max(radius, 0.0), axis=1)
    inside = (x[:, 0] >= 0) & (x[:, 0] < width * cell) & (y[:, 0] >= 0) & (y[:, 0] < height * cell)
    return clear & inside


def reference_point_clear(occupancy, point, radius, cell) -> bool:
    return bool(reference_points_clear(occupancy, point, radius, cell)[0])


def reference_segment_clear(occupancy, start, end, radius, cell, spacing=2e-4) -> bool:
    """Dense sampling of the swept segment (float64)."""
    start, end = np.asarray(start, np.float64), np.asarray(end, np.float64)
    count = int(math.ceil(np.linalg.norm(end - start) / spacing)) + 1
    t = np.linspace(0, 1, count)[:, None]
    return bool(np.all(reference_points_clear(occupancy, start + t * (end - start), radius, cell)))


def box_room(size: int) -> np.ndarray:
    occupancy = np.zeros((size, size), bool)
    occupancy[0, :] = occupancy[-1, :] = occupancy[:, 0] = occupancy[:, -1] = True
    return occupancy


def thin_wall_grid(seed: int, size: int = 14) -> np.ndarray:
    """A box room crossed by a few one-cell-thick straight walls (with gaps)."""
    rng = np.random.default_rng(seed)
    occupancy = box_room(size)
    for _ in range(rng.integers(1, 4)):
        index = rng.integers(2, size - 2)
        start, stop = sorted(rng.integers(0, size, 2))
        if rng.random() < 0.5:
            occupancy[index, start : stop + 1] = True
        else:
            occupancy[start : stop + 1, index] = True
    occupancy |= rng.random((size, size)) < 0.03
    return occupancy


# ---------------------------------------------------------------- is_valid_position


def test_action_constants():
    assert (FORWARD, TURN_LEFT, TURN_RIGHT, NUM_NAVIGATION_ACTIONS) == (0, 1, 2, 3)
    assert (KEEP, TURN_CAMERA_LEFT, TURN_CAMERA_RIGHT, NUM_CAMERA_ACTIONS) == (0, 1, 2, 3)


def test_valid_position_near_a_wall():
    cell, radius = WORLD.cell_size, WORLD.agent_radius
    occupancy = np.zeros((10, 10), bool)
    occupancy[:, 6] = True  # wall face at x = 6 * cell
    face = 6 * cell
    assert bool(valid(occupancy, jnp.array([face - radius - 1e-3, 0.4])))
    assert not bool(valid(occupancy, jnp.array([face - radius + 1e-3, 0.4])))
    assert not bool(valid(occupancy, jnp.array([face + 0.01, 0.4])))  # inside


def test_valid_position_corner_is_round():
    """Near a lone obstacle's corner the disc clears diagonally where the box test would not."""
    cell, radius = WORLD.cell_size, WORLD.agent_radius
    occupancy = np.zeros((10, 10), bool)
    occupancy[5, 5] = True
    corner = np.array([5 * cell, 5 * cell])
    offset = (radius + 2e-3) / math.sqrt(2)
    assert bool(valid(occupancy, jnp.array(corner - offset)))
    assert not bool(valid(occupancy, jnp.array(corner - (radius - 2e-3) / math.sqrt(2))))


def test_outside_grid_is_invalid():
    occupancy = np.zeros((10, 10), bool)
    for point in ([-0.01, 0.4], [0.4, -0.01], [0.8 + 0.01, 0.4], [0.4, 0.8], [1e9, 0.4], [np.nan, 0.4]):
        assert not bool(valid(occupancy, jnp.array(point, jnp.float32))), point
    # The grid border itself is an obstacle for a disc of radius > 0.
    assert not bool(valid(occupancy, jnp.array([0.05, 0.4])))
    assert bool(valid(occupancy, jnp.array([0.11, 0.4])))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_valid_position_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    occupancy = rng.random((9, 11)) < 0.2
    points = rng.uniform(-0.1, 0.95, (64, 2)).astype(np.float32)
    got = np.asarray(valid_points(occupancy, jnp.asarray(points)))
    # Points within 1e-5 m of the radius are too close to call in float32.
    loose = reference_points_clear(occupancy, points, WORLD.agent_radius - 1e-5, WORLD.cell_size)
    tight = reference_points_clear(occupancy, points, WORLD.agent_radius + 1e-5, WORLD.cell_size)
    decided = loose == tight
    np.testing.assert_array_equal(got[decided], tight[decided])
    assert decided.mean() > 0.9


# ---------------------------------------------------------------- swept segments


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_segment_test_matches_dense_sampling(seed):
    rng = np.random.default_rng(seed)
    occupancy = thin_wall_grid(seed, size=10)
    cell = WORLD.cell_size
    for _ in range(12):
        start = rng.uniform(0.1, 0.7, 2)
        angle = rng.uniform(-math.pi, math.pi)
        end = start + rng.uniform(0.0, WORLD.forward_step) * np.array([math.cos(angle), math.sin(angle)])
        got = bool(clear_segment(occupancy, jnp.asarray(start, jnp.float32), jnp.asarray(end, jnp.float32)))
        if got:  # exact test says clear: no sampled point of the swept disc touches anything
            assert reference_segment_clear(occupancy, start, end, WORLD.agent_radius - 1e-5, cell)
        else:  # exact test says blocked: dense samples find contact (sampling gap << 1e-4 m)
            assert not reference_segment_clear(occupancy, start, end, WORLD.agent_radius + 1e-4, cell)


def test_forward_cannot_tunnel_a_one_cell_wall():
    """The end point is valid beyond the wall, so only the swept test can stop this move."""
    occupancy = np.zeros((12, 12), bool)
    occupancy[:, 6] = True  # x in [0.48, 0.56)
    point_agent = WorldConfig(agent_radius=0.0)
    pose = Pose.create([0.38, 0.48], body_heading=0)  # 0.25 m ahead is x = 0.63, past the wall
    valid_points_point_agent = jax.jit(jax.vmap(lambda p: is_valid_position(occupancy, p, point_agent)))
    assert np.all(valid_points_point_agent(jnp.array([[0.38, 0.48], [0.63, 0.48]])))
    moved, collided, _ = jax.jit(functools.partial(step_pose, world_config=point_agent))(
        occupancy, pose, FORWARD, KEEP
    )
    assert bool(collided)
    np.testing.assert_array_equal(moved.position, pose.position)


def test_forward_moves_exactly_one_step_along_each_heading():
    occupancy = box_room(20)
    for heading in range(WORLD.heading_count):
        pose = Pose.create([0.8, 0.8], body_heading=heading)
        moved, collided, _ = step(occupancy, pose, FORWARD, KEEP)
        angle = heading * math.pi / 6
        expected = np.array([0.8, 0.8]) + WORLD.forward_step * np.array([math.cos(angle), math.sin(angle)])
        assert not bool(collided)
        np.testing.assert_allclose(moved.position, expected, atol=1e-6)
        assert int(moved.body_heading) == heading


def test_collision_leaves_pose_and_sets_flag():
    occupancy = box_room(10)
    pose = Pose.create([0.3, 0.4], body_heading=6)  # facing -x, the wall face at x = 0.08
    moved, collided, motor = step(occupancy, pose, FORWARD, KEEP)
    assert bool(collided) and not bool(motor)
    np.testing.assert_array_equal(moved.position, pose.position)
    # Turning never collides.
    _, collided, _ = step(occupancy, pose, TURN_LEFT, KEEP)
    assert not bool(collided)


@jax.jit
def run_walk(occupancy, pose, actions):
    def walk(pose, action):
        new_pose, collided, _ = step(occupancy, pose, action[0], action[1])
        return new_pose, (new_pose.position, collided)

    return jax.lax.scan(walk, pose, actions)[1]


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    actions=st.lists(
        st.tuples(st.integers(0, NUM_NAVIGATION_ACTIONS - 1), st.integers(0, NUM_CAMERA_ACTIONS - 1)),
        min_size=40,
        max_size=40,
    ),
)
def test_random_walks_stay_valid_and_never_cross_walls(seed, actions):
    occupancy = thin_wall_grid(seed)
    rng = np.random.default_rng(seed)
    cell, radius = WORLD.cell_size, WORLD.agent_radius
    rows, columns = np.indices(occupancy.shape)
    centres = (np.stack([columns.ravel(), rows.ravel()], axis=-1) + 0.5) * cell
    candidates = centres[reference_points_clear(occupancy, centres, radius, cell)]
    if len(candidates) == 0:
        return
    start = candidates[rng.integers(len(candidates))].astype(np.float32)
    # Mostly FORWARD so the walk actually travels.
    navigation = np.array([FORWARD if rng.random() < 0.6 else a for a, _ in actions], np.int32)
    camera = np.array([c for _, c in actions], np.int32)

    pose = Pose.create(start, body_heading=int(rng.integers(12)))
    positions, collided = run_walk(jnp.asarray(occupancy), pose, jnp.stack([navigation, camera], axis=-1))
    positions, collided = np.asarray(positions, np.float64), np.asarray(collided)
    previous = start.astype(np.float64)
    for step, position in enumerate(positions):
        assert reference_point_clear(occupancy, position, radius - 1e-5, cell), (step, position)
        if navigation[step] == FORWARD and not collided[step]:
            assert np.isclose(np.linalg.norm(position - previous), WORLD.forward_step, atol=1e-5)
            assert reference_segment_clear(occupancy, previous, position, radius - 1e-5, cell, spacing=1e-3)
        else:
            np.testing.assert_array_equal(position, previous)
        if collided[step]:
            assert navigation[step] == FORWARD
        previous = position


# ---------------------------------------------------------------- headings and the motor


def test_motor_flag_for_all_nine_joint_actions():
    occupancy = box_room(20)
    not_moving = {(FORWARD, KEEP), (TURN_LEFT, TURN_CAMERA_LEFT), (TURN_RIGHT, TURN_CAMERA_RIGHT)}
    for start_relative in (0, 3, 11):
        pose = Pose.create([0.8, 0.8], body_heading=5, camera_heading=(5 + start_relative) % 12)
        for navigation in range(NUM_NAVIGATION_ACTIONS):
            for camera in range(NUM_CAMERA_ACTIONS):
                new_pose, _, motor = step(occupancy, pose, navigation, camera)
                assert bool(motor) == ((navigation, camera) not in not_moving), (navigation, camera)
                body_turn = {FORWARD: 0, TURN_LEFT: 1, TURN_RIGHT: -1}[navigation]
                camera_turn = {KEEP: 0, TURN_CAMERA_LEFT: 1, TURN_CAMERA_RIGHT: -1}[camera]
                assert int(new_pose.body_heading) == (5 + body_turn) % 12
                # World-frame camera: KEEP holds the world heading even while the body turns.
                assert int(new_pose.camera_heading) == (5 + start_relative + camera_turn) % 12


def test_headings_wrap_and_relative_angle_has_no_limit():
    occupancy = box_room(20)
    pose = Pose.create([0.8, 0.8], body_heading=11, camera_heading=11)
    pose, _, _ = step(occupancy, pose, TURN_LEFT, TURN_CAMERA_LEFT)
    assert (int(pose.body_heading), int(pose.camera_heading)) == (0, 0)
    pose, _, _ = step(occupancy, pose, TURN_RIGHT, TURN_CAMERA_RIGHT)
    assert (int(pose.body_heading), int(pose.camera_heading)) == (11, 11)
    # Spin the camera one way for a full turn and more: the relative angle just wraps.
    relatives = []
    for _ in range(15):
        pose, _, motor = step(occupancy, pose, TURN_RIGHT, KEEP)
        assert bool(motor)
        relatives.append(int(relative_camera_heading(pose, WORLD)))
    assert relatives == [(k + 1) % 12 for k in range(15)]
    assert all(0 <= value < 12 for value in relatives)


def test_pose_dtypes():
    pose, collided, motor = step(box_room(10), Pose.create([0.4, 0.4], 3, 7), TURN_LEFT, KEEP)
    assert pose.position.dtype == jnp.float32 and pose.position.shape == (2,)
    assert pose.body_heading.dtype == jnp.int32 and pose.camera_heading.dtype == jnp.int32
    assert collided.dtype == jnp.bool_ and motor.dtype == jnp.bool_


# ---------------------------------------------------------------- jit and vmap


def take(tree, index):
    return jax.tree.map(lambda leaf: leaf[index], tree)


def test_step_pose_traces_once_and_vmap_matches_loop():
    rng = np.random.default_rng(3)
    occupancy = jnp.asarray(np.stack([thin_wall_grid(seed) for seed in range(6)]))
    positions = jnp.asarray(rng.uniform(0.15, 1.0, (6, 2)), jnp.float32)
    headings = jnp.asarray(rng.integers(0, 12, 6), jnp.int32)
    cameras = jnp.asarray(rng.integers(0, 12, 6), jnp.int32)
    navigation = jnp.asarray([0, 0, 1, 2, 0, 1], jnp.int32)
    camera = jnp.asarray([0, 1, 2, 0, 2, 1], jnp.int32)
    poses = Pose(position=positions, body_heading=headings, camera_heading=cameras)

    @jax.jit
    @chex.assert_max_traces(n=1)
    def traced_step(occ, pose, nav, cam):
        return step_pose(occ, pose, nav, cam, WORLD)

    for index in range(6):  # the same shapes: one trace
        traced_step(occupancy[index], take(poses, index), navigation[index], camera[index])
    batched = jax.jit(jax.vmap(functools.partial(step_pose, world_config=WORLD)))(
        occupancy, poses, navigation, camera
    )
    for index in range(6):
        single = traced_step(occupancy[index], take(poses, index), navigation[index], camera[index])
        chex.assert_trees_all_equal(take(batched, index), single)


def test_is_valid_position_traces_once_and_vmap_matches_loop():
    rng = np.random.default_rng(4)
    occupancy = jnp.asarray(rng.random((5, 9, 9)) < 0.2)
    points = jnp.asarray(rng.uniform(0.0, 0.72, (5, 2)), jnp.float32)

    @jax.jit
    @chex.assert_max_traces(n=1)
    def valid(occ, point):
        return is_valid_position(occ, point, WORLD)

    looped = [bool(valid(occupancy[i], points[i])) for i in range(5)]
    batched = jax.vmap(valid)(occupancy, points)
    assert np.asarray(batched).tolist() == looped


@pytest.mark.parametrize("radius", [0.0, 0.1, 0.3])
def test_other_radii_match_brute_force(radius):
    config = WorldConfig(agent_radius=radius)
    rng = np.random.default_rng(int(radius * 100))
    occupancy = rng.random((12, 12)) < 0.1
    points = rng.uniform(0.0, 0.96, (200, 2)).astype(np.float32)
    got = np.asarray(
        jax.jit(jax.vmap(lambda p: is_valid_position(occupancy, p, config)))(jnp.asarray(points))
    )
    loose = reference_points_clear(occupancy, points, radius - 1e-5, config.cell_size)
    tight = reference_points_clear(occupancy, points, radius + 1e-5, config.cell_size)
    decided = loose == tight
    np.testing.assert_array_equal(got[decided], tight[decided])
    assert got.any() and not got.all()


def test_longer_segments_need_a_larger_max_length():
    occupancy = np.zeros((30, 30), bool)
    occupancy[:, 15] = True  # x in [1.2, 1.28)
    start, end = jnp.array([0.5, 1.2]), jnp.array([1.6, 1.2])  # 1.1 m, across the wall
    assert not bool(is_clear_segment(occupancy, start, end, WORLD, max_length=1.2))
    assert bool(is_clear_segment(occupancy, start, start + jnp.array([0.5, 0.0]), WORLD, max_length=1.2))
    with pytest.raises(ValueError, match="max_length"):
        is_clear_segment(occupancy, start, end, WORLD, max_length=0.0)
