"""Tests for benchmarks/numpy_baseline.py, the NumPy baseline of the env step: its depth DDA
and kinematics agree with jaxcam's kernels, and its full step keeps a valid, growing map."""

from __future__ import annotations

import math

import jax
import numpy as np
import pytest

from benchmarks import numpy_baseline as nb
from jaxcam import kinematics, sensors
from jaxcam.grid import navigable_cells_numpy

CONFIG = nb.default_config()
CELL = CONFIG.world.cell_size


def _random_grid(rng, size=24, density=0.2):
    grid = rng.random((size, size)) < density
    grid[0, :] = grid[-1, :] = grid[:, 0] = grid[:, -1] = True
    return grid


def test_depth_dda_agrees_with_cast_rays_within_one_cell():
    rng = np.random.default_rng(0)
    cast = jax.jit(sensors.cast_rays, static_argnums=(3, 4))
    compared = 0
    for _ in range(6):
        grid = _random_grid(rng)
        free_rows, free_cols = np.nonzero(~grid)
        for _ in range(4):
            pick = rng.integers(free_rows.size)
            origin = np.array([(free_cols[pick] + rng.random()) * CELL, (free_rows[pick] + rng.random()) * CELL])
            angles = rng.uniform(-math.pi, math.pi, 64)
            expected = np.asarray(cast(grid, origin.astype(np.float32), angles.astype(np.float32), CELL, 1.5))
            got = nb.cast_rays(grid, origin, angles, CELL, 1.5)
            assert np.all(np.abs(got - expected) <= CELL + 1e-5), np.max(np.abs(got - expected))
            compared += angles.size
    assert compared == 6 * 4 * 64


def test_depth_dda_hits_a_wall_at_the_right_distance():
    grid = np.zeros((20, 20), bool)
    grid[:, 15] = True  # a wall at x = 1.2 m
    depths = nb.cast_rays(grid, np.array([0.4, 0.8]), np.array([0.0, math.pi]), CELL, 5.0)
    # +x meets the wall 0.8 m away; -x leaves the grid (an obstacle) at x = 0.
    np.testing.assert_allclose(depths, [0.8, 0.4], atol=1e-9)


def test_kinematics_never_enters_an_obstacle_and_matches_jaxcam():
    rng = np.random.default_rng(1)
    grid = _random_grid(rng, size=40, density=0.01)
    grid[10:30, 20] = True  # a long wall to bump into
    navigable = navigable_cells_numpy(grid, CONFIG.world.agent_radius, CELL)
    rows, cols = np.nonzero(navigable)
    middle = rows.size // 2
    position = np.array([(cols[middle] + 0.5) * CELL, (rows[middle] + 0.5) * CELL])
    body = camera = 0
    pose = kinematics.Pose.create(position.astype(np.float32), 0)
    step = jax.jit(kinematics.step_pose, static_argnums=(4,))
    moves = collisions = 0
    for _ in range(300):
        navigation, camera_action = int(rng.choice(3, p=[0.7, 0.15, 0.15])), int(rng.integers(3))
        before = position
        position, body, camera, collided, motor_moved = nb.step_pose(grid, position, body, camera, navigation,
                                                                     camera_action, CONFIG)
        pose, expected_collided, expected_motor = step(grid, pose, navigation, camera_action, CONFIG.world)
        assert nb.is_valid_position(grid, position, CONFIG)
        assert bool(kinematics.is_valid_position(grid, position.astype(np.float32), CONFIG.world))
        assert collided == bool(expected_collided) and motor_moved == bool(expected_motor)
        assert (body, camera) == (int(pose.body_heading), int(pose.camera_heading))
        np.testing.assert_allclose(position, np.asarray(pose.position), atol=1e-4)
        assert not (collided and not np.array_equal(before, position))
        moves += int(not np.array_equal(before, position))
        collisions += int(collided)
    assert moves > 30 and collisions > 5  # the walk really moved and met obstacles


@pytest.mark.parametrize("heading", [0, 1, 3, 6, 8])
def test_collided_flag_agrees_with_jaxcam_toward_a_wall(heading):
    grid = np.zeros((40, 40), bool)
    grid[0, :] = grid[-1, :] = grid[:, 0] = grid[:, -1] = True
    step = jax.jit(kinematics.step_pose, static_argnums=(4,))
    for offset in np.linspace(-0.04, 0.04, 5):
        position = np.array([1.6 + offset, 1.6 - offset])
        pose = kinematics.Pose.create(position.astype(np.float32), heading)
        collisions = 0
        for _ in range(12):  # straight on until the wall stops the agent
            pose, expected, _ = step(grid, pose, kinematics.FORWARD, kinematics.KEEP, CONFIG.world)
            position, _, _, collided, _ = nb.step_pose(grid, position, heading, heading, nb.FORWARD, nb.KEEP, CONFIG)
            assert collided == bool(expected)
            np.testing.assert_allclose(position, np.asarray(pose.position), atol=1e-4)
            collisions += int(collided)
        assert collisions > 0


def _room_env():
    text = ["#" * 48] + ["#" + "." * 46 + "#" for _ in range(46)] + ["#" * 48]
    grid = np.array([[character == "#" for character in line] for line in text])
    grid[24, 1:30] = True  # an inner wall with a door on the right
    navigable = navigable_cells_numpy(grid, CONFIG.world.agent_radius, CELL)
    goal = (40, 10)
    graph = nb.GridGraphs().graph(navigable)
    field = nb.dijkstra(graph, indices=goal[0] * grid.shape[1] + goal[1]).reshape(grid.shape) * CELL
    return nb.NumpyMultiON.from_scene(grid, start_position=[(8 + 0.5) * CELL, (8 + 0.5) * CELL], start_heading=0,
                                      goal_cells=[goal], goal_fields=field[None])


def test_env_step_map_is_ternary_and_grows():
    env = _room_env()
    env.reset(0)
    previous = env.global_map.copy()
    assert previous.max() > 0  # the first view is registered at reset
    for _ in range(10):
        info = env.step()
        assert not info["done"]
        assert set(np.unique(env.global_map)) <= {0, 1, 2}
        assert np.all(env.global_map >= previous)
        previous = env.global_map.copy()
    assert np.count_nonzero(previous) > 0
    # Occupied cells of the built map are obstacles of the ground truth (the mapper is exact).
    assert np.all(env.occupancy[previous == 2])
    assert np.all(~env.occupancy[previous == 1])


def test_time_numpy_step_reports_a_rate():
    env = _room_env()
    rate = nb.time_numpy_step(env.occupancy_bank, env.episodes, num_envs=2, num_steps=2, seed=0)
    assert rate > 0
    with pytest.raises(ValueError, match="num_envs"):
        nb.time_numpy_step(env.occupancy_bank, env.episodes, num_envs=0, num_steps=2, seed=0)
