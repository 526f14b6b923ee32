"""The learned EXPO camera policy network (paper Sec. 3.2 and Suppl. C) and its ablation switches.

``ExpoNetwork`` follows the actor-critic protocol of ``jaxcam.ppo``:
``apply(params, hidden, observation, episode_start) -> (hidden, logits, value)`` on a batch,
and ``initialize_hidden(batch_size)``. Inputs are the three the paper names, each behind a
switch for the Table 2 ablations:

- map: the egocentric crop (uint8 0 unknown / 1 free / 2 obstacle, rotated to the camera),
  embedded per cell (Embedding(4, 16)), through conv 32@4x4 s2, 64@3x3 s1 (ReLU after each),
  32@2x2 s1 and FC 256 with ReLU: the reference's ``MapCNN`` ("oracle-ego") that made the
  paper's numbers (the paper's text says strides 2, 2, 1 and FC 512);
- heuristic direction: the theta* bin relative to the camera, a learned 32-d embedding;
- navigation action: the planner's upcoming action, a learned 32-d embedding;

concatenated into a one-layer GRU (768 wide, ref ``hidden_size``), then one linear head for the
3 camera actions and one for the value.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Annotated

import jax
import jax.numpy as jnp
import numpy as np
import tyro
from flax import linen as nn

from jaxcam import kinematics
from jaxcam.config import HeuristicConfig, _require

MAP_CLASSES = 4  # unknown, free, obstacle (the values of the global map); ref embeds 4 classes


@dataclasses.dataclass(frozen=True)
class ExpoConfig:
    """Shape of the EXPO network and which inputs it sees (the input ablations of Table 2)."""

    # The command line (python -m jaxcam.train) spells the three input switches --no-map-input,
    # --no-heuristic-input and --no-navigation-action-input.
    use_map: Annotated[bool, tyro.conf.arg(name="map_input")] = True
    """Ablation (Table 2): --no-map-input: the network does not see the egocentric map."""
    use_heuristic: Annotated[bool, tyro.conf.arg(name="heuristic_input")] = True
    """Ablation: --no-heuristic-input: the network does not see the heuristic direction theta*."""
    use_navigation_action: Annotated[bool, tyro.conf.arg(name="navigation_action_input")] = True
    """Ablation: --no-navigation-action-input: the network does not see the planner's upcoming action."""
    map_channels: tuple[int, int, int] = (32, 64, 32)
    """Widths of the map CNN's three convolutions (ref MapCNN; the paper gives kernels and strides only)."""
    map_strides: tuple[int, int, int] = (2, 1, 1)
    """Strides of the map CNN (ref MapCNN "oracle-ego"; paper text: 2, 2, 1)."""
    map_embedding_size: int = 16
    """Per-cell embedding of the map classes (ref: Embedding(4, 16))."""
    map_features: int = 256
    """Map feature width (ref; paper text: 512)."""
    embedding_size: int = 32
    """Width of both embeddings (paper Suppl. C)."""
    hidden_size: int = 768
    """GRU width of the camera network (ref ppo_multinav.yaml; the paper does not say)."""
    initial_stay_probability: float | None = None
    """Start from the fixed camera with this probability of not moving the camera motor (default: uniform
    logits, 2/3 of the steps move it; see ExpoNetwork.prior_logits; ours, not the paper's)."""

    def validate(self) -> ExpoConfig:
        _require(self.use_map or self.use_heuristic or self.use_navigation_action,
                 "the EXPO network needs at least one input; keep one of map, heuristic, navigation action")
        for name in ("map_features", "embedding_size", "hidden_size", "map_embedding_size"):
            _require(getattr(self, name) > 0, f"{name} must be > 0, got {getattr(self, name)}")
        _require(len(self.map_channels) == 3 and min(self.map_channels) > 0,
                 f"map_channels must be three positive widths, got {self.map_channels}")
        _require(len(self.map_strides) == 3 and min(self.map_strides) > 0,
                 f"map_strides must be three positive strides, got {self.map_strides}")
        _require(self.initial_stay_probability is None or 0 < self.initial_stay_probability < 1,
                 f"initial_stay_probability must be in (0, 1), got {self.initial_stay_probability}")
        return self


