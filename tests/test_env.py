"""The MultiON environment: gymnax-style API, episode rules, auto-reset and retracing."""

import dataclasses
import functools

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxcam import episodes, kinematics
from jaxcam.config import EpisodeConfig, heading_radians
from jaxcam.env import EnvConfig, MultiON
from jaxcam.scenes import from_ascii, make_bank

ROOMS = """
##############################
#............#...............#
#............#...............#
#............#...............#
#............................#
#............................#
#............#...............#
#............#...............#
#............#######..########
#............#...............#
#............#...............#
#............................#
#............#...............#
#............#...............#
##############################
"""


@pytest.fixture(scope="module")
def rooms(tiny_house):
    """``rooms(num_goals=2)``: (params, episode config, episode set) of 8 episodes on ROOMS, each grid cell
    of the plan 3 x 3 cells (rooms a few metres wide), sampled once per goal count."""

    @functools.cache
    def of(num_goals=2):
        house = tiny_house(ROOMS, scale=3, name="rooms", num_episodes=8, num_goals=num_goals, min_leg_distance=0.6)
        return house.params, house.episode_config, house.episode_set

    return of


@pytest.fixture(scope="module")
def setting(rooms):
    params, episode_config, episode_set = rooms()
    env = MultiON(EnvConfig(episode=episode_config, observe_rgbd=True, observe_object_map=True))
    return env, params, episode_set


@pytest.fixture(scope="module")
def jitted_step(setting):
    """One compiled step shared by the tests that need it (each compile costs seconds on the CPU)."""
    return jax.jit(setting[0].step)


def test_spaces_contain_observations_and_actions(setting, jitted_step):
    env, params, _ = setting
    observation, state = jax.jit(env.reset)(jax.random.PRNGKey(0), params)
    space = env.observation_space(params)
    assert bool(space.contains(observation))
    assert observation["map"].shape == (50, 50) and observation["map"].dtype == jnp.uint8
    assert observation["rgb"].shape == (64, 64, 3) and observation["depth"].dtype == jnp.float32
    assert bool(env.action_space(params).contains(env.action_space(params).sample(jax.random.PRNGKey(1))))
    for index in range(5):
        action = env.action_space(params).sample(jax.random.PRNGKey(index))
        observation, state, reward, terminated, truncated, info = jitted_step(jax.random.PRNGKey(10 + index), state,
                                                                              action, params)
        assert bool(space.contains(observation))
        assert reward.shape == () and terminated.dtype == jnp.bool_ and truncated.dtype == jnp.bool_
        assert np.isfinite(float(reward)) and np.isfinite(float(info["camera_reward"]))
        np.testing.assert_allclose(float(reward), float(info["camera_reward"] + info["navigation_reward"]),
                                   rtol=1e-5, atol=1e-5)


def test_step_traces_once(setting):
    env, params, _ = setting

    @jax.jit
    @chex.assert_max_traces(n=1)
    def step(key, state, action, params):
        return env.step(key, state, action, params)

    _, state = jax.jit(env.reset)(jax.random.PRNGKey(0), params)  # eager, the reset alone took ~25 s on the CPU
    for index in range(3):
        step(jax.random.PRNGKey(index), state, jnp.array([index % 3, 0], jnp.int32), params)
    # New reward scales are traced params: no recompilation.
    step(jax.random.PRNGKey(9), state, jnp.array([0, 0], jnp.int32), params.replace(turn_penalty=0.0))


def test_vmapped_step_equals_per_env(setting, jitted_step):
    env, params, _ = setting
    keys = jax.random.split(jax.random.PRNGKey(3), 4)
    # Jitted, as users run it (eager, op by op, this test took a minute on the CPU).
    _, states = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(keys, params)
    actions = jnp.array([[0, 0], [1, 2], [2, 1], [0, 1]], jnp.int32)
    batched = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))(keys, states, actions, params)
    for index in range(4):
        state = jax.tree_util.tree_map(lambda x, i=index: x[i], states)
        single = jitted_step(keys[index], state, actions[index], params)
        chex.assert_trees_all_close(jax.tree_util.tree_map(lambda x, i=index: x[i], batched), single, atol=1e-5)


