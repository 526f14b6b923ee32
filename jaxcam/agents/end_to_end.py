"""End-to-end agents: DD-PPO and MultiON navigation networks with their cameras (paper Sec. 3.4, 4.2, Suppl. C).

An end-to-end agent is one PPO policy on the MultiON env itself (no planner): ``ddppo+fixed``,
``multion+expo``, ... Its network (``EndToEndNetwork``) reads the column-rendered RGB-D image and:

- RGB-D CNN: RGB / 255 and depth / max_depth stacked as 4 channels, conv 32@8x8 s4, ReLU, 64@4x4 s2,
  ReLU, 32@3x3 s1, FC 512 with ReLU (ref ``RGBCNNOracle``: no ReLU after the last conv);
- goal: the current goal's colour, a learned 32-d embedding; previous action: the previous
  navigation action, a learned 32-d embedding (ref);
- ``multion`` only: the egocentric object map (OracleEgoMap: colour + 1 of every goal seen, 0
  elsewhere), Embedding(9, 16) -> MapCNN -> 256 (ref);

concatenated into one GRU (``ExpoConfig.hidden_size``, ref 768), then a navigation head, a
critic and, for the active cameras, a camera head. The camera (the agent's name after ``+``)
decides the rest (``VARIANTS``):

| camera | heads | camera inputs | reward | cameras |
|---|---|---|---|---|
| ``fixed`` | navigation | - | navigation | 1, locked to the body |
| ``naive`` | navigation, camera | - | navigation | 1 |
| ``expo`` | navigation, camera | yes | navigation + camera (SPEC 7) | 1 |
| ``separated`` | two networks, one head each | camera network | navigation + camera | 1 |
| ``four`` | navigation | - | navigation | 4 fixed (front, left, back, right; Table A) |
| ``enhanced`` | navigation | yes | navigation + camera | 1, locked to the body (paper 4.3) |

The camera inputs are EXPO's (SPEC 8): the egocentric occupancy crop (``MapEncoder``, merged
with the object map into one MapCNN for ``multion`` as the reference merges them), the heuristic
direction theta* (36 bins) and the previous camera action, each a learned 32-d embedding (the
joint policy picks its navigation action in the same step, so the camera sees the previous one).
``separated`` keeps two whole networks with no shared weight (paper Table C): the navigation
network above without camera inputs, and an EXPO camera network (map, heuristic direction,
previous navigation action, its own GRU); each has its critic, and the value PPO learns is their
sum, on the summed reward. ``four`` encodes the four views with one shared RGB-D CNN and
concatenates their features (4 x 512).

``EndToEndEnv`` turns the network's action into the env's joint action: a one-head agent's
camera follows the body (the camera action with the index of the navigation action leaves the
motor still: KEEP, CAMERA_LEFT, CAMERA_RIGHT for FORWARD, LEFT, RIGHT). ``end_to_end_policy``
wraps a trained network for ``jaxcam.evaluate`` as a ``CameraPolicy`` (the policy of the whole
agent: its ``act`` returns the env's action).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
from flax import linen as nn
from flax import struct

from jaxcam import kinematics, spaces
from jaxcam.agents.cameras import CameraPolicy
from jaxcam.agents.networks import MAP_CLASSES, ExpoConfig, MapEncoder
from jaxcam.config import CoreConfig, EpisodeConfig, HeuristicConfig, MapConfig, SensorConfig, _require
from jaxcam.env import EnvConfig, EnvParams, EnvState, MultiON

END_TO_END_NAVIGATION = ("ddppo", "multion")
FOUR_CAMERAS = "four"  # the camera name of the four-fixed-camera rig, for planner and end-to-end agents alike


@dataclasses.dataclass(frozen=True)
class Variant:
    """What an end-to-end agent's camera name means (see the module docstring's table)."""

    camera_head: bool  # the policy moves the camera
    camera_inputs: bool  # the policy sees EXPO's inputs (map crop, theta*, previous camera action)
    separated: bool  # two networks (Table C)
    four_cameras: bool  # four fixed cameras (Table A)
    reward: str  # the env reward PPO maximises (EnvConfig.reward)


VARIANTS = {
    "fixed": Variant(False, False, False, False, "navigation"),
    "naive": Variant(True, False, False, False, "navigation"),
    "expo": Variant(True, True, False, False, "joint"),
    "separated": Variant(True, True, True, False, "joint"),
    FOUR_CAMERAS: Variant(False, False, False, True, "navigation"),
    "enhanced": Variant(False, True, False, False, "joint"),
}
END_TO_END_CAMERAS = tuple(VARIANTS)


@dataclasses.dataclass(frozen=True)
class EndToEndConfig:
    """Shape of the end-to-end networks (SPEC 8, ref ``RGBCNNOracle``, ``BaselineNetOracle``) and their image.

    The GRU width and the camera inputs' encoders are ``ExpoConfig``'s (--hidden-size, --map-channels, ...)."""

    rgbd_channels: tuple[int, int, int] = (32, 64, 32)
    """Widths of the RGB-D CNN's three convolutions (paper, ref)."""
    rgbd_kernels: tuple[int, int, int] = (8, 4, 3)
    """Kernel sizes of the RGB-D CNN (paper, ref)."""
    rgbd_strides: tuple[int, int, int] = (4, 2, 1)
    """Strides of the RGB-D CNN (paper, ref)."""
    rgbd_features: int = 512
    """Width of the RGB-D CNN's fully connected layer (paper, ref)."""
    goal_embedding_size: int = 32
    """Embedding of the current goal's colour (ref object_category_embedding_size)."""
    action_embedding_size: int = 32
    """Embedding of the previous navigation action (ref previous_action_embedding_size)."""
    object_embedding_size: int = 16
    """Per-cell embedding of the object map (ref: Embedding(9 or 10, 16))."""
    object_map_features: int = 256
    """Width of the object map's MapCNN (ref)."""
    image_size: int | None = None
    """Rows and columns of the RGB-D image (default: SensorConfig's, 64); at least 36 for the CNN's kernels."""

    def validate(self) -> EndToEndConfig:
        for name in ("rgbd_channels", "rgbd_kernels", "rgbd_strides"):
            value = getattr(self, name)
            _require(len(value) == 3 and min(value) > 0, f"{name} must be three positive numbers, got {value}")
        for name in ("rgbd_features", "goal_embedding_size", "action_embedding_size", "object_embedding_size",
                     "object_map_features"):
            _require(getattr(self, name) > 0, f"{name} must be > 0, got {getattr(self, name)}")
        size = self.image_size
        _require(size is None or size >= self.smallest_image(),
                 f"--image-size {size} is too small for the RGB-D CNN's kernels {self.rgbd_kernels} and strides "
                 f"{self.rgbd_strides}; use at least {self.smallest_image()}")
        return self

    def smallest_image(self) -> int:
        """The smallest image side the three convolutions (valid padding) accept."""
        size = 1
        for kernel, stride in reversed(tuple(zip(self.rgbd_kernels, self.rgbd_strides, strict=True))):
            size = (size - 1) * stride + kernel
        return size

    def sensor(self) -> SensorConfig:
        """The sensor config of the agent's env (the image size set, every other number the default)."""
        if self.image_size is None:
            return SensorConfig()
        return SensorConfig(image_width=self.image_size, image_height=self.image_size)


