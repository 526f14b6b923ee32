"""The learned policies as ``CameraPolicy`` objects, and loading one from a training run.

``expo_camera(network)`` wraps the recurrent EXPO network for one env (the GRU state is the camera
state; the weights are the policy's traced ``params``). ``load_camera_policy(run_dir)`` reads
what ``python -m jaxcam.train`` wrote: the network's config from ``config.json`` and its
weights from ``policy.npz``. ``load_policy(run_dir)`` does the same for any learned agent: the
EXPO camera of a planner agent, or the whole policy of an end-to-end agent
(``jaxcam.agents.end_to_end``), whose family the run's config names. Both refuse weights with a NaN or
an infinity (``finite_policy``: a run that diverged) and the own directory of a several-seed run (its
policy stacks the seeds; each seed's is in ``OUT/seed-<s>/``).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp

from jaxcam import checkpoint
from jaxcam.agents import end_to_end
from jaxcam.agents.cameras import CameraPolicy
from jaxcam.agents.networks import ExpoConfig, ExpoNetwork
from jaxcam.config import AgentConfig, MapConfig
from jaxcam.env import MultiON


def expo_camera(network: ExpoNetwork, params=(), greedy: bool = False) -> CameraPolicy:
    """``network`` as a camera for one env: samples its action (``greedy``: takes the most likely)."""

    def init():
        return network.initialize_hidden(1)[0]

    def act(network_params, observation, hidden, key):
        batched = jax.tree_util.tree_map(lambda leaf: jnp.asarray(leaf)[None], observation)
        # A fresh camera state is all zeros, which is what a reset would give: no start flag needed.
        hidden, logits, _ = network.apply(network_params, hidden[None], batched, jnp.zeros((1,), bool))
        action = jnp.argmax(logits[0]) if greedy else jax.random.categorical(key, logits[0])
        return action.astype(jnp.int32), hidden[0]

    return CameraPolicy(init, act, params)


def observation_template(batch_size: int = 1, map_config: MapConfig = MapConfig()) -> dict:
    """Shapes and dtypes of the observation entries the EXPO network reads."""
    crop = map_config.network_crop_size
    return {
        "map": jax.ShapeDtypeStruct((batch_size, crop, crop), jnp.uint8),
        "heuristic_direction": jax.ShapeDtypeStruct((batch_size,), jnp.int32),
        "upcoming_navigation_action": jax.ShapeDtypeStruct((batch_size,), jnp.int32),
    }


def _tuples(payload: dict) -> dict:
    """A config dict read from JSON with its lists made tuples again (the dataclasses' field types)."""
    return {name: tuple(value) if isinstance(value, list) else value for name, value in payload.items()}


# An ExpoConfig field of commits e73b0e4..134ee08 that is gone (docs/design/ppo.md, "The camera's heading as an
# input"): a run saved then names it, at its default unless it trained with the option.
_REMOVED_FIELDS = {"use_camera_heading": (False, "--camera-heading-input", "134ee08")}


def expo_config(payload: dict) -> ExpoConfig:
    """The ExpoConfig of a run's saved "network" dict; ValueError for a run that used a removed option."""
    payload = dict(payload)
    for name, (default, option, last_commit) in _REMOVED_FIELDS.items():
        if payload.pop(name, default) != default:
            raise ValueError(f"this run trained with {option}, an option removed after commit {last_commit}; "
                             f"load it from that commit (git checkout {last_commit})")
    return ExpoConfig(**_tuples(payload))


def network_from_config(payload: dict) -> ExpoNetwork:
    return ExpoNetwork(expo_config(payload).validate())


def learned_network(navigation: str, camera: str, camera_config: ExpoConfig,
                    network_config: end_to_end.EndToEndConfig, num_goals: int):
    """The network that learns agent ``navigation+camera``: EXPO's camera network on a planner, or
    the end-to-end network of ddppo / multion (with the camera inputs of ``camera_config``)."""
    if navigation not in end_to_end.END_TO_END_NAVIGATION:
        return ExpoNetwork(camera_config.validate())
    env = MultiON(end_to_end.env_config(navigation, camera, network_config, num_goals))
    return end_to_end.make_network(navigation, camera, network_config, camera_config, env)


def policy_of(network, params=(), greedy: bool = False) -> CameraPolicy:
    """``network`` (EXPO or end-to-end) as the policy of one env."""
    if isinstance(network, end_to_end.EndToEndNetwork):
        return end_to_end.end_to_end_policy(network, params, greedy)
    return expo_camera(network, params, greedy)


def weights_template(network):
    """The shapes of the weights of ``network`` (EXPO or end-to-end), without computing them."""
    if isinstance(network, end_to_end.EndToEndNetwork):
        return end_to_end.parameter_template(network)
    return parameter_template(network)


def parameter_template(network: ExpoNetwork):
    """The shapes of ``network``'s weights, without computing them."""
    hidden = jax.ShapeDtypeStruct((1, network.config.hidden_size), jnp.float32)
    start = jax.ShapeDtypeStruct((1,), jnp.bool_)
    return jax.eval_shape(network.init, jax.random.PRNGKey(0), hidden, observation_template(), start)


def _read_run_config(run_dir) -> dict:
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ValueError(f"no training run at {run_dir}; train one with `python -m jaxcam.train --out {run_dir}`")
    config = checkpoint.read_json(run_dir / checkpoint.CONFIG)
    if "network" not in config:
        raise ValueError(f"{run_dir / checkpoint.CONFIG} names no network; it was not written by jaxcam.train")
    train = config.get("train", {})
    if train.get("num_seeds", 1) > 1:  # its policy.npz stacks the seeds' weights
        first = train.get("seed", 0)
        raise ValueError(f"{run_dir} trained {train['num_seeds']} seeds side by side; pass one seed's run directory, "
                         f"e.g. {run_dir / f'seed-{first}'}")
    return config


def finite_policy(params, path: Path):
    """``params``, or ValueError if a weight is NaN or infinite (a run that diverged wrote them)."""
    bad, total = checkpoint.count_non_finite(params)
    if bad:
        raise ValueError(f"the policy {path} holds {bad:,} NaN or infinite weights of {total:,} (the run that wrote "
                         "it diverged); retrain it with a lower --learning-rate or --max-grad-norm")
    return params


def saved_field(config: dict, name: str, default):
    """A field of the TrainConfig that wrote a run's config.json (``config``: the whole file), whether the
    file keeps it at the top of "train" (runs before the configs were nested) or in one of its nested
    configs (``scenario``, ``ppo``, ...; the names are unique over them); ``default`` where it has none."""
    train = config.get("train", {})
    for part in (train, *(value for value in train.values() if isinstance(value, dict))):
        if name in part:
            return part[name]
    return default


def saved_agent(config: dict) -> str:
    """The agent a run's config.json trained (runs before the end-to-end agents: a planner + expo)."""
    return saved_field(config, "agent", "occant+expo")


def saved_agent_config(config: dict) -> AgentConfig:
    """The planner settings a run's config.json trained with (runs before they were saved: the defaults)."""
    saved = config.get("train", {}).get("agents") or {}
    return AgentConfig(**_tuples({field.name: saved[field.name] for field in dataclasses.fields(AgentConfig)
                                  if field.name in saved}))


def saved_end_to_end_config(config: dict) -> end_to_end.EndToEndConfig:
    """The end-to-end network config of a run's config.json (the defaults where it has none)."""
    return end_to_end.EndToEndConfig(**_tuples(config.get("train", {}).get("end_to_end") or {})).validate()


def load_policy(run_dir, greedy: bool = False) -> tuple[CameraPolicy, dict]:
    """(the trained policy, the run's config dict) of any ``python -m jaxcam.train`` directory: the
    EXPO camera of a planner agent or the whole policy of an end-to-end agent (the run's agent says which)."""
    config = _read_run_config(run_dir)
    navigation, _, camera = saved_agent(config).partition("+")
    if navigation not in end_to_end.END_TO_END_NAVIGATION:
        return load_camera_policy(run_dir, greedy)
    network = learned_network(navigation, camera, expo_config(config["network"]),
                              saved_end_to_end_config(config), saved_field(config, "num_goals", 3))
    path = Path(run_dir) / checkpoint.POLICY
    params = finite_policy(checkpoint.load_tree(path, weights_template(network)), path)
    return policy_of(network, params, greedy), config


def load_camera_policy(run_dir, greedy: bool = False) -> tuple[CameraPolicy, dict]:
    """(the trained camera, the run's config dict) from a ``python -m jaxcam.train`` directory."""
    run_dir = Path(run_dir)
    config = _read_run_config(run_dir)
    network = network_from_config(config["network"])
    params = finite_policy(checkpoint.load_tree(run_dir / checkpoint.POLICY, parameter_template(network)),
                           run_dir / checkpoint.POLICY)
    return expo_camera(network, params, greedy), config
