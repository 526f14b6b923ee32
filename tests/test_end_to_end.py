"""End-to-end agents (DD-PPO, MultiON and their cameras): networks, the four-camera rig and short trainings."""

import dataclasses
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxcam import episodes, sensors
from jaxcam.agents import Agent
from jaxcam.agents.end_to_end import (
    END_TO_END_CAMERAS,
    VARIANTS,
    EndToEndConfig,
    EndToEndEnv,
    end_to_end_policy,
    env_config,
    make_network,
    observation_template,
    parameter_template,
)
from jaxcam.agents.networks import ExpoConfig, count_parameters
from jaxcam.env import EnvParams, MultiON
from jaxcam.kinematics import cell_centres
from jaxcam.ppo import PPOConfig, make_trainer

# A corridor 9.6 m long: goals 3.5 to 6 m away need 8 or more FORWARD steps toward them, which a
# random policy rarely strings together within the short training episodes.
ROOM = """
########################################
#......................................#
#......................................#
#......................................#
########################################
"""
IMAGE = 36  # the smallest image the RGB-D CNN's kernels take
TINY_NETWORK = EndToEndConfig(rgbd_channels=(4, 4, 4), rgbd_features=8, goal_embedding_size=4, action_embedding_size=4,
                              object_embedding_size=2, object_map_features=8, image_size=IMAGE)
TINY_CAMERA = ExpoConfig(hidden_size=6, map_channels=(2, 2, 2), map_features=8, embedding_size=3)


@pytest.fixture(scope="module")
def params(tiny_house):
    house = tiny_house(ROOM, scale=3, name="room", num_episodes=8, num_goals=1, min_leg_distance=3.5,
                       max_leg_distance=6.0)
    bank, episode_set, fields = house.bank, house.episode_set, house.fields
    # Every episode starts facing its goal down the corridor: FORWARD then earns about 0.25 a step and a
    # random policy little, so a few thousand frames of PPO show whether a variant learns at all.
    goal = cell_centres(episode_set.goal_cells[:, 0], bank.cell_size)
    toward = np.where(goal[:, 0] > episode_set.start_position[:, 0], 0, 6).astype(np.int32)
    episode_set = dataclasses.replace(episode_set, start_heading=toward)
    return EnvParams(scenes=bank, episodes=episodes.make_bank(episode_set, fields))


def _env(navigation, camera, step_budget=None, opening_turns=None):
    config = env_config(navigation, camera, TINY_NETWORK, num_goals=1)
    if step_budget is not None:
        world = dataclasses.replace(config.core.world, step_budget=step_budget)
        config = config.replace(core=config.core.replace(world=world))
    if opening_turns is not None:
        config = config.replace(episode=dataclasses.replace(config.episode, opening_turns=opening_turns))
    return MultiON(config)


# ------------------------------------------------------------------ parameter counts by hand
def _conv(kernel, inputs, outputs):
    return kernel * kernel * inputs * outputs + outputs


def _dense(inputs, outputs):
    return inputs * outputs + outputs


def _gru(inputs, hidden):
    return 3 * (inputs * hidden + hidden) + 3 * hidden * hidden + hidden  # flax: no bias on hr, hz


