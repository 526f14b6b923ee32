"""The MuJoCo-MJX bridge: wall-box merging, scene export, the ray cross-check and the MJX embodiment.

Merging and export are NumPy and always run; what needs mujoco skips cleanly without the ``mjx``
extra. MJX compiles slowly on the CPU (about 25 s per program), so the physics runs one tiny scene,
one compiled step and one short planner sweep.
"""

import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jaxcam import evaluate
from jaxcam.config import AgentConfig, CoreConfig, MjxConfig, WorldConfig
from jaxcam.mjx import ExportError, require, scene_mjcf, wall_boxes
from jaxcam.scenes import houseexpo
from jaxcam.sensors import cast_rays

SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _covered(boxes, shape):
    count = np.zeros(shape, np.int32)
    for row, col, rows, cols in boxes:
        count[row:row + rows, col:col + cols] += 1
    return count


@SETTINGS
@given(st.integers(1, 24), st.integers(1, 24), st.floats(0.0, 1.0), st.integers(0, 2**31 - 1))
def test_wall_boxes_cover_exactly_the_occupied_cells(height, width, density, seed):
    occupancy = np.random.default_rng(seed).random((height, width)) < density
    boxes = wall_boxes(occupancy)
    count = _covered(boxes, occupancy.shape)
    assert count.max(initial=0) <= 1  # no overlap
    np.testing.assert_array_equal(count == 1, occupancy)
    assert np.all(boxes[:, 2:] >= 1)


def test_houseexpo_walls_merge_into_few_boxes():
    for scene in houseexpo("test", WorldConfig())[:4]:
        boxes = wall_boxes(scene.occupancy)
        np.testing.assert_array_equal(_covered(boxes, scene.shape) == 1, scene.occupancy)
        assert len(boxes) <= max(4, scene.occupancy.sum() / 25)  # a few boxes for hundreds of cells


def test_a_scene_too_large_to_export_is_refused_at_once():
    chequer = (np.add.outer(np.arange(200), np.arange(200)) % 2).astype(bool)  # 20,000 one-cell boxes
    with pytest.raises(ExportError, match="max_boxes = 100"):
        wall_boxes(chequer, MjxConfig(max_boxes=100))
    with pytest.raises(ExportError, match="max_cells"):
        wall_boxes(chequer, MjxConfig(max_cells=1000))


