"""The EXPO network: shapes, the ablation switches really remove an input, GRU reset, loading."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxcam import checkpoint
from jaxcam.agents.learned import expo_camera, load_camera_policy, parameter_template
from jaxcam.agents.networks import ExpoConfig, ExpoNetwork, MapEncoder, count_parameters

BATCH = 3


def _observation(key, batch=BATCH):
    map_key, heuristic_key, action_key = jax.random.split(key, 3)
    return {
        "map": jax.random.randint(map_key, (batch, 50, 50), 0, 3).astype(jnp.uint8),
        "heuristic_direction": jax.random.randint(heuristic_key, (batch,), 0, 36),
        "upcoming_navigation_action": jax.random.randint(action_key, (batch,), 0, 3),
    }


def _init(config: ExpoConfig):
    network = ExpoNetwork(config)
    observation = _observation(jax.random.PRNGKey(1))
    hidden = network.initialize_hidden(BATCH)
    params = network.init(jax.random.PRNGKey(0), hidden, observation, jnp.zeros(BATCH, bool))
    return network, params, observation, hidden


def test_shapes_and_reference_widths():
    network, params, observation, hidden = _init(ExpoConfig())
    new_hidden, logits, value = network.apply(params, hidden, observation, jnp.zeros(BATCH, bool))
    # The reference's network (ppo_multinav.yaml hidden_size 768; MapCNN "oracle-ego").
    assert new_hidden.shape == (BATCH, 768) and logits.shape == (BATCH, 3) and value.shape == (BATCH,)
    encoder = params["params"]["map_encoder"]
    assert encoder["Embed_0"]["embedding"].shape == (4, 16)
    assert [encoder[f"Conv_{i}"]["kernel"].shape for i in range(3)] == [(4, 4, 16, 32), (3, 3, 32, 64),
                                                                         (2, 2, 64, 32)]
    # 50 -> 24 (4x4 s2) -> 22 (3x3 s1) -> 21 (2x2 s1): FC 256 on 21 x 21 x 32 features.
    assert encoder["Dense_0"]["kernel"].shape == (21 * 21 * 32, 256)
    assert params["params"]["heuristic_embedding"]["embedding"].shape == (36, 32)
    # FORWARD, TURN_LEFT, TURN_RIGHT
    assert params["params"]["navigation_embedding"]["embedding"].shape == (3, 32)
    assert count_parameters(params) > 1_000_000


@pytest.mark.parametrize("switch, entry", [("use_map", "map"), ("use_heuristic", "heuristic_direction"),
                                           ("use_navigation_action", "upcoming_navigation_action")])
def test_an_ablated_input_changes_nothing_and_a_kept_one_does(switch, entry):
    ablated = dataclasses.replace(ExpoConfig(hidden_size=32), **{switch: False})
    for config, should_matter in ((ablated, False), (ExpoConfig(hidden_size=32), True)):
        network, params, observation, hidden = _init(config)
        other = dict(observation)
        other[entry] = _observation(jax.random.PRNGKey(7))[entry]
        start = jnp.zeros(BATCH, bool)
        _, logits, value = network.apply(params, hidden, observation, start)
        _, other_logits, other_value = network.apply(params, hidden, other, start)
        differs = not (np.allclose(logits, other_logits) and np.allclose(value, other_value))
        assert differs == should_matter, (switch, config)


def test_a_run_saved_with_the_removed_heading_switch_loads_at_its_default_and_not_with_it():
    from jaxcam.agents.learned import network_from_config

    saved = {**dataclasses.asdict(ExpoConfig(hidden_size=8)), "use_camera_heading": False}
    assert network_from_config(saved).config == ExpoConfig(hidden_size=8)
    with pytest.raises(ValueError, match="--camera-heading-input, an option removed after commit 134ee08"):
        network_from_config({**saved, "use_camera_heading": True})


def test_no_input_at_all_is_refused():
    with pytest.raises(ValueError, match="at least one input"):
        ExpoConfig(use_map=False, use_heuristic=False, use_navigation_action=False).validate()


def test_episode_start_resets_the_memory():
    network, params, observation, _ = _init(ExpoConfig(hidden_size=32))
    stale = jnp.full((BATCH, 32), 0.7)
    fresh = network.initialize_hidden(BATCH)
    starts = jnp.ones(BATCH, bool)
    assert np.allclose(network.apply(params, stale, observation, starts)[1],
                       network.apply(params, fresh, observation, starts)[1])
    assert not np.allclose(network.apply(params, stale, observation, ~starts)[1],
                           network.apply(params, fresh, observation, ~starts)[1])


def test_camera_policy_round_trip_through_a_run_directory(tmp_path):
    config = ExpoConfig(hidden_size=16)
    network, params, _, _ = _init(config)
    checkpoint.write_json(tmp_path / checkpoint.CONFIG, {"network": dataclasses.asdict(config)})
    checkpoint.save_tree(tmp_path / checkpoint.POLICY, params)
    camera, _ = load_camera_policy(tmp_path, greedy=True)
    single = jax.tree_util.tree_map(lambda x: x[0], _observation(jax.random.PRNGKey(2)))
    key = jax.random.PRNGKey(3)
    action, hidden = camera.act(camera.params, single, camera.init(), key)
    batched = jax.tree_util.tree_map(lambda x: x[None], single)
    expected_hidden, logits, _ = network.apply(params, network.initialize_hidden(1), batched, jnp.zeros(1, bool))
    assert hidden.shape == (16,) and np.allclose(hidden, expected_hidden[0], atol=1e-6)
    assert int(action) == int(jnp.argmax(logits[0]))
    sampled = expo_camera(network, params).act(params, single, camera.init(), key)[0]
    assert 0 <= int(sampled) < 3


def test_loading_refuses_another_config_and_a_damaged_file(tmp_path):
    network, params, _, _ = _init(ExpoConfig(hidden_size=16))
    checkpoint.save_tree(tmp_path / checkpoint.POLICY, params)
    with pytest.raises(ValueError, match="does not fit this config"):
        checkpoint.load_tree(tmp_path / checkpoint.POLICY, parameter_template(ExpoNetwork(ExpoConfig(hidden_size=8))))
    (tmp_path / checkpoint.POLICY).write_bytes((tmp_path / checkpoint.POLICY).read_bytes()[:100])
    with pytest.raises(ValueError, match="damaged or truncated"):
        checkpoint.load_tree(tmp_path / checkpoint.POLICY, parameter_template(network))
    with pytest.raises(ValueError, match="no training run"):
        load_camera_policy(tmp_path / "missing")


def test_the_stay_prior_starts_from_the_fixed_camera():
    # Camera actions are world-frame: the motor stays still when the camera turns with the body,
    # so the favoured action must follow the upcoming navigation action (same indices).
    config = ExpoConfig(hidden_size=32, initial_stay_probability=0.9)
    network, params, observation, hidden = _init(config)
    observation["upcoming_navigation_action"] = jnp.array([0, 1, 2])
    _, logits, _ = network.apply(params, hidden, observation, jnp.zeros(BATCH, bool))
    probabilities = np.asarray(jax.nn.softmax(logits))
    np.testing.assert_allclose(np.diag(probabilities), 0.9, atol=0.02)
    without_input = dataclasses.replace(config, use_navigation_action=False)
    network, params, observation, hidden = _init(without_input)
    _, logits, _ = network.apply(params, hidden, observation, jnp.zeros(BATCH, bool))
    np.testing.assert_allclose(np.asarray(jax.nn.softmax(logits))[:, 0], 0.9, atol=0.02)  # KEEP
    with pytest.raises(ValueError, match="initial_stay_probability"):
        ExpoConfig(initial_stay_probability=1.0).validate()


def _embed_then_convolve(params, crop, classes, strides):
    """The reference MapEncoder: each map's embedding looked up per cell, concatenated, then the three convolutions
    and the dense layer, written out with lax from the same parameters."""
    crop = crop.astype(jnp.int32)
    maps = crop[..., None] if isinstance(classes, int) else crop
    tables = [params[f"Embed_{index}"]["embedding"] for index in range(maps.shape[-1])]
    x = jnp.concatenate([jnp.take(table, maps[..., index], axis=0) for index, table in enumerate(tables)], axis=-1)
    for index, stride in enumerate(strides):
        layer = params[f"Conv_{index}"]
        x = jax.lax.conv_general_dilated(x, layer["kernel"], (stride, stride), "VALID",
                                         dimension_numbers=("NHWC", "HWIO", "NHWC")) + layer["bias"]
        if index < 2:
            x = jax.nn.relu(x)
    x = x.reshape(x.shape[0], -1)
    return jax.nn.relu(x @ params["Dense_0"]["kernel"] + params["Dense_0"]["bias"])


@pytest.mark.parametrize("classes", [4, (4, 7)])
def test_map_encoder_is_an_embedding_followed_by_convolutions(classes):
    """The first layer folds the embedding tables into the convolution (one-hot maps): the function and its
    gradients are those of the embedding lookup followed by the convolution, on the same parameters."""
    strides = (2, 1, 1)
    encoder = MapEncoder((8, 6, 4), strides, 16, 12, classes=classes)
    rng = np.random.default_rng(3)
    if isinstance(classes, int):
        crop = rng.integers(0, classes, (BATCH, 20, 20))
    else:
        crop = np.stack([rng.integers(0, count, (BATCH, 20, 20)) for count in classes], axis=-1)
    crop = jnp.asarray(crop, jnp.uint8)
    params = encoder.init(jax.random.PRNGKey(0), crop)
    # Random tables and kernels everywhere (biases too), so every class and channel matters.
    leaves, tree = jax.tree_util.tree_flatten(params)
    keys = jax.random.split(jax.random.PRNGKey(5), len(leaves))
    params = jax.tree_util.tree_unflatten(tree, [jax.random.normal(key, leaf.shape) * 0.3
                                                 for key, leaf in zip(keys, leaves, strict=True)])
    np.testing.assert_allclose(encoder.apply(params, crop), _embed_then_convolve(params["params"], crop, classes,
                                                                                  strides), rtol=1e-5, atol=1e-5)
    weights = jax.random.normal(jax.random.PRNGKey(9), (BATCH, 12))
    gradient = jax.grad(lambda p: jnp.sum(encoder.apply(p, crop) * weights))(params)
    expected = jax.grad(lambda p: jnp.sum(_embed_then_convolve(p["params"], crop, classes, strides) * weights))(params)
    jax.tree_util.tree_map_with_path(lambda path, value, reference: np.testing.assert_allclose(
        value, reference, rtol=1e-4, atol=1e-4, err_msg=jax.tree_util.keystr(path)), gradient, expected)