def test_found_switches_goal_and_finishing_terminates(rooms):
    params, episode_config, _ = rooms(num_goals=2)
    env = MultiON(EnvConfig(episode=episode_config, auto_reset=False))
    _, state = jax.jit(env.reset_to_episode)(jax.random.PRNGKey(0), params, 0)
    step = jax.jit(env.step)
    goals = kinematics.cell_centres(params.episodes.goal_cells[0], params.scenes.cell_size)
    # Teleport next to goal 1: the move (a turn) is scored at the new pose.
    state = state.replace(pose=state.pose.replace(position=goals[0]))
    _, state, reward, terminated, truncated, info = step(jax.random.PRNGKey(1), state,
                                                         jnp.array([kinematics.TURN_LEFT, 0]), params)
    assert bool(info["found"]) and int(state.goal_index) == 1 and not bool(terminated)
    assert float(info["navigation_reward"]) > 2.9
    state = state.replace(pose=state.pose.replace(position=goals[1]))
    _, state, reward, terminated, truncated, info = step(jax.random.PRNGKey(2), state,
                                                         jnp.array([kinematics.TURN_LEFT, 0]), params)
    assert bool(terminated) and not bool(truncated)
    assert float(info["success"]) == 1.0 and float(info["progress"]) == 1.0
    assert float(info["navigation_reward"]) > 5.9


def test_budget_truncates_and_auto_reset_starts_a_fresh_episode(rooms):
    params, episode_config, _ = rooms(num_goals=1)
    env = MultiON(EnvConfig(episode=episode_config))
    _, state = jax.jit(env.reset_to_episode)(jax.random.PRNGKey(0), params, 0)
    state = state.replace(time=jnp.int32(env.config.core.world.step_budget - 1))
    _, new_state, _, terminated, truncated, info = jax.jit(env.step)(jax.random.PRNGKey(1), state,
                                                                     jnp.array([kinematics.TURN_LEFT, 0]), params)
    assert bool(truncated) and not bool(terminated)
    assert int(new_state.time) == 0 and int(new_state.goal_index) == 0
    assert float(new_state.path_length) == 0.0
    assert float(info["success"]) == 0.0
    # The fresh episode's map holds only its first view.
    assert 0 < float(new_state.explored_area) < float(state.explored_area) + 100


def test_saved_episode_set_reloads_identically(tmp_path, rooms):
    _, _, episode_set = rooms()
    path = episode_set.save(tmp_path / "set.npz")
    loaded = episodes.EpisodeSet.load(path)
    assert loaded.fingerprint() == episode_set.fingerprint()
    for name in ("scene_index", "start_position", "start_heading", "goal_cells", "goal_colors", "leg_distances"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(episode_set, name))
    assert loaded.scene_names == episode_set.scene_names and loaded.grid_shape == episode_set.grid_shape


def test_episode_set_for_another_setting_is_refused(tmp_path, rooms):
    _, _, episode_set = rooms(num_goals=2)
    with pytest.raises(ValueError, match="2 goals"):
        episode_set.check_compatible(3, episode_set.grid_shape, episode_set.cell_size)
    with pytest.raises(ValueError, match="grid"):
        episode_set.check_compatible(2, (10, 10), episode_set.cell_size)
    (tmp_path / "bad.npz").write_bytes(b"not an episode set")
    with pytest.raises(ValueError, match="not a jaxcam episode set"):
        episodes.EpisodeSet.load(tmp_path / "bad.npz")


def test_episodes_obey_the_leg_rule(rooms):
    params, episode_config, episode_set = rooms(num_goals=2)
    legs = episode_set.leg_distances
    assert np.all(legs >= episode_config.min_leg_distance) and np.all(legs <= episode_config.max_leg_distance)
    navigable = np.asarray(params.scenes.navigable[0])
    for cells in episode_set.goal_cells:
        assert navigable[cells[:, 0], cells[:, 1]].all()
    assert all(len(set(colors)) == len(colors) for colors in episode_set.goal_colors.tolist())


def test_a_set_smaller_than_a_chunk_holds_the_episodes_of_whole_chunks():
    # Scenes are used in turn and two of the three are too small for any episode, so a chunk of 12 candidates
    # holds at most 4 valid ones: 5 episodes (drawn in blocks of 6) need a second chunk, 3 (blocks of 3) do
    # not. 12 episodes are drawn as whole chunks. The smaller sets must be the larger one's first episodes.
    rooms = "\n".join("".join(cell * 3 for cell in line) for line in ROOMS.strip().splitlines() for _ in range(3))
    tiny = "\n".join(["#" * 8] + ["#" + "." * 6 + "#"] * 3 + ["#" * 8])
    bank = make_bank([from_ascii(rooms, name="rooms"), from_ascii(tiny, name="tiny"), from_ascii(tiny, name="tiny-2")])
    config = EpisodeConfig(num_goals=2, min_leg_distance=0.6)
    assert [episodes._block_size(12, count) for count in (3, 5, 12, 40)] == [3, 6, 12, 12]
    whole, whole_fields = episodes.sample_episodes(bank.navigable, bank.cell_size, 12, 3, config, chunk_size=12)
    assert set(whole.scene_index.tolist()) == {0}
    for count in (3, 5):
        part, part_fields = episodes.sample_episodes(bank.navigable, bank.cell_size, count, 3, config, chunk_size=12)
        for name in ("scene_index", "start_position", "start_heading", "goal_cells", "goal_colors", "leg_distances"):
            np.testing.assert_array_equal(getattr(part, name), getattr(whole, name)[:count], err_msg=name)
        np.testing.assert_array_equal(part_fields, whole_fields[:count])