def _orthogonal(scale: float):
    return nn.initializers.orthogonal(scale)


class _EmbeddedConv(nn.Module):
    """The first convolution of ``MapEncoder`` applied to the per-cell embeddings of class maps, computed
    as a convolution of the maps' one-hot classes with ``embedding @ kernel``.

    The same function and the same parameters (``kernel`` [k, k, embedded width, width] and ``bias``, as
    ``nn.Conv`` makes them; the tables stay ``nn.Embed``'s): a cell's embedding is ``one_hot(class) @
    table``, so the convolution of the embeddings is the convolution of the one-hot maps with the tables
    folded into the kernel. It reads a few class channels in place of the embedding's width, and its
    gradient reaches the tables through a dense product instead of the scatter-add of an embedding lookup,
    which dominated the CPU's backward pass (docs/design/ppo.md, "XLA:CPU trap 2")."""

    width: int
    kernel_size: int
    stride: int

    @nn.compact
    def __call__(self, maps, tables):
        embedded_width = sum(table.shape[1] for table in tables)
        kernel = self.param("kernel", _orthogonal(math.sqrt(2)),
                            (self.kernel_size, self.kernel_size, embedded_width, self.width))
        bias = self.param("bias", nn.initializers.zeros_init(), (self.width,))
        folded, start = [], 0
        for table in tables:  # each map's slice of the kernel's input channels, times that map's table
            stop = start + table.shape[1]
            folded.append(jnp.einsum("ce,hweo->hwco", table, kernel[:, :, start:stop]))
            start = stop
        one_hot = jnp.concatenate([jax.nn.one_hot(maps[..., index], table.shape[0], dtype=kernel.dtype)
                                   for index, table in enumerate(tables)], axis=-1)
        convolved = jax.lax.conv_general_dilated(one_hot, jnp.concatenate(folded, axis=2), (self.stride, self.stride),
                                                 "VALID", dimension_numbers=("NHWC", "HWIO", "NHWC"))
        return convolved + bias


class MapEncoder(nn.Module):
    """uint8[B, n, n] map crop -> float32[B, features] (ref ``MapCNN``: no ReLU after the last conv).

    A crop of several maps (uint8[B, n, n, M], e.g. occupancy and objects) embeds each map with
    its own table and concatenates the embeddings per cell (ref: ``occupancy_embedding`` and
    ``object_embedding`` into one ``MapCNN``); ``classes`` is then a tuple, one per map. The embedding
    and the first convolution are one step (``_EmbeddedConv``: the same function and parameters)."""

    channels: tuple[int, int, int]
    strides: tuple[int, int, int]
    embedding_size: int
    features: int
    classes: int | tuple[int, ...] = MAP_CLASSES  # cell values each embedding knows (objects: colours + empty)

    @nn.compact
    def __call__(self, crop):
        crop = crop.astype(jnp.int32)
        several = not isinstance(self.classes, int)
        maps = crop if several else crop[..., None]
        counts = self.classes if several else (self.classes,)
        # A class outside its table reads zeros here (nn.Embed's lookup reads NaN); no map of jaxcam's has one.
        tables = [nn.Embed(count, self.embedding_size).embedding for count in counts]
        # Names as nn.Conv's would be, so the parameters are those of an embedding followed by nn.Conv.
        for index, (width, kernel, stride) in enumerate(zip(self.channels, (4, 3, 2), self.strides, strict=True)):
            if index == 0:
                x = _EmbeddedConv(width, kernel, stride, name="Conv_0")(maps, tables)
            else:
                x = nn.Conv(width, (kernel, kernel), (stride, stride), padding="VALID",
                            kernel_init=_orthogonal(math.sqrt(2)), name=f"Conv_{index}")(x)
            if index < 2:
                x = nn.relu(x)
        x = x.reshape(x.shape[0], -1)
        return nn.relu(nn.Dense(self.features, kernel_init=_orthogonal(math.sqrt(2)))(x))