def _orthogonal(scale: float):
    return nn.initializers.orthogonal(scale)


class RGBDEncoder(nn.Module):
    """rgb uint8[B, h, w, 3] and depth float32[B, h, w] -> float32[B, features]; with a views axis
    (uint8[B, V, h, w, 3]) every view goes through the same weights and the features are
    concatenated, float32[B, V * features]."""

    channels: tuple[int, int, int]
    kernels: tuple[int, int, int]
    strides: tuple[int, int, int]
    features: int
    max_depth: float

    @nn.compact
    def __call__(self, rgb, depth):
        batch = rgb.shape[0]
        rgb = rgb.reshape((-1,) + rgb.shape[-3:])
        depth = depth.reshape((-1,) + depth.shape[-2:])
        x = jnp.concatenate([rgb.astype(jnp.float32) / 255.0, (depth / self.max_depth)[..., None]], axis=-1)
        for index, (width, kernel, stride) in enumerate(zip(self.channels, self.kernels, self.strides, strict=True)):
            x = nn.Conv(width, (kernel, kernel), (stride, stride), padding="VALID",
                        kernel_init=_orthogonal(math.sqrt(2)))(x)
            if index < 2:
                x = nn.relu(x)
        x = nn.relu(nn.Dense(self.features, kernel_init=_orthogonal(math.sqrt(2)))(x.reshape(x.shape[0], -1)))
        return x.reshape(batch, -1)