def _map_cnn(embeddings, embedding_size, features, crop=50):
    channels = TINY_CAMERA.map_channels
    side = ((crop - 4) // 2 + 1 - 3 + 1) - 2 + 1  # 4x4 s2, 3x3 s1, 2x2 s1 (valid): 50 -> 24 -> 22 -> 21
    return (sum(count * embedding_size for count in embeddings) + _conv(4, len(embeddings) * embedding_size,
                                                                        channels[0])
            + _conv(3, channels[0], channels[1]) + _conv(2, channels[1], channels[2])
            + _dense(side * side * channels[2], features))


def expected_parameters(navigation, camera):
    n, c = TINY_NETWORK, TINY_CAMERA
    hidden = c.hidden_size
    side = ((IMAGE - 8) // 4 + 1 - 4) // 2 + 1 - 3 + 1  # 36 -> 8 -> 3 -> 1
    rgbd = (_conv(8, 4, 4) + _conv(4, 4, 4) + _conv(3, 4, 4) + _dense(side * side * 4, n.rgbd_features))
    total = rgbd + 8 * n.goal_embedding_size + 3 * n.action_embedding_size
    views = 4 if camera == "four" else 1
    inputs = views * n.rgbd_features + n.goal_embedding_size + n.action_embedding_size
    joint_camera_inputs = camera in ("expo", "enhanced")
    if navigation == "multion" and joint_camera_inputs:
        total += _map_cnn((4, 9), n.object_embedding_size, n.object_map_features)
        inputs += n.object_map_features
    elif navigation == "multion":
        total += _map_cnn((9,), n.object_embedding_size, n.object_map_features)
        inputs += n.object_map_features
    elif joint_camera_inputs:
        total += _map_cnn((4,), c.map_embedding_size, c.map_features)
        inputs += c.map_features
    if joint_camera_inputs:
        total += 36 * c.embedding_size + 3 * c.embedding_size
        inputs += 2 * c.embedding_size
    total += _gru(inputs, hidden) + _dense(hidden, 3) + _dense(hidden, 1)
    if camera in ("naive", "expo"):
        total += _dense(hidden, 3)
    if camera == "separated":
        total += (_map_cnn((4,), c.map_embedding_size, c.map_features) + 36 * c.embedding_size + 3 * c.embedding_size
                  + _gru(c.map_features + 2 * c.embedding_size, hidden) + _dense(hidden, 3) + _dense(hidden, 1))
    return total


@pytest.mark.parametrize("navigation", ["ddppo", "multion"])
@pytest.mark.parametrize("camera", END_TO_END_CAMERAS)
def test_network_shapes_and_parameter_counts(params, navigation, camera):
    env = _env(navigation, camera)
    network = make_network(navigation, camera, TINY_NETWORK, TINY_CAMERA, env)
    template = parameter_template(network)
    assert count_parameters(template) == expected_parameters(navigation, camera)
    observation = observation_template(env, batch_size=2)
    hidden = network.initialize_hidden(2)
    new_hidden, logits, value = jax.eval_shape(network.apply, template, hidden, observation, jnp.ones(2, bool))
    assert new_hidden.shape == (2, TINY_CAMERA.hidden_size * (2 if camera == "separated" else 1))
    assert value.shape == (2,)
    if VARIANTS[camera].camera_head:
        assert [head.shape for head in logits] == [(2, 3), (2, 3)]
    else:
        assert logits.shape == (2, 3)


@pytest.mark.parametrize("camera", [pytest.param("naive", marks=pytest.mark.slow), "expo",
                                    pytest.param("separated", marks=pytest.mark.slow)])
def test_the_camera_head_sees_the_camera_inputs_only_with_expo(params, camera):
    env = _env("ddppo", camera)
    network = make_network("ddppo", camera, TINY_NETWORK, TINY_CAMERA, env)
    observation, _ = jax.jit(jax.vmap(EndToEndEnv(env, camera).reset, in_axes=(0, None)))(jax.random.split(
        jax.random.PRNGKey(0), 2), params)
    hidden = network.initialize_hidden(2)
    weights = jax.jit(network.init)(jax.random.PRNGKey(1), hidden, observation, jnp.ones(2, bool))
    changed = dict(observation, map=(observation["map"] + 1) % 3,
                   heuristic_direction=(observation["heuristic_direction"] + 9) % 36)
    apply = jax.jit(network.apply)
    _, (navigation, camera_logits), _ = apply(weights, hidden, observation, jnp.ones(2, bool))
    _, (navigation_changed, camera_changed), _ = apply(weights, hidden, changed, jnp.ones(2, bool))
    camera_difference = float(jnp.abs(camera_logits - camera_changed).max())
    navigation_difference = float(jnp.abs(navigation - navigation_changed).max())
    if camera == "naive":
        assert camera_difference == 0.0 and navigation_difference == 0.0
    else:
        assert camera_difference > 1e-6
    if camera == "separated":  # two networks: the navigation one never sees the camera inputs
        assert navigation_difference == 0.0


@pytest.mark.slow
def test_four_cameras_render_the_four_single_camera_views_and_map_them_all(params):
    four = _env("ddppo", "four")
    single = _env("ddppo", "fixed")
    key = jax.random.PRNGKey(3)
    observation, state = jax.jit(four.reset_to_episode)(key, params, 2)
    _, single_state = jax.jit(single.reset_to_episode)(key, params, 2)
    sense = jax.jit(single._sense)
    episode = state.episode_index
    occupancy = params.scenes.occupancy[params.episodes.scene_index[episode]]
    goals = cell_centres(params.episodes.goal_cells[episode], four.config.core.world.cell_size)
    colors = params.episodes.goal_colors[episode]
    maps, seen = [], []
    for index, degrees in enumerate((0, 90, 180, 270)):
        steps = degrees // 30
        pose = single_state.pose.replace(camera_heading=(single_state.pose.camera_heading + steps) % 12)
        rgb, depth = sensors.render_rgbd(occupancy, pose, goals, colors, jnp.ones(1, bool), single.config.core)
        np.testing.assert_array_equal(observation["rgb"][index], rgb)
        # Fused into the jitted reset, the depth may differ from the op-by-op render in its last bits.
        np.testing.assert_allclose(observation["depth"][index], depth, rtol=1e-6, atol=1e-6)
        turned = sense(single_state.replace(pose=pose, global_map=jnp.zeros_like(single_state.global_map),
                                            goals_seen=jnp.zeros_like(single_state.goals_seen)), params, key)
        maps.append(np.asarray(turned.global_map))
        seen.append(np.asarray(turned.goals_seen))
    # The depth mapper registers by scatter-max, so the rig's map is the cell-wise max of its four views'.
    np.testing.assert_array_equal(state.global_map, np.max(maps, axis=0))
    np.testing.assert_array_equal(state.goals_seen, np.any(seen, axis=0))
    assert (np.asarray(state.global_map) > 0).sum() > (np.asarray(single_state.global_map) > 0).sum()


def test_a_one_head_agent_keeps_its_camera_locked_to_the_body(params):
    env = _env("ddppo", "fixed")
    wrapped = EndToEndEnv(env, "fixed")
    _, state = jax.jit(wrapped.reset_to_episode)(jax.random.PRNGKey(0), params, 0)
    step = jax.jit(wrapped.step)
    for action in (1, 1, 0, 2):
        _, state, _, _, _, info = step(jax.random.PRNGKey(action), state, jnp.int32(action), params)
        assert not bool(info["motor_moved"])
        assert int(state.env.pose.camera_heading) == int(state.env.pose.body_heading)


# Every variant learns in the corridor. Each costs 20-60 s on 2 CPU cores, nearly all of it compilation, so
# the default run trains the plain agent and the joint EXPO policy (two heads, camera inputs, object map,
# the summed reward) and JAXCAM_ALL_VARIANTS=1 trains every variant.
ALL_VARIANTS = bool(os.environ.get("JAXCAM_ALL_VARIANTS"))
TRAINED = [("ddppo", "fixed"), ("multion", "expo")] + [
    pytest.param(navigation, camera, marks=pytest.mark.skipif(not ALL_VARIANTS, reason="JAXCAM_ALL_VARIANTS=1 "
                                                                                       "trains every variant"))
    for navigation, camera in (("multion", "fixed"), ("ddppo", "naive"), ("ddppo", "expo"), ("ddppo", "separated"),
                               ("ddppo", "four"), ("multion", "enhanced"))]


@pytest.mark.slow
@pytest.mark.parametrize(("navigation", "camera"), TRAINED)
def test_a_short_training_improves_the_return(params, navigation, camera):
    # No opening turns: they would face the body away from the corridor on 3 of the 32 steps, and always-FORWARD
    # (what the test's margin is sized for) would no longer pay.
    env = _env(navigation, camera, step_budget=32, opening_turns=0)
    wrapped = EndToEndEnv(env, camera)
    network = make_network(navigation, camera, TINY_NETWORK, TINY_CAMERA, env)
    # A learning rate 40 times the paper's and normalised advantages: learning shows within 80 updates.
    ppo = PPOConfig(num_envs=8, num_steps=32, total_frames=8 * 32 * 80, num_minibatches=2, update_epochs=2,
                    learning_rate=1e-2, learning_rate_decay_updates=0, normalize_advantages=True)
    if VARIANTS[camera].reward == "joint":
        # The camera reward's heuristic and area terms (+-5 a step) hide 40 updates of learning in their noise
        # (measured: ddppo + expo's mean reward did not move); the turn penalty stays, so the camera head still
        # has its own term to learn (leave the motor still), beside the navigation reward.
        params = params.replace(heuristic_scale=0.0, area_scale=0.0)
    trainer = make_trainer(ppo, wrapped, params, network)
    state = trainer.init(jax.random.PRNGKey(0))
    rewards = []
    for _ in range(ppo.num_updates):
        state, metrics = trainer.update(state)
        rewards.append(float(metrics["mean_reward"]))
    first, last = np.mean(rewards[:5]), np.mean(rewards[-5:])
    # The policy that always goes FORWARD earns about 0.66 a step here, the untrained one about 0.02 (and, with
    # the turn penalty, -0.66 for a random camera).
    assert last > first + 0.1, (navigation, camera, np.round(rewards, 2).tolist())


def test_the_evaluation_policy_gives_the_env_its_action(params):
    for camera in ("expo",):  # two heads: the action is the pair
        env = _env("multion", camera)
        wrapped = EndToEndEnv(env, camera)
        network = make_network("multion", camera, TINY_NETWORK, TINY_CAMERA, env)
        observation, state = jax.jit(wrapped.reset_to_episode)(jax.random.PRNGKey(0), params, 0)
        weights = jax.jit(network.init)(jax.random.PRNGKey(1), network.initialize_hidden(1),
                               jax.tree_util.tree_map(lambda leaf: leaf[None], observation), jnp.ones(1, bool))
        policy = end_to_end_policy(network, weights)
        action, hidden = jax.jit(policy.act)(weights, observation, policy.init(), jax.random.PRNGKey(2))
        assert action.shape == (2,)
        assert hidden.shape == (TINY_CAMERA.hidden_size,)
        jax.eval_shape(wrapped.step, jax.random.PRNGKey(3), state, action, params)


def test_agent_names_of_the_end_to_end_family():
    assert Agent.parse("multion+expo").end_to_end and Agent.parse("ddppo+fixed").learned
    assert Agent.parse("occant+four").rule_camera == "fixed" and not Agent.parse("occant+four").learned
    with pytest.raises(ValueError, match="separated"):
        Agent.parse("ddppo+heuristic")
    with pytest.raises(ValueError, match="naive"):
        Agent.parse("occant+naive")


def test_a_too_small_image_is_refused_by_name():
    from jaxcam.training import TrainConfig

    with pytest.raises(ValueError, match="--image-size 20 is too small.*at least 36"):
        TrainConfig.flat(agent="ddppo+fixed", image_size=20).validate()
    TrainConfig.flat(agent="multion+expo", image_size=36).validate()


@pytest.mark.slow
def test_a_trained_end_to_end_policy_loads_by_its_family(tmp_path, capsys):
    from jaxcam import evaluate
    from jaxcam.agents.learned import learned_network, load_policy
    from jaxcam.training import RunDirectory, TrainConfig

    config = TrainConfig.flat(agent="multion+separated", out=str(tmp_path), image_size=IMAGE, rgbd_channels=(4, 4, 4),
                              rgbd_features=8, hidden_size=6, map_channels=(2, 2, 2), map_features=8,
                              embedding_size=3).validate()
    network = learned_network("multion", "separated", config.network, config.end_to_end, config.num_goals)
    env = MultiON(env_config("multion", "separated", config.end_to_end, config.num_goals))
    zeros = {name: jnp.zeros(leaf.shape, leaf.dtype) for name, leaf in observation_template(env).items()}
    weights = jax.jit(network.init)(jax.random.PRNGKey(4), network.initialize_hidden(1), zeros, jnp.ones(1, bool))
    run = RunDirectory(tmp_path)
    run.write_config(config)
    run.save_policy(weights, 0, 0)
    policy, saved = load_policy(tmp_path)
    assert saved["train"]["agent"] == "multion+separated"
    for loaded, original in zip(jax.tree_util.tree_leaves(policy.params), jax.tree_util.tree_leaves(weights),
                                strict=True):
        np.testing.assert_array_equal(loaded, original)
    assert policy.init().shape == (2 * 6,)
    # The checkpoint knows its agent: scoring it as another one is a user error (exit 2), not a shape error.
    assert evaluate.main(["--agents", "ddppo+separated", "--checkpoint", str(tmp_path), "--num-episodes", "1"]) == 2
    assert "trained multion+separated, not ddppo+separated" in capsys.readouterr().err


def test_a_planner_agent_with_four_cameras_builds_and_steps(params):
    from jaxcam.agents import PlannerCameraEnv
    from jaxcam.config import AgentConfig

    agent = Agent.parse("fbe+four")
    env = MultiON(env_config("ddppo", "four", TINY_NETWORK, num_goals=1).replace(observe_rgbd=False))
    wrapped = PlannerCameraEnv(env, agent.navigation, AgentConfig())
    observation, state = jax.eval_shape(wrapped.reset_to_episode, jax.random.PRNGKey(0), params, 0)
    assert "rgb" not in observation and state.env.global_map.shape == params.scenes.occupancy.shape[1:]
    jax.eval_shape(wrapped.step, jax.random.PRNGKey(1), state, jnp.int32(0), params)