class ExpoNetwork(nn.Module):
    """The EXPO actor-critic; see the module docstring.

    ``encode`` (the inputs' encoders, no memory) and ``recurrent_step`` (GRU and heads) are
    separate methods so PPO's loss can encode a whole rollout in one batched call.
    """

    config: ExpoConfig = ExpoConfig()
    num_heuristic_bins: int = HeuristicConfig().direction_bins
    num_navigation_actions: int = kinematics.NUM_NAVIGATION_ACTIONS
    num_camera_actions: int = kinematics.NUM_CAMERA_ACTIONS

    def setup(self):
        config = self.config
        if config.use_map:
            self.map_encoder = MapEncoder(config.map_channels, config.map_strides, config.map_embedding_size,
                                          config.map_features)
        if config.use_heuristic:
            self.heuristic_embedding = nn.Embed(self.num_heuristic_bins, config.embedding_size)
        if config.use_navigation_action:
            self.navigation_embedding = nn.Embed(self.num_navigation_actions, config.embedding_size)
        self.gru = nn.GRUCell(config.hidden_size)
        self.actor = nn.Dense(self.num_camera_actions, kernel_init=_orthogonal(0.01))
        self.critic = nn.Dense(1, kernel_init=_orthogonal(1.0))

    def initialize_hidden(self, batch_size: int) -> jax.Array:
        return jnp.zeros((batch_size, self.config.hidden_size), jnp.float32)

    def prior_logits(self, observation):
        """float32[B, 3] added to the actor's logits, or None: with ``initial_stay_probability``
        p, log p on the camera action that leaves the motor still and log((1 - p) / 2) on the
        other two. Camera actions are world-frame (paper Sec. 3.4), so the action that keeps the motor
        still is the one matching the body's upcoming turn (KEEP, CAMERA_LEFT, CAMERA_RIGHT for
        FORWARD, LEFT, RIGHT: the same indices). The actor's kernel starts near zero, so the
        untrained policy is the fixed camera with probability p; the prior is a fixed function
        of an input the network sees, so it changes the start of learning, not what can be
        learned. Without the navigation-action input (ablation) the prior can only favour KEEP.
        """
        stay = self.config.initial_stay_probability
        if stay is None:
            return None
        if self.config.use_navigation_action:
            still = observation["upcoming_navigation_action"].astype(jnp.int32)
        else:
            still = jnp.full(observation["heuristic_direction"].shape, kinematics.KEEP, jnp.int32)
        turn = (1.0 - stay) / (self.num_camera_actions - 1)
        return jnp.where(jax.nn.one_hot(still, self.num_camera_actions) > 0, math.log(stay), math.log(turn))

    def encode(self, observation):
        """float32[B, F]: the concatenated features of the inputs the config keeps (and, with
        ``initial_stay_probability``, the prior logits as the last 3 columns, so the recurrent
        step after them needs no other input)."""
        config = self.config
        features = []
        if config.use_map:
            features.append(self.map_encoder(observation["map"]))
        if config.use_heuristic:
            features.append(self.heuristic_embedding(observation["heuristic_direction"].astype(jnp.int32)))
        if config.use_navigation_action:
            features.append(self.navigation_embedding(observation["upcoming_navigation_action"].astype(jnp.int32)))
        prior = self.prior_logits(observation)
        if prior is not None:
            features.append(prior)
        return jnp.concatenate(features, axis=-1)

    def recurrent_step(self, hidden, features, episode_start):
        # A new episode starts from a blank memory (PPO passes the flag of the step).
        hidden = jnp.where(episode_start[:, None], 0.0, hidden)
        prior = 0.0
        if self.config.initial_stay_probability is not None:
            features, prior = features[:, :-self.num_camera_actions], features[:, -self.num_camera_actions:]
        hidden, output = self.gru(hidden, features)
        return hidden, self.actor(output) + prior, self.critic(output)[:, 0]

    def __call__(self, hidden, observation, episode_start):
        return self.recurrent_step(hidden, self.encode(observation), episode_start)


def count_parameters(params) -> int:
    return int(sum(np.prod(leaf.shape) for leaf in jax.tree_util.tree_leaves(params)))