class EndToEndNetwork(nn.Module):
    """The end-to-end actor-critic of one agent (see the module docstring), in ``jaxcam.ppo``'s protocol:
    ``apply(params, hidden, observation, episode_start) -> (hidden, logits, value)``, logits one
    ``[B, A]`` array (one head) or a (navigation, camera) tuple; ``encode`` + ``recurrent_step``."""

    navigation: str = "ddppo"
    camera: str = "fixed"
    config: EndToEndConfig = EndToEndConfig()
    camera_config: ExpoConfig = ExpoConfig()
    num_colors: int = EpisodeConfig().num_colors
    num_heuristic_bins: int = HeuristicConfig().direction_bins
    num_navigation_actions: int = kinematics.NUM_NAVIGATION_ACTIONS
    num_camera_actions: int = kinematics.NUM_CAMERA_ACTIONS
    max_depth: float = SensorConfig().max_depth

    @property
    def variant(self) -> Variant:
        return VARIANTS[self.camera]

    @property
    def object_map(self) -> bool:
        return self.navigation == "multion"

    @property
    def joint_camera_inputs(self) -> bool:
        """The one network sees the camera inputs (expo, enhanced; separated gives them to its camera network)."""
        return self.variant.camera_inputs and not self.variant.separated

    @property
    def hidden_width(self) -> int:
        return self.camera_config.hidden_size * (2 if self.variant.separated else 1)

    def setup(self):
        config, camera = self.config, self.camera_config
        self.rgbd_encoder = RGBDEncoder(config.rgbd_channels, config.rgbd_kernels, config.rgbd_strides,
                                        config.rgbd_features, self.max_depth)
        self.goal_embedding = nn.Embed(self.num_colors, config.goal_embedding_size)
        self.action_embedding = nn.Embed(self.num_navigation_actions, config.action_embedding_size)
        objects = self.num_colors + 1  # 0 empty, colour + 1 where a seen goal lies
        if self.object_map and self.joint_camera_inputs:  # one MapCNN over both maps (ref)
            self.map_encoder = MapEncoder(camera.map_channels, camera.map_strides, config.object_embedding_size,
                                          config.object_map_features, classes=(MAP_CLASSES, objects))
        elif self.object_map:
            self.map_encoder = MapEncoder(camera.map_channels, camera.map_strides, config.object_embedding_size,
                                          config.object_map_features, classes=objects)
        elif self.joint_camera_inputs:
            self.map_encoder = MapEncoder(camera.map_channels, camera.map_strides, camera.map_embedding_size,
                                          camera.map_features)
        if self.joint_camera_inputs:
            self.heuristic_embedding = nn.Embed(self.num_heuristic_bins, camera.embedding_size)
            self.camera_action_embedding = nn.Embed(self.num_camera_actions, camera.embedding_size)
        self.gru = nn.GRUCell(camera.hidden_size)
        self.navigation_actor = nn.Dense(self.num_navigation_actions, kernel_init=_orthogonal(0.01))
        self.critic = nn.Dense(1, kernel_init=_orthogonal(1.0))
        if self.variant.camera_head and not self.variant.separated:
            self.camera_actor = nn.Dense(self.num_camera_actions, kernel_init=_orthogonal(0.01))
        if self.variant.separated:  # EXPO's camera network, nothing shared with the navigation one
            self.camera_map_encoder = MapEncoder(camera.map_channels, camera.map_strides, camera.map_embedding_size,
                                                 camera.map_features)
            self.camera_heuristic_embedding = nn.Embed(self.num_heuristic_bins, camera.embedding_size)
            self.camera_navigation_embedding = nn.Embed(self.num_navigation_actions, camera.embedding_size)
            self.camera_gru = nn.GRUCell(camera.hidden_size)
            self.camera_actor = nn.Dense(self.num_camera_actions, kernel_init=_orthogonal(0.01))
            self.camera_critic = nn.Dense(1, kernel_init=_orthogonal(1.0))

    def initialize_hidden(self, batch_size: int) -> jax.Array:
        return jnp.zeros((batch_size, self.hidden_width), jnp.float32)

    @property
    def camera_feature_width(self) -> int:
        """Columns of ``encode``'s output that belong to the separated camera network."""
        return self.camera_config.map_features + 2 * self.camera_config.embedding_size

    def encode(self, observation):
        """float32[B, F]: the inputs' features (separated: the navigation network's, then the camera network's)."""
        previous = observation["previous_action"].astype(jnp.int32)
        features = [
            self.rgbd_encoder(observation["rgb"], observation["depth"]),
            self.goal_embedding(observation["goal"].astype(jnp.int32)),
            self.action_embedding(previous[:, 0]),
        ]
        if self.object_map and self.joint_camera_inputs:
            features.append(self.map_encoder(jnp.stack([observation["map"], observation["object_map"]], -1)))
        elif self.object_map:
            features.append(self.map_encoder(observation["object_map"]))
        elif self.joint_camera_inputs:
            features.append(self.map_encoder(observation["map"]))
        if self.joint_camera_inputs:
            features.append(self.heuristic_embedding(observation["heuristic_direction"].astype(jnp.int32)))
            features.append(self.camera_action_embedding(previous[:, 1]))
        if self.variant.separated:
            features += [
                self.camera_map_encoder(observation["map"]),
                self.camera_heuristic_embedding(observation["heuristic_direction"].astype(jnp.int32)),
                self.camera_navigation_embedding(previous[:, 0]),
            ]
        return jnp.concatenate(features, axis=-1)

    def recurrent_step(self, hidden, features, episode_start):
        hidden = jnp.where(episode_start[:, None], 0.0, hidden)  # a new episode starts from a blank memory
        if not self.variant.separated:
            hidden, output = self.gru(hidden, features)
            navigation = self.navigation_actor(output)
            logits = (navigation, self.camera_actor(output)) if self.variant.camera_head else navigation
            return hidden, logits, self.critic(output)[:, 0]
        size, split = self.camera_config.hidden_size, features.shape[-1] - self.camera_feature_width
        navigation_hidden, navigation_output = self.gru(hidden[:, :size], features[:, :split])
        camera_hidden, camera_output = self.camera_gru(hidden[:, size:], features[:, split:])
        value = self.critic(navigation_output)[:, 0] + self.camera_critic(camera_output)[:, 0]
        logits = (self.navigation_actor(navigation_output), self.camera_actor(camera_output))
        return jnp.concatenate([navigation_hidden, camera_hidden], -1), logits, value

    def __call__(self, hidden, observation, episode_start):
        return self.recurrent_step(hidden, self.encode(observation), episode_start)