def test_without_the_extra_the_error_names_the_install_command(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # importing it now fails, as where it is not installed
    with pytest.raises(ValueError, match=r"pip install jaxcam\[mjx\]"):
        require()
    assert evaluate.main(["--embodiment", "mjx", "--agents", "occant+fixed", "--no-progress"]) == 2
    error = capsys.readouterr().err.strip()
    assert "pip install jaxcam[mjx]" in error and len(error.splitlines()) == 1


def test_the_summary_reports_the_camera_energy_beside_the_motor_use():
    class Set:  # what summarise reads of an EpisodeSet
        num_episodes, num_goals = 2, 1

        def fingerprint(self):
            return "set"

    record = {name: np.array([0.0, 1.0], np.float32) for name in evaluate.METRICS}
    record |= {"camera_energy": np.array([2.0, 4.0], np.float32), "camera_return": np.zeros(2, np.float32),
               "episode_length": np.array([3, 3], np.int32)}
    curves = {"explored_area": np.zeros((2, 3)), "all_goals_seen": np.zeros((2, 3), bool)}
    summary = evaluate.summarise("occant+fixed", "houseexpo", "test", Set(), [0], 3, [record], [curves], 1.0)
    assert summary["camera_energy"] == 3.0 and summary["camera_energy_std"] == 0.0
    summary |= {"embodiment": "mjx", "noise": {}}
    assert "camera energy" in evaluate.one_line(summary)
    table = evaluate.markdown_table([summary])
    assert "camera energy (J)" in table and "| mjx | 3.00 ± 0.00 |" in table


# --------------------------------------------------------------------------- with mujoco

SLOTS = 128  # wall slots of the ray model: every scene of the ray test fits (one compile)


@pytest.fixture(scope="module")
def ray_setup():
    mujoco, mjx = pytest.importorskip("mujoco"), pytest.importorskip("mujoco.mjx")
    from jaxcam.mjx.embodiment import template_mjcf, with_walls

    core = CoreConfig()
    host = mujoco.MjModel.from_xml_string(template_mjcf(SLOTS, core.world, core.sensor, MjxConfig()))
    model = mjx.put_model(host, impl="jax")
    data = mjx.make_data(model, impl="jax")
    walls_only = (1, 0, 0, 0, 0, 0)

    @jax.jit
    def mjx_rays(centres, halves, origin, directions):
        walled = with_walls(model, centres, halves)
        posed = mjx.kinematics(walled, data)
        return jax.vmap(lambda vec: mjx.ray(walled, posed, origin, vec, geomgroup=walls_only)[0])(directions)

    return mujoco, mjx_rays, core


def _check_rays(ray_setup, scene, origin_cell, offsets, angles):
    from jaxcam.mjx.embodiment import pad_walls, scene_walls

    mujoco, mjx_rays, core = ray_setup
    cell, max_range = scene.cell_size, core.sensor.max_depth
    origin = (np.array(origin_cell[::-1], np.float64) + offsets) * cell  # (x, y) inside a free cell
    angles = np.asarray(angles, np.float32)
    expected = np.asarray(cast_rays(scene.occupancy, origin, angles, cell, max_range))
    point = np.array([origin[0], origin[1], core.sensor.camera_height])
    directions = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)

    def clipped(distance):
        return np.where((distance < 0) | (distance > max_range), max_range, distance)

    centres, halves = pad_walls(*scene_walls(scene.occupancy, cell, core.sensor, MjxConfig()), SLOTS)
    from_mjx = clipped(np.asarray(mjx_rays(centres, halves, jnp.asarray(point, jnp.float32),
                                           jnp.asarray(directions, jnp.float32))))
    # mujoco.mj_ray on the exported MJCF itself, goals included (group 1, left out of the rays).
    host = mujoco.MjModel.from_xml_string(scene_mjcf(scene, [origin + 0.5], [0]))
    host_data = mujoco.MjData(host)
    mujoco.mj_forward(host, host_data)
    geom = np.zeros(1, np.int32)
    from_mujoco = clipped(np.array([mujoco.mj_ray(host, host_data, point, direction.astype(np.float64),
                                                  np.array([1, 0, 0, 0, 0, 0], np.uint8), 1, -1, geom)
                                    for direction in directions]))
    np.testing.assert_allclose(from_mjx, expected, atol=cell)
    np.testing.assert_allclose(from_mujoco, expected, atol=cell)


@SETTINGS
@given(st.integers(0, 2**31 - 1), st.floats(0.05, 0.95), st.floats(0.05, 0.95),
       st.lists(st.floats(0.0, 2 * np.pi), min_size=4, max_size=4))
def test_cast_rays_equals_mjx_ray_and_mj_ray_on_random_scenes(ray_setup, seed, dx, dy, angles):
    rng = np.random.default_rng(seed)
    occupancy = rng.random((14, 14)) < 0.25
    free = np.argwhere(~occupancy)
    if len(free) == 0 or len(wall_boxes(occupancy)) + 4 > SLOTS:
        return
    scene = _GridScene(occupancy)
    _check_rays(ray_setup, scene, free[rng.integers(len(free))], np.array([dx, dy]), angles)


@settings(max_examples=6, deadline=None)
@given(st.integers(0, 5), st.integers(0, 2**31 - 1))
def test_cast_rays_equals_mjx_ray_and_mj_ray_on_houseexpo(ray_setup, index, seed):
    scene = _small_houseexpo()[index]
    rng = np.random.default_rng(seed)
    navigable = np.argwhere(scene.navigable)
    _check_rays(ray_setup, scene, navigable[rng.integers(len(navigable))], rng.uniform(0.05, 0.95, 2),
                rng.uniform(0, 2 * np.pi, 8))


class _GridScene:
    """What scene_mjcf reads of a Scene, for random grids that need no navigable cell."""

    def __init__(self, occupancy, cell_size=0.08):
        self.occupancy, self.cell_size, self.name = occupancy, cell_size, "random"
        self.shape = occupancy.shape


def _small_houseexpo():
    scenes = [s for s in houseexpo("test", WorldConfig()) if len(wall_boxes(s.occupancy)) + 4 <= SLOTS]
    return sorted(scenes, key=lambda s: s.occupancy.size)[:6]


ROOM = """
################
#..............#
#..............#
#.......#......#
#.......#......#
#..............#
################
"""