def test_impossible_episode_rule_is_a_clear_error():
    tiny = "\n".join(["#" * 12] + ["#" + "." * 10 + "#"] * 6 + ["#" * 12])
    bank = make_bank([from_ascii(tiny, name="tiny")])
    with pytest.raises(ValueError, match="too small"):
        episodes.sample_episodes(bank.navigable, bank.cell_size, 4, 0, EpisodeConfig(num_goals=3), chunk_size=4)


def _after_opening(env, state):
    """The state as if the episode's opening turns (``EpisodeConfig.opening_turns``) were over, so
    that the next step takes the test's action."""
    return state.replace(time=jnp.int32(env.config.episode.opening_turns))


def _turning_in_place(env, params, target_degrees_from_camera: float):
    """A state after the opening whose heuristic target is a world point ``target_degrees_from_camera``
    left of the camera."""
    _, state = jax.jit(env.reset_to_episode)(jax.random.PRNGKey(0), params, 0)
    state = _after_opening(env, state)
    radius = env.config.core.heuristic.radius
    camera = float(heading_radians(state.pose.camera_heading, env.config.core.world))
    angle = camera + np.radians(target_degrees_from_camera)
    target = state.pose.position + radius * jnp.array([np.cos(angle), np.sin(angle)], jnp.float32)
    return state.replace(heuristic=state.heuristic.replace(target_point=target),
                         angle_to_heuristic=jnp.float32(np.radians(abs(target_degrees_from_camera))))


def test_camera_turn_toward_the_target_earns_alpha_times_the_turn(setting, jitted_step):
    env, params, _ = setting
    alpha = float(params.heuristic_scale)
    for target in (30.0, 90.0, -150.0):
        state = _turning_in_place(env, params, target)
        # Body and camera turn together (the motor does not move) toward the target's side.
        action = (jnp.array([kinematics.TURN_LEFT, kinematics.TURN_CAMERA_LEFT]) if target > 0
                  else jnp.array([kinematics.TURN_RIGHT, kinematics.TURN_CAMERA_RIGHT]))
        _, _, _, _, _, info = jitted_step(jax.random.PRNGKey(1), state, action.astype(jnp.int32), params)
        assert not bool(info["motor_moved"])
        np.testing.assert_allclose(float(info["heuristic_reward"]), alpha * np.pi / 6, rtol=1e-4)
        np.testing.assert_allclose(float(info["camera_reward"]), float(info["heuristic_reward"] + info["area_reward"]),
                                   rtol=1e-5, atol=1e-5)
    # Away from the target: the same amount, negative.
    state = _turning_in_place(env, params, 90.0)
    action = jnp.array([kinematics.TURN_RIGHT, kinematics.TURN_CAMERA_RIGHT], jnp.int32)
    _, _, _, _, _, info = jitted_step(jax.random.PRNGKey(1), state, action, params)
    np.testing.assert_allclose(float(info["heuristic_reward"]), -alpha * np.pi / 6, rtol=1e-4)


def test_still_camera_earns_nothing_from_the_heuristic_term_when_its_target_changes(setting, jitted_step):
    env, params, _ = setting
    state = _turning_in_place(env, params, 120.0)
    keep = kinematics.KEEP
    for index, body in enumerate((kinematics.TURN_LEFT, kinematics.TURN_RIGHT, kinematics.TURN_LEFT)):
        previous_target = state.heuristic.target_point
        # The body turns in place, the camera keeps its world heading: the camera does not move.
        _, state, _, _, _, info = jitted_step(jax.random.PRNGKey(index), state, jnp.array([body, keep], jnp.int32),
                                              params)
        assert bool(info["motor_moved"])
        assert float(info["heuristic_reward"]) == pytest.approx(0.0, abs=1e-5)
        if index == 0:
            # The step's own target was fixed before it; the next one is the heuristic's new pick.
            assert not np.allclose(np.asarray(previous_target), np.asarray(state.heuristic.target_point))