# ------------------------------------------------------------------------------------------ env
@struct.dataclass
class EndToEndState:
    env: EnvState


class EndToEndEnv:
    """gymnax-style env of an end-to-end agent: ``step(key, state, action, params)`` with the
    network's action (int32 navigation for a one-head agent, int32[2] for two heads)."""

    def __init__(self, env: MultiON, camera: str):
        if camera not in VARIANTS:
            raise ValueError(f"unknown end-to-end camera {camera!r}; use one of {', '.join(VARIANTS)}")
        variant = VARIANTS[camera]
        _require(env.config.observe_rgbd, "an end-to-end agent sees the RGB-D image: make the env with "
                                          "observe_rgbd=True")
        _require(env.config.four_cameras == variant.four_cameras,
                 f"the {camera!r} camera needs an env with four_cameras={variant.four_cameras}")
        self.env, self.camera, self.variant = env, camera, variant

    @property
    def config(self) -> EnvConfig:
        return self.env.config

    def action_space(self, params: EnvParams | None = None):
        navigation, camera = self.env.num_actions
        if self.variant.camera_head:
            return spaces.MultiDiscrete((navigation, camera))
        return spaces.Discrete(navigation)

    def observation_space(self, params: EnvParams) -> spaces.Dict:
        return self.env.observation_space(params)

    def reset(self, key: jax.Array, params: EnvParams):
        observation, state = self.env.reset(key, params)
        return observation, EndToEndState(env=state)

    def reset_to_episode(self, key: jax.Array, params: EnvParams, episode_index):
        observation, state = self.env.reset_to_episode(key, params, episode_index)
        return observation, EndToEndState(env=state)

    def joint_action(self, action) -> jax.Array:
        """int32[2] (navigation, camera) for the env; a locked camera moves with the body."""
        action = jnp.asarray(action, jnp.int32)
        if self.variant.camera_head:
            return action
        follow = jnp.where(action < kinematics.NUM_CAMERA_ACTIONS, action, kinematics.KEEP)  # CALL_FOUND: stay
        return jnp.stack([action, follow])

    def step(self, key: jax.Array, state: EndToEndState, action, params: EnvParams):
        joint = self.joint_action(action)
        observation, env_state, reward, terminated, truncated, info = self.env.step(key, state.env, joint, params)
        info = {**info, "navigation_action": joint[0]}
        return observation, EndToEndState(env=env_state), reward, terminated, truncated, info