@pytest.fixture(scope="module")
def mjx_env(tiny_house):
    pytest.importorskip("mujoco.mjx")
    from jaxcam.env import EnvConfig, MultiON

    house = tiny_house(ROOM, scale=3, name="room", num_goals=1, min_leg_distance=0.6)
    env = MultiON(EnvConfig(episode=house.episode_config, embodiment="mjx", auto_reset=False, reward="camera"))
    params = house.params.replace(embodiment=env.embodiment.make_params(house.bank.occupancy, house.bank.cell_size))
    return env, params


def test_mjx_pose_comes_from_the_physics_and_the_camera_motor_costs_energy(mjx_env):
    from jaxcam.kinematics import FORWARD, KEEP, TURN_CAMERA_LEFT, TURN_LEFT, Pose

    env, params = mjx_env
    embodiment = env.embodiment
    occupancy = params.scenes.occupancy[0]
    move = jax.jit(lambda body, pose, action: embodiment.move(jax.random.PRNGKey(0), occupancy, 0, body, pose,
                                                             action[0], action[1], params.embodiment))
    # Face +x and drive into the east wall: the physics stops the sphere at the wall.
    pose = Pose.create([3.0, 0.76], 0, 0)
    body = embodiment.initial_body(pose, params.embodiment)
    flags = []
    for action in [(FORWARD, KEEP)] * 4 + [(TURN_LEFT, KEEP), (TURN_LEFT, TURN_CAMERA_LEFT)]:
        moved = move(body, pose, jnp.array(action))
        np.testing.assert_allclose(moved.pose.position, moved.body.qpos[:2])  # the pose is the physics'
        flags.append((bool(moved.collided), bool(moved.motor_moved),
                      float(moved.body.camera_energy - body.camera_energy)))
        body, pose = moved.body, moved.pose
    wall_x = 45 * 0.08  # the east wall's face
    assert abs(float(pose.position[0]) - (wall_x - 0.10)) < 0.01  # resting against it, radius 0.1 m
    assert [collided for collided, _, _ in flags[:4]] == [False, False, True, True]
    assert flags[4][1] and flags[4][2] > 0.1  # KEEP while the body turns: the motor counter-rotates
    assert not flags[5][1] and flags[5][2] < 0.01 * flags[4][2]  # camera turns with the body: the motor rests
    assert int(pose.body_heading) == 2 and int(pose.camera_heading) == 1
    assert embodiment.episode_info(body)["camera_energy"] == body.camera_energy


def test_mjx_servo_targets_carry_the_actuation_errors(mjx_env):
    from jaxcam.kinematics import FORWARD, KEEP, TURN_LEFT, Pose

    embodiment = mjx_env[0].embodiment
    pose = Pose.create([1.0, 1.0], 2, 2)
    body = embodiment.initial_body(pose, None)
    errors = jnp.array([0.02, 0.05])
    targets, length = embodiment.targets(body, pose, jnp.int32(FORWARD), jnp.int32(KEEP), errors)
    direction = np.radians(60.0) + 0.05
    np.testing.assert_allclose(targets[:2], [1.0 + 0.27 * np.cos(direction), 1.0 + 0.27 * np.sin(direction)],
                               atol=1e-6)
    assert float(length) == pytest.approx(0.27)
    targets, length = embodiment.targets(body, pose, jnp.int32(TURN_LEFT), jnp.int32(KEEP), errors)
    assert float(length) == 0.0 and float(targets[2]) == pytest.approx(np.radians(90.0) + 0.05)
    assert float(targets[3]) == pytest.approx(-np.radians(30.0))  # KEEP: the pan counter-rotates


def test_planner_agents_run_on_the_mjx_embodiment(mjx_env):
    from jaxcam.agents import PlannerCameraEnv

    env, params = mjx_env
    wrapped = PlannerCameraEnv(env, "fbe", AgentConfig())
    camera = evaluate.rule_camera("heuristic", wrapped.agent_config, 30.0)
    sweep = evaluate.make_sweep(wrapped, camera, 6)
    record, _ = sweep(params, jnp.arange(2, dtype=jnp.int32), jax.random.split(jax.random.PRNGKey(0), 2),
                      camera.params)
    assert set(record) >= {"spl", "motor_use", "camera_energy"}  # the motor's energy beside its use
    assert all(np.all(np.isfinite(np.asarray(value))) for value in record.values())