def test_agent_found_rule_needs_the_call_and_a_wrong_call_fails_the_episode(rooms):
    params, episode_config, _ = rooms(num_goals=2)
    env = MultiON(EnvConfig(episode=dataclasses.replace(episode_config, found_rule="agent"), auto_reset=False))
    assert env.num_actions == (4, 3)
    _, start = jax.jit(env.reset_to_episode)(jax.random.PRNGKey(0), params, 0)
    start = _after_opening(env, start)
    step = jax.jit(env.step)
    goals = kinematics.cell_centres(params.episodes.goal_cells[0], params.scenes.cell_size)
    near_goal = start.replace(pose=start.pose.replace(position=goals[0]))
    # Next to the goal without the call: nothing is found.
    _, state, _, terminated, _, info = step(jax.random.PRNGKey(1), near_goal, jnp.array([kinematics.TURN_LEFT, 0]),
                                            params)
    assert not bool(info["found"]) and int(state.goal_index) == 0 and not bool(terminated)
    # The call there finds it; the body does not move on a FOUND step.
    call = jnp.array([kinematics.CALL_FOUND, 0], jnp.int32)
    _, state, _, terminated, _, info = step(jax.random.PRNGKey(2), near_goal, call, params)
    assert bool(info["found"]) and int(state.goal_index) == 1 and not bool(terminated)
    np.testing.assert_array_equal(np.asarray(state.pose.position), np.asarray(near_goal.pose.position))
    assert int(state.pose.body_heading) == int(near_goal.pose.body_heading)
    # A call far from the goal ends the episode as a failure.
    far = float(start.goal_distance) > env.config.episode.found_distance
    assert far
    _, state, _, terminated, truncated, info = step(jax.random.PRNGKey(3), start, call, params)
    assert bool(terminated) and not bool(truncated) and bool(info["false_found"])
    assert float(info["success"]) == 0.0 and float(info["progress"]) == 0.0


def test_each_episode_opens_with_three_left_turns_of_body_and_camera(setting, jitted_step):
    """The reference's opening (``EpisodeConfig.opening_turns``): whatever the agent chose, the
    first 3 steps turn body and camera LEFT together (the motor stays); then the agent acts."""
    env, params, _ = setting
    assert env.config.episode.opening_turns == 3
    _, state = jax.jit(env.reset_to_episode)(jax.random.PRNGKey(0), params, 0)
    heading = int(state.pose.body_heading)
    chosen = jnp.array([kinematics.FORWARD, kinematics.TURN_CAMERA_RIGHT], jnp.int32)
    for step in range(1, 4):
        _, state, _, _, _, info = jitted_step(jax.random.PRNGKey(step), state, chosen, params)
        assert int(state.pose.body_heading) == (heading + step) % 12
        assert int(kinematics.relative_camera_heading(state.pose, env.config.core.world)) == 0
        assert not bool(info["motor_moved"])
        np.testing.assert_array_equal(np.asarray(state.previous_action), [kinematics.TURN_LEFT,
                                                                          kinematics.TURN_CAMERA_LEFT])
    _, state, _, _, _, info = jitted_step(jax.random.PRNGKey(4), state, chosen, params)
    assert bool(info["motor_moved"]) and int(state.pose.body_heading) == (heading + 3) % 12
    # With no opening the agent's first action is taken.
    no_opening = MultiON(dataclasses.replace(env.config, episode=dataclasses.replace(env.config.episode,
                                                                                     opening_turns=0)))
    _, state = jax.jit(no_opening.reset_to_episode)(jax.random.PRNGKey(0), params, 0)
    _, state, _, _, _, info = jax.jit(no_opening.step)(jax.random.PRNGKey(1), state, chosen, params)
    assert bool(info["motor_moved"]) and int(state.pose.body_heading) == heading


def test_box_origins_cover_every_change_of_the_map_for_each_camera(rooms):
    """``box_origins`` names the box of every camera the step mapped (four with the four-camera rig):
    the map changed nowhere else (the incremental planner derives its masks there only)."""
    from jaxcam import mapping

    params, episode_config, _ = rooms()
    for four in (False, True):
        env = MultiON(EnvConfig(episode=episode_config, four_cameras=four))
        _, state = jax.jit(env.reset)(jax.random.PRNGKey(1), params)
        step = jax.jit(env.step)
        for index in range(4):
            previous = np.asarray(state.global_map)
            action = jnp.array([kinematics.FORWARD, kinematics.TURN_CAMERA_LEFT], jnp.int32)
            _, state, *_ = step(jax.random.PRNGKey(index), state, action, params)
            origins = np.asarray(env.box_origins(state))
            assert origins.shape == (4 if four else 1, 2)
            rows, cols = mapping.box_shape(env.config.core)
            inside = np.zeros(previous.shape, bool)
            for row, col in origins:
                inside[row: row + rows, col: col + cols] = True
            changed = np.asarray(state.global_map) != previous
            assert not (changed & ~inside).any()