def env_config(navigation: str, camera: str, network_config: EndToEndConfig, num_goals: int,
               found_rule: str = "oracle", reward: str | None = None, auto_reset: bool = True) -> EnvConfig:
    """The MultiON config of an end-to-end agent: RGB-D at the network's image size, the object map for
    ``multion``, the four-camera rig for ``four``, and the variant's reward unless ``reward`` says
    (evaluation asks for the camera reward, as for every agent)."""
    variant = VARIANTS[camera]
    core = CoreConfig(sensor=network_config.sensor(), map=MapConfig(mapper="depth"))
    return EnvConfig(core=core, episode=EpisodeConfig(num_goals=num_goals, found_rule=found_rule), observe_rgbd=True,
                     observe_object_map=navigation == "multion", four_cameras=variant.four_cameras,
                     reward=variant.reward if reward is None else reward, auto_reset=auto_reset)


def make_network(navigation: str, camera: str, network_config: EndToEndConfig, camera_config: ExpoConfig,
                 env: MultiON) -> EndToEndNetwork:
    """The network of agent ``navigation+camera`` for ``env``."""
    _require(navigation in END_TO_END_NAVIGATION, f"unknown end-to-end navigation {navigation!r}; use one of "
                                                  f"{', '.join(END_TO_END_NAVIGATION)}")
    _require(camera in VARIANTS, f"unknown end-to-end camera {camera!r}; use one of {', '.join(VARIANTS)}")
    config = env.config
    return EndToEndNetwork(navigation, camera, network_config.validate(), camera_config.validate(),
                           num_colors=config.episode.num_colors,
                           num_heuristic_bins=config.core.heuristic.direction_bins,
                           num_navigation_actions=env.num_actions[0], max_depth=config.core.sensor.max_depth)


def end_to_end_policy(network: EndToEndNetwork, params=(), greedy: bool = False) -> CameraPolicy:
    """``network`` as the policy of one env for ``jaxcam.evaluate`` (its state is the GRU's; its action
    the network's, which ``EndToEndEnv.step`` takes)."""

    def init():
        return network.initialize_hidden(1)[0]

    def act(network_params, observation, hidden, key):
        batched = jax.tree_util.tree_map(lambda leaf: jnp.asarray(leaf)[None], observation)
        hidden, logits, _ = network.apply(network_params, hidden[None], batched, jnp.zeros((1,), bool))
        heads = logits if isinstance(logits, tuple) else (logits,)
        keys = jax.random.split(key, len(heads))
        actions = [jnp.argmax(head[0]) if greedy else jax.random.categorical(head_key, head[0])
                   for head, head_key in zip(heads, keys, strict=True)]
        action = jnp.stack(actions) if isinstance(logits, tuple) else actions[0]
        return action.astype(jnp.int32), hidden[0]

    return CameraPolicy(init, act, params)


def observation_template(env: MultiON, batch_size: int = 1) -> dict:
    """Shapes and dtypes of ``env``'s observation with a batch axis (from its spaces: no banks needed)."""
    return {name: jax.ShapeDtypeStruct((batch_size,) + tuple(space.shape), space.dtype)
            for name, space in env.observation_space(None).spaces.items()}


def parameter_template(network: EndToEndNetwork):
    """The shapes of ``network``'s weights, without computing them. The observation's shapes follow from
    the network's agent and image size alone (the number of goals changes none of them)."""
    env = MultiON(env_config(network.navigation, network.camera, network.config, num_goals=1))
    hidden = jax.ShapeDtypeStruct((1, network.hidden_width), jnp.float32)
    start = jax.ShapeDtypeStruct((1,), jnp.bool_)
    return jax.eval_shape(network.init, jax.random.PRNGKey(0), hidden, observation_template(env), start)
