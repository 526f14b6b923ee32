"""Actuation, depth and pose noise: off by default (nothing drawn), on with the configured scale."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxcam import kinematics, mapping, sensors
from jaxcam.config import CoreConfig, MapConfig, SensorConfig, WorldConfig
from jaxcam.embodiment import GridEmbodiment
from jaxcam.env import EnvConfig, MultiON
from jaxcam.registry import with_noise

SAMPLES = 4000  # draws per statistic: the std of a sample std is about 1.1 % of the scale

OPEN = np.zeros((40, 40), bool)


def test_noise_is_off_by_default():
    core = CoreConfig()
    assert not core.world.actuation_noise and core.sensor.depth_noise == 0 and core.map.pose_noise == 0


def test_grid_move_without_noise_is_step_pose():
    world = WorldConfig()
    embodiment = GridEmbodiment(world)
    pose = kinematics.Pose.create([1.0, 1.2], 1, 3)
    actions = jnp.array([(n, c) for n in range(3) for c in range(3)], jnp.int32)

    def both(action):
        moved = embodiment.move(jax.random.PRNGKey(7), OPEN, 0, (), pose, action[0], action[1], None)
        return (moved.pose, moved.collided, moved.motor_moved), kinematics.step_pose(OPEN, pose, action[0], action[1],
                                                                                     world)

    moved, expected = jax.jit(jax.vmap(both))(actions)
    for got, want in zip(jax.tree_util.tree_leaves(moved), jax.tree_util.tree_leaves(expected), strict=True):
        np.testing.assert_array_equal(got, want)


def test_actuation_errors_have_the_configured_scale():
    world = WorldConfig(forward_noise=0.03, turn_noise_degrees=5.0)
    pose = kinematics.Pose.create([1.6, 1.6], 2)
    keys = jax.random.split(jax.random.PRNGKey(0), SAMPLES)

    def forward(key):
        errors = kinematics.actuation_errors(key, world)
        return kinematics.step_pose(OPEN, pose, kinematics.FORWARD, kinematics.KEEP, world, errors)[0].position

    moves = np.asarray(jax.jit(jax.vmap(forward))(keys)) - np.asarray(pose.position)
    length_error = np.linalg.norm(moves, axis=1) - world.forward_step
    angle_error = np.arctan2(moves[:, 1], moves[:, 0]) - math.radians(60.0)
    # Clipping at 3 scales removes 0.27 % of the mass: the std shrinks by about 1.5 %.
    assert abs(length_error.mean()) < 0.003 and length_error.std() == pytest.approx(0.03, rel=0.06)
    assert abs(angle_error.mean()) < 0.005 and angle_error.std() == pytest.approx(math.radians(5.0), rel=0.06)


def test_actuation_noise_respects_walls():
    """A noisy FORWARD still never ends inside a wall: the longer segment is checked whole."""
    world = WorldConfig(forward_noise=0.08, turn_noise_degrees=10.0)
    occupancy = np.zeros((20, 20), bool)
    occupancy[:, 12:] = True  # a wall from x = 0.96 m
    pose = kinematics.Pose.create([0.6, 0.8], 0)

    def forward(key):
        new_pose, collided, _ = kinematics.step_pose(occupancy, pose, kinematics.FORWARD, kinematics.KEEP, world,
                                                     kinematics.actuation_errors(key, world))
        return kinematics.is_valid_position(occupancy, new_pose.position, world), collided

    valid, collided = jax.jit(jax.vmap(forward))(jax.random.split(jax.random.PRNGKey(1), 512))
    assert np.all(valid) and 0 < np.mean(collided) < 1


def test_depth_noise_has_the_configured_scale_and_spares_empty_readings():
    sensor = SensorConfig(depth_noise=0.05)
    depths = jnp.concatenate([jnp.full(SAMPLES, 2.0), jnp.full(64, sensor.max_depth)])
    noisy = np.asarray(sensors.noisy_depths(depths, jax.random.PRNGKey(2), sensor))
    assert noisy[:SAMPLES].std() == pytest.approx(0.05, rel=0.05) and abs(noisy[:SAMPLES].mean() - 2.0) < 0.005
    np.testing.assert_array_equal(noisy[SAMPLES:], sensor.max_depth)


def test_pose_noise_offsets_have_the_configured_scale():
    core = CoreConfig(map=MapConfig(pose_noise=0.2))
    offsets = np.asarray(jax.vmap(lambda key: mapping.registration_offset(key, core))(
        jax.random.split(jax.random.PRNGKey(3), SAMPLES)), np.float64) * core.world.cell_size
    # Rounding to cells adds cell^2 / 12 to the variance.
    expected = math.sqrt(0.2 ** 2 + core.world.cell_size ** 2 / 12)
    assert offsets.std(axis=0) == pytest.approx([expected, expected], rel=0.05)


ROOM = """
##################
#................#
#................#
#.......##.......#
#................#
##################
"""


@pytest.fixture(scope="module")
def room(tiny_house):
    house = tiny_house(ROOM, scale=3, name="room", num_goals=1, min_leg_distance=0.6)
    return house.params, house.episode_config


def _rollout(room, noise: dict, steps=6):
    params, episode_config = room
    env = MultiON(with_noise(EnvConfig(episode=episode_config, auto_reset=False), noise))
    actions = jnp.array([[kinematics.FORWARD, kinematics.TURN_CAMERA_LEFT]] * steps, jnp.int32)

    def run(key):
        _, state = env.reset_to_episode(key, params, 0)

        def body(state, inputs):
            step_key, action = inputs
            _, state, _, _, _, _ = env.step(step_key, state, action, params)
            return state, (state.pose.position, state.global_map)

        return jax.lax.scan(body, state, (jax.random.split(key, steps), actions))[1]

    return jax.tree_util.tree_map(np.asarray, jax.jit(run)(jax.random.PRNGKey(4)))


def test_each_noise_changes_what_it_should(room):
    zeros = {"forward_noise": 0.0, "turn_noise_degrees": 0.0, "depth_noise": 0.0, "pose_noise": 0.0}
    assert with_noise(EnvConfig(), zeros) == EnvConfig()  # zeros are the defaults: the same compiled step
    positions, maps = _rollout(room, {})
    moved, moved_maps = _rollout(room, {"forward_noise": 0.03, "turn_noise_degrees": 5.0})
    assert not np.allclose(moved, positions)
    depth_positions, depth_maps = _rollout(room, {"depth_noise": 0.1})
    np.testing.assert_array_equal(depth_positions, positions)  # sensing noise does not move the agent
    assert not np.array_equal(depth_maps, maps)
    pose_positions, pose_maps = _rollout(room, {"pose_noise": 0.2})
    np.testing.assert_array_equal(pose_positions, positions)
    assert not np.array_equal(pose_maps, maps)


def test_noise_fields_refuse_bad_values():
    with pytest.raises(ValueError, match="forward_noise"):
        WorldConfig(forward_noise=-0.1).validate()
    with pytest.raises(ValueError, match="turn_noise_degrees"):
        WorldConfig(turn_noise_degrees=20.0).validate()
    with pytest.raises(ValueError, match="depth_noise"):
        dataclasses.replace(SensorConfig(), depth_noise=-1.0).validate()
    with pytest.raises(ValueError, match="pose_noise"):
        MapConfig(pose_noise=-1.0).validate()
