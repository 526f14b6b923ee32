"""Generic pure-JAX PPO for any environment with the gymnax 1.x API (paper Suppl. E).

The trainer works with jaxcam's environments (``MultiON``, ``PlannerCameraEnv``) and with
gymnax's own (``gymnax.make("CartPole-v1")`` is the reference check). It needs from the env
``reset(key, params) -> (obs, state)`` and ``step(key, state, action, params) -> (obs, state,
reward, terminated, truncated, info)`` with the reset folded into the step; observations may be
arrays or pytrees of arrays.

Network protocol: a flax linen module with
``apply(params, hidden, observation, episode_start) -> (new_hidden, logits, value)`` where
``observation`` has a leading batch axis ``[B, ...]``, ``episode_start: bool[B]`` tells the network
to reset its recurrent state to zeros before using it, ``logits`` is one ``[B, A]`` array (one
discrete head) or a tuple of them (several heads: the env then gets ``int32[heads]`` per env),
and ``value: [B]``; and ``initialize_hidden(batch_size)``, callable without params, returning
the zero hidden state. A class attribute ``recurrent = False`` declares that the network ignores
``hidden``: the loss then evaluates the whole minibatch in one call and minibatches are drawn
from shuffled single transitions (as PureJaxRL does for feed-forward nets). Networks without
the attribute are treated as recurrent: the loss re-runs them over time (``lax.scan``) from the
hidden stored at the rollout's start, with the stored ``episode_start`` flags, and minibatches
are whole env sequences (cut along environments, never along time). A recurrent network may
also offer ``encode(observation) -> features`` (no hidden state) and ``recurrent_step(hidden,
features, episode_start)``, ``__call__`` being their composition (``ExpoNetwork`` does): the
loss then encodes all ``[T * B]`` observations in one batched call and scans only the recurrent
step, the same numbers with T times fewer sequential encoder calls.

Truncation is not termination. At a step that ends by truncation the return is bootstrapped
with ``gamma * V(final observation)``: when the env puts ``info["final_observation"]`` (gymnax
does) V is evaluated there with the network's post-step hidden; jaxcam's env does not (it would
cost a second sensing pass per step), and V(s_{t+1}) is then estimated by V(s_t) of the same
step, which for a 500-step budget differs from the truth by about one step's reward. Terminated
steps do not bootstrap. Either way the GAE chain is cut at the episode's end.

Everything on the hot path is ``lax.scan`` (steps, epochs, minibatches, updates) and ``vmap``
(environments); ``Trainer.train`` runs all of it inside one ``jit``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from functools import partial
from typing import Any, ClassVar

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

FINAL_OBSERVATION = "final_observation"


# ---------------------------------------------------------------------------- configuration
@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters. The defaults are the paper's (Suppl. E) where the paper and the
    reference code that made its numbers agree, and the reference's where they differ (ref:
    ``ppo_multinav.yaml``): entropy 0.01 (paper text 0.001), the learning rate decayed linearly
    over 300,000 updates (effectively constant in a 2 M-frame run), no advantage normalisation."""

    num_envs: int = 36
    """Parallel environments (ref: 36 processes)."""
    num_steps: int = 128
    """PPO rollout length per update."""
    total_frames: int = 3_691_008
    """Environment steps over all envs: 801 updates of 36 x 128, the released camera checkpoint of the planner
    agents (ref ``ckpt.16_3691k.pth``; the paper's text says 2 M)."""
    update_epochs: int = 2
    """PPO epochs over each rollout."""
    num_minibatches: int = 4
    """Minibatches per epoch (each holds whole env sequences)."""
    learning_rate: float = 2.5e-4
    """Adam learning rate."""
    learning_rate_decay_updates: int | None = 300_000
    """Updates over which the learning rate falls linearly to 0 (ref: 300,000, NUM_UPDATES with
    use_linear_lr_decay); 0: constant; None: to 0 at this run's end (PureJaxRL)."""
    normalize_advantages: bool = False
    """Standardise advantages per minibatch (ref: False; PureJaxRL: True)."""
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_epsilon: float = 0.2
    """PPO clip range (at the first update; see clip_decay)."""
    clip_decay: bool = True
    """Decay the clip range with the learning rate, clip_epsilon * lr / learning_rate (ref use_linear_clip_decay;
    with the reference's 300,000-update decay, nearly constant within a run)."""
    bootstrap_truncated: bool = False
    """Continue a truncated episode's advantage with the value of where it stopped (PureJaxRL-style GAE on
    truncation); False treats a truncated step as terminal, as the reference does (its masks are 1 - done)."""
    entropy_coefficient: float = 0.01
    """Entropy bonus (ref; paper text: 0.001)."""
    value_coefficient: float = 0.5
    """Value-loss weight."""
    max_grad_norm: float = 0.2
    """Gradient clipping by global norm."""

    @property
    def batch_size(self) -> int:
        """Transitions per update (num_envs * num_steps)."""
        return self.num_envs * self.num_steps

    @property
    def num_updates(self) -> int:
        """Updates in ``total_frames`` (rounded down to whole rollouts)."""
        return self.total_frames // self.batch_size

    @property
    def minibatch_size(self) -> int:
        """Transitions per minibatch."""
        return self.batch_size // self.num_minibatches

    def replace(self, **changes) -> PPOConfig:
        return dataclasses.replace(self, **changes)

    def validate(self) -> None:
        """Raise ``ValueError`` naming the bad field and what to use instead."""
        for name in ("num_envs", "num_steps", "total_frames", "update_epochs", "num_minibatches"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value <= 0:
                raise ValueError(f"PPOConfig.{name} must be a positive integer, got {value!r}")
        if self.num_envs % self.num_minibatches:
            raise ValueError(
                f"PPOConfig.num_envs ({self.num_envs}) must be divisible by num_minibatches "
                f"({self.num_minibatches}): a minibatch holds whole env sequences; use a num_envs that is a "
                f"multiple of num_minibatches or a num_minibatches that divides num_envs")
        if self.total_frames < self.batch_size:
            raise ValueError(
                f"PPOConfig.total_frames ({self.total_frames}) is less than one rollout, num_envs * num_steps = "
                f"{self.batch_size}; raise total_frames or lower num_envs/num_steps")
        for name in ("normalize_advantages", "clip_decay", "bootstrap_truncated"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"PPOConfig.{name} must be True or False, got {getattr(self, name)!r}")
        decay = self.learning_rate_decay_updates
        if decay is not None and (isinstance(decay, bool) or not isinstance(decay, int | np.integer) or decay < 0):
            raise ValueError(f"PPOConfig.learning_rate_decay_updates must be a whole number of updates >= 0 (0: "
                             f"constant) or None (decay to 0 at the end of the run), got {decay!r}")

        def check(name: str, ok, requirement: str) -> None:
            # Checked in float32, the dtype the trainer computes with: 1e39 is a finite Python float
            # but inf in float32 (it would train to NaN weights), and 1e-46 is 0 there.
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.number) or not math.isfinite(value):
                raise ValueError(f"PPOConfig.{name} must be a finite number, got {value!r}")
            with np.errstate(over="ignore", under="ignore"):
                used = np.float32(value)
            if not np.isfinite(used):
                raise ValueError(f"PPOConfig.{name} = {value!r} overflows float32, the dtype training uses (largest "
                                 f"{float(np.finfo(np.float32).max):.3g}); it must be {requirement}")
            if not ok(value):
                raise ValueError(f"PPOConfig.{name} must be {requirement}, got {value!r}")
            if not ok(float(used)):
                raise ValueError(f"PPOConfig.{name} must be {requirement} in float32, the dtype training uses: "
                                 f"{value!r} is {float(used)!r} there")

        check("learning_rate", lambda v: v > 0, "positive")
        check("gamma", lambda v: 0 < v <= 1, "in (0, 1]")
        check("gae_lambda", lambda v: 0 <= v <= 1, "in [0, 1]")
        check("clip_epsilon", lambda v: v > 0, "positive")
        check("entropy_coefficient", lambda v: v >= 0, "zero or positive")
        check("value_coefficient", lambda v: v >= 0, "zero or positive")
        check("max_grad_norm", lambda v: v > 0, "positive")


# ---------------------------------------------------------------------------- action heads
def action_dimensions(space) -> int | tuple[int, ...]:
    """Categories of a discrete action space: an int for ``Discrete``, a tuple per head for ``MultiDiscrete``.

    Reads ``n`` (gymnax and jaxcam ``Discrete``), ``nvec`` (jaxcam ``MultiDiscrete``) or
    ``num_categories`` (a per-head sequence, as some gymnax-style spaces name it).
    """
    if hasattr(space, "nvec"):
        return tuple(int(n) for n in space.nvec)
    categories = getattr(space, "num_categories", None)
    if isinstance(categories, Sequence | np.ndarray | jax.Array) and np.ndim(categories) == 1:
        return tuple(int(n) for n in np.asarray(categories))
    if hasattr(space, "n"):
        return int(space.n)
    if categories is not None:
        return int(categories)
    raise ValueError(f"PPO needs a discrete action space (Discrete or MultiDiscrete), got {space!r}")


def _heads(logits) -> tuple[jax.Array, ...]:
    return tuple(logits) if isinstance(logits, tuple | list) else (logits,)


def sample_actions(key: jax.Array, logits) -> jax.Array:
    """int32[B] for one head, int32[B, heads] (stacked) for several."""
    if not isinstance(logits, tuple | list):
        return jax.random.categorical(key, logits).astype(jnp.int32)
    keys = jax.random.split(key, len(logits))
    return jnp.stack([jax.random.categorical(k, head).astype(jnp.int32) for k, head in zip(keys, logits,
                                                                                         strict=True)], -1)


def greedy_actions(logits) -> jax.Array:
    """The most likely action, shaped like ``sample_actions``'."""
    if not isinstance(logits, tuple | list):
        return jnp.argmax(logits, -1).astype(jnp.int32)
    return jnp.stack([jnp.argmax(head, -1).astype(jnp.int32) for head in logits], -1)


def log_probability(logits, actions: jax.Array) -> jax.Array:
    """log pi(a): the sum over heads of each head's categorical log-probability; [...]."""
    heads = _heads(logits)
    per_head = actions[..., None] if not isinstance(logits, tuple | list) else actions
    total = 0.0
    for index, head in enumerate(heads):
        log_softmax = jax.nn.log_softmax(head, -1)
        total = total + jnp.take_along_axis(log_softmax, per_head[..., index, None], -1)[..., 0]
    return total


def entropy(logits) -> jax.Array:
    """Sum over heads of each head's categorical entropy; [...]."""
    total = 0.0
    for head in _heads(logits):
        log_softmax = jax.nn.log_softmax(head, -1)
        total = total - jnp.sum(jnp.exp(log_softmax) * log_softmax, -1)
    return total


# ---------------------------------------------------------------------------- networks
def reset_hidden(hidden, episode_start: jax.Array):
    """Zero every leaf of ``hidden`` ([B, ...]) in the rows where ``episode_start`` (bool[B])."""

    def reset(leaf):
        where = episode_start.reshape(episode_start.shape + (1,) * (leaf.ndim - episode_start.ndim))
        return jnp.where(where, jnp.zeros_like(leaf), leaf)

    return jax.tree.map(reset, hidden)


def flatten_observation(observation) -> jax.Array:
    """float32[B, F]: every leaf of the observation pytree flattened past the batch axis, concatenated.

    Leaves come in ``jax.tree.leaves`` order (dict keys sorted), so the layout is fixed for a
    given observation structure.
    """
    leaves = jax.tree.leaves(observation)
    batch = leaves[0].shape[0]
    return jnp.concatenate([jnp.reshape(leaf, (batch, -1)).astype(jnp.float32) for leaf in leaves], -1)


def _dense(features: int, scale: float) -> nn.Dense:
    # Orthogonal weights with a small policy-head scale keep the first policy near uniform
    # (the initialisation the PPO implementation studies found to matter).
    return nn.Dense(features, kernel_init=nn.initializers.orthogonal(scale), bias_init=nn.initializers.zeros)


def _policy_heads(features: jax.Array, action_dims) -> Any:
    if isinstance(action_dims, int):
        return _dense(action_dims, 0.01)(features)
    return tuple(_dense(int(n), 0.01)(features) for n in action_dims)


class MLPActorCritic(nn.Module):
    """Feed-forward actor-critic: separate tanh MLPs (64 x 2 by default) for the policy and the value.

    ``action_dims`` is an int (one head, logits ``[B, A]``) or a tuple (one ``[B, A_i]`` per head).
    The hidden state is a dummy ``zeros[B, 1]``, passed through unchanged.
    """

    action_dims: int | tuple[int, ...]
    hidden_sizes: tuple[int, ...] = (64, 64)
    recurrent: ClassVar[bool] = False

    def initialize_hidden(self, batch_size: int) -> jax.Array:
        return jnp.zeros((batch_size, 1), jnp.float32)

    @nn.compact
    def __call__(self, hidden, observation, episode_start):
        features = flatten_observation(observation)
        actor = features
        for size in self.hidden_sizes:
            actor = nn.tanh(_dense(size, math.sqrt(2))(actor))
        critic = features
        for size in self.hidden_sizes:
            critic = nn.tanh(_dense(size, math.sqrt(2))(critic))
        value = _dense(1, 1.0)(critic)[..., 0]
        return hidden, _policy_heads(actor, self.action_dims), value


class RecurrentMLPActorCritic(nn.Module):
    """A tanh MLP encoder, a GRU cell (reset to zeros at episode starts), then policy and value heads."""

    action_dims: int | tuple[int, ...]
    encoder_size: int = 64
    hidden_size: int = 64
    recurrent: ClassVar[bool] = True

    def initialize_hidden(self, batch_size: int) -> jax.Array:
        return jnp.zeros((batch_size, self.hidden_size), jnp.float32)

    @nn.compact
    def __call__(self, hidden, observation, episode_start):
        features = nn.tanh(_dense(self.encoder_size, math.sqrt(2))(flatten_observation(observation)))
        hidden = reset_hidden(hidden, episode_start)
        hidden, output = nn.GRUCell(features=self.hidden_size)(hidden, features)
        actor = nn.tanh(_dense(self.encoder_size, math.sqrt(2))(output))
        critic = nn.tanh(_dense(self.encoder_size, math.sqrt(2))(output))
        value = _dense(1, 1.0)(critic)[..., 0]
        return hidden, _policy_heads(actor, self.action_dims), value


def has_split_encoder(network) -> bool:
    """The network offers ``encode(observation) -> features`` and ``recurrent_step(hidden,
    features, episode_start) -> (hidden, logits, value)`` with ``__call__`` their composition."""
    return callable(getattr(network, "encode", None)) and callable(getattr(network, "recurrent_step", None))


def is_recurrent(network) -> bool:
    """Whether the loss must re-run ``network`` over time (unknown networks: yes, the safe choice)."""
    return bool(getattr(network, "recurrent", True))


# ---------------------------------------------------------------------------- advantages
def generalized_advantages(rewards, values, terminated, truncated, bootstrap_values, last_value, gamma: float,
                           gae_lambda: float):
    """GAE(lambda) advantages and value targets, time-major.

    rewards, values, terminated, truncated, bootstrap_values: [T, ...] for steps 0..T-1, where
    values[t] = V(s_t) and bootstrap_values[t] is the value to continue with when step t ends by
    truncation (V(final observation), or V(s_t) when the env gives none); last_value: [...] the
    value of the observation after the last step. Terminated steps continue with 0, truncated
    ones with ``bootstrap_values``, other steps with values[t + 1] (last_value at the end); the
    lambda-chain stops at every episode end. Returns (advantages, targets), both [T, ...].
    """
    rewards = jnp.asarray(rewards, jnp.float32)
    values = jnp.asarray(values, jnp.float32)
    terminated = jnp.asarray(terminated, bool)
    truncated = jnp.asarray(truncated, bool) & ~terminated
    done = terminated | truncated
    next_values = jnp.concatenate([values[1:], jnp.asarray(last_value, jnp.float32)[None]], 0)
    next_values = jnp.where(terminated, 0.0, jnp.where(truncated, jnp.asarray(bootstrap_values, jnp.float32),
                                                       next_values))
    deltas = rewards + gamma * next_values - values
    continuation = gamma * gae_lambda * (1.0 - done.astype(jnp.float32))

    def backward(advantage_after, step):
        delta, keep = step
        advantage = delta + keep * advantage_after
        return advantage, advantage

    _, advantages = jax.lax.scan(backward, jnp.zeros_like(deltas[0]), (deltas, continuation), reverse=True)
    return advantages, advantages + values


def episode_ends(terminated, truncated, bootstrap_truncated: bool):
    """(terminated, truncated) as GAE is to treat them (``PPOConfig.bootstrap_truncated``): as they are, or
    every truncated step terminal, as the reference does (its masks are 1 - done)."""
    if bootstrap_truncated:
        return terminated, truncated
    return jnp.asarray(terminated, bool) | jnp.asarray(truncated, bool), jnp.zeros_like(truncated, dtype=bool)


# ---------------------------------------------------------------------------- state
@struct.dataclass
class RunnerState:
    """Everything training carries from one update to the next (checkpoint this)."""

    params: Any
    opt_state: Any
    env_state: Any
    observation: Any  # [num_envs, ...] the observation the next step acts on
    hidden: Any  # [num_envs, ...] the network's state after the last step (reset happens inside the network)
    episode_start: jax.Array  # bool[num_envs]: ``observation`` is the first of an episode
    key: jax.Array
    update_index: jax.Array  # int32: updates done so far
    episode_return: jax.Array  # float32[num_envs]: undiscounted return of the running episode
    episode_length: jax.Array  # int32[num_envs]: steps of the running episode


@struct.dataclass
class Rollout:
    """One rollout, time-major ([T, num_envs, ...]), plus the hidden state it started from."""

    initial_hidden: Any  # [num_envs, ...]
    observation: Any
    episode_start: jax.Array  # bool
    action: jax.Array  # int32 [T, B] or [T, B, heads]
    log_prob: jax.Array
    value: jax.Array
    reward: jax.Array
    terminated: jax.Array  # bool
    truncated: jax.Array  # bool
    bootstrap_value: jax.Array  # the value a truncated step continues with
    last_value: jax.Array  # [B]: V of the observation after the last step
    completed_return: jax.Array  # return of the episode that ended at this step (0 where none)
    completed_length: jax.Array  # int32, same rule
    info: dict  # the requested info keys, float32 [T, B]


@struct.dataclass
class Batch:
    """What the loss needs; [T, B, ...] (sequences) or [N, ...] (shuffled transitions)."""

    observation: Any
    episode_start: jax.Array
    action: jax.Array
    log_prob: jax.Array
    value: jax.Array
    advantage: jax.Array
    target: jax.Array


def minibatches_along_envs(key: jax.Array, sequences, initial_hidden, num_minibatches: int):
    """Shuffle envs and cut them into minibatches of whole sequences.

    sequences: pytree of [T, B, ...]; initial_hidden: pytree of [B, ...]. Returns the pair
    reshaped to [M, T, B / M, ...] and [M, B / M, ...], the same env permutation for both.
    """
    num_envs = jax.tree.leaves(initial_hidden)[0].shape[0]
    permutation = jax.random.permutation(key, num_envs)
    per_minibatch = num_envs // num_minibatches

    def cut_sequences(leaf):
        leaf = jnp.take(leaf, permutation, axis=1)
        leaf = leaf.reshape((leaf.shape[0], num_minibatches, per_minibatch) + leaf.shape[2:])
        return jnp.swapaxes(leaf, 0, 1)

    def cut_hidden(leaf):
        leaf = jnp.take(leaf, permutation, axis=0)
        return leaf.reshape((num_minibatches, per_minibatch) + leaf.shape[1:])

    return jax.tree.map(cut_sequences, sequences), jax.tree.map(cut_hidden, initial_hidden)


def minibatches_of_transitions(key: jax.Array, sequences, num_minibatches: int):
    """Flatten [T, B, ...] to single transitions, shuffle, and cut into [M, T * B / M, ...]."""
    leaves = jax.tree.leaves(sequences)
    size = leaves[0].shape[0] * leaves[0].shape[1]
    permutation = jax.random.permutation(key, size)

    def cut(leaf):
        leaf = jnp.take(leaf.reshape((size,) + leaf.shape[2:]), permutation, axis=0)
        return leaf.reshape((num_minibatches, size // num_minibatches) + leaf.shape[1:])

    return jax.tree.map(cut, sequences)


def learning_rate_schedule(config: PPOConfig, steps_per_update: int):
    """The optimiser's learning rate against its gradient-step count (``steps_per_update`` per update)."""
    decay = config.learning_rate_decay_updates
    if decay == 0:
        return optax.constant_schedule(config.learning_rate)
    updates = config.num_updates if decay is None else decay
    return optax.linear_schedule(config.learning_rate, 0.0, updates * steps_per_update)


def _masked_mean(values, mask, count):
    return jnp.sum(jnp.where(mask, values, 0.0)) / jnp.maximum(count, 1).astype(jnp.float32)


# ---------------------------------------------------------------------------- trainer
class Trainer:
    """PPO on one env; build with ``make_trainer``.

    Jitted (``env_params`` defaults to the trainer's and is passed as a traced argument):

    - ``init(key) -> RunnerState``
    - ``update(runner_state) -> (runner_state, metrics)``: one rollout and its PPO epochs
    - ``run(runner_state, num_updates) -> (runner_state, metrics stacked over updates)``
    - ``train(key) -> (runner_state, metrics)``: ``config.num_updates`` updates in one jit
    - ``collect(runner_state) -> (runner_state, Rollout)``: one rollout, no learning

    Un-jitted with explicit env params, to build into the caller's own jit (a chunked
    training loop, ``vmap`` over seeds): ``pure_init(key, env_params)``,
    ``pure_update(runner_state, env_params)``, ``pure_collect``, ``pure_run(runner_state,
    env_params, num_updates)``, ``pure_train(key, env_params)``. ``evaluate_actions`` is the
    loss's re-run of the network. Same key, same bits: every random draw comes from the
    runner state's key, and the learning-rate schedule from the optimizer's step count.
    """

    def __init__(self, config: PPOConfig, env, env_params, network, info_keys: tuple[str, ...] = (),
                 unroll_epochs: bool | None = None):
        config.validate()
        self.config = config
        # Epochs x minibatches as straight-line code instead of lax.scan: measured on XLA's CPU
        # backend, a convolution's gradient inside a while loop ran 25x slower than outside one
        # (ExpoNetwork's encoder, 512 samples: 18 s against 0.75 s), so None unrolls on the CPU;
        # on a GPU the scan keeps compilation small.
        self.unroll_epochs = jax.default_backend() == "cpu" if unroll_epochs is None else bool(unroll_epochs)
        self.env = env
        self.env_params = env_params
        self.network = network
        self.info_keys = tuple(info_keys)
        self.recurrent = is_recurrent(network)
        steps_per_update = config.update_epochs * config.num_minibatches
        self.steps_per_update = steps_per_update
        self.learning_rate = learning_rate_schedule(config, steps_per_update)
        self.optimizer = optax.chain(optax.clip_by_global_norm(config.max_grad_norm),
                                     optax.adam(self.learning_rate, eps=1e-5))
        # env_params go in as arguments, never as closed-over constants: jaxcam's scene and
        # episode banks would otherwise be baked into (and copied by) every compiled program.
        self._init_jit = jax.jit(self.pure_init)
        self._update_jit = jax.jit(self.pure_update)
        self._collect_jit = jax.jit(self.pure_collect)
        self._run_jit = jax.jit(self.pure_run, static_argnames="num_updates")
        self._train_jit = jax.jit(self.pure_train)

    # -------------------------------------------------------------- public, jitted
    def _params(self, env_params):
        return self.env_params if env_params is None else env_params

    def init(self, key, env_params=None) -> RunnerState:
        """The runner state before the first update (envs reset, network initialised)."""
        return self._init_jit(key, self._params(env_params))

    def update(self, runner_state: RunnerState, env_params=None):
        """One PPO update: ``(runner_state, metrics)``."""
        return self._update_jit(runner_state, self._params(env_params))

    def collect(self, runner_state: RunnerState, env_params=None):
        """One rollout without learning: ``(runner_state, Rollout)``."""
        return self._collect_jit(runner_state, self._params(env_params))

    def run(self, runner_state: RunnerState, num_updates: int, env_params=None):
        """``num_updates`` (static) updates in one ``lax.scan``: ``(runner_state, metrics stacked over updates)``."""
        return self._run_jit(runner_state, self._params(env_params), num_updates=int(num_updates))

    def train(self, key, env_params=None):
        """The whole training, ``config.num_updates`` updates, inside one jit: ``(runner_state, metrics)``."""
        return self._train_jit(key, self._params(env_params))

    # -------------------------------------------------------------- public, pure (for the caller's own jit)
    def pure_train(self, key, env_params):
        return self.pure_run(self.pure_init(key, env_params), env_params, self.config.num_updates)

    def pure_run(self, runner_state: RunnerState, env_params, num_updates: int):
        return jax.lax.scan(lambda state, _: self.pure_update(state, env_params), runner_state, None,
                            length=num_updates)

    # -------------------------------------------------------------- several training seeds in one program
    def pure_init_seeds(self, keys, env_params) -> RunnerState:
        """``pure_init`` for each key of ``keys`` [S]: a runner state whose every leaf has a leading seed
        axis. The env params (scene and episode banks) are shared, not copied per seed."""
        # A loop over the seeds rather than vmap: init runs once, and under vmap the orthogonal
        # initialisers' batched QR hung XLA's CPU runtime inside the same program as the convolutions
        # (jax 0.10.2: a 2-seed ExpoNetwork init never returned; the same QR alone took 0.7 s).
        return jax.lax.map(lambda key: self.pure_init(key, env_params), keys)

    def pure_update_seeds(self, runner_states: RunnerState, env_params):
        """``pure_update`` of every seed at once (PureJaxRL's ``vmap(train)(keys)``): one compiled
        program, and a latency-bound step shared by all seeds; metrics get a leading seed axis."""
        return jax.vmap(self.pure_update, in_axes=(0, None))(runner_states, env_params)

    # -------------------------------------------------------------- pieces
    # An env with batched methods (``reset_batch(keys, params)``, ``step_batch(keys, states,
    # actions, params)``; e.g. jaxcam's size-bucketed banks, whose envs step on grids of several
    # shapes) steps its whole batch itself; any other env is vmapped here.
    def _reset_envs(self, key, env_params):
        keys = jax.random.split(key, self.config.num_envs)
        if hasattr(self.env, "reset_batch"):
            return self.env.reset_batch(keys, env_params)
        return jax.vmap(self.env.reset, in_axes=(0, None))(keys, env_params)

    def _step_envs(self, key, env_state, action, env_params):
        keys = jax.random.split(key, self.config.num_envs)
        if hasattr(self.env, "step_batch"):
            return self.env.step_batch(keys, env_state, action, env_params)
        return jax.vmap(self.env.step, in_axes=(0, 0, 0, None))(keys, env_state, action, env_params)

    def _check_heads(self, logits):
        expected = action_dimensions(self.env.action_space(self.env_params))
        got = tuple(head.shape[-1] for head in _heads(logits))
        if isinstance(logits, tuple | list):
            if not isinstance(expected, tuple) or got != expected:
                raise ValueError(f"the network has action heads {got}, the env's action space has {expected}")
        elif isinstance(expected, tuple) or got[0] != expected:
            raise ValueError(f"the network has one action head of {got[0]}, the env's action space has {expected}; "
                             "give the network a tuple of action dims for a MultiDiscrete space")

    def pure_init(self, key, env_params) -> RunnerState:
        network_key, env_key, runner_key = jax.random.split(key, 3)
        observation, env_state = self._reset_envs(env_key, env_params)
        num_envs = self.config.num_envs
        hidden = self.network.initialize_hidden(num_envs)
        episode_start = jnp.ones(num_envs, bool)
        params = self.network.init(network_key, hidden, observation, episode_start)
        _, logits, _ = jax.eval_shape(self.network.apply, params, hidden, observation, episode_start)
        self._check_heads(logits)
        return RunnerState(
            params=params, opt_state=self.optimizer.init(params), env_state=env_state, observation=observation,
            hidden=hidden, episode_start=episode_start, key=runner_key, update_index=jnp.zeros((), jnp.int32),
            episode_return=jnp.zeros(num_envs, jnp.float32), episode_length=jnp.zeros(num_envs, jnp.int32),
        )

    def pure_collect(self, runner_state: RunnerState, env_params):
        network, params = self.network, runner_state.params

        def step(carry, _):
            env_state, observation, hidden, episode_start, key, episode_return, episode_length = carry
            key, action_key, step_key = jax.random.split(key, 3)
            new_hidden, logits, value = network.apply(params, hidden, observation, episode_start)
            action = sample_actions(action_key, logits)
            next_observation, env_state, reward, terminated, truncated, info = self._step_envs(
                step_key, env_state, action, env_params)
            terminated = jnp.asarray(terminated, bool)
            truncated = jnp.asarray(truncated, bool) & ~terminated
            done = terminated | truncated
            if isinstance(info, Mapping) and FINAL_OBSERVATION in info:
                # Only pay for the second network call on steps where some env truncates
                # (outside vmap the cond really branches).
                final_value = jax.lax.cond(
                    jnp.any(truncated),
                    lambda: network.apply(params, new_hidden, info[FINAL_OBSERVATION], jnp.zeros_like(done))[2],
                    lambda: value,
                )
                bootstrap_value = jnp.where(truncated, final_value, value)
            else:
                bootstrap_value = value  # no final observation: V(s_{t+1}) estimated by V(s_t)
            missing = [name for name in self.info_keys if not (isinstance(info, Mapping) and name in info)]
            if missing:
                raise ValueError(f"info_keys {missing} are not in the env's info; it has "
                                 f"{sorted(info) if isinstance(info, Mapping) else 'no dict'}")
            reward = jnp.asarray(reward, jnp.float32)
            running_return = episode_return + reward
            running_length = episode_length + 1
            transition = dict(
                observation=observation, episode_start=episode_start, action=action,
                log_prob=log_probability(logits, action), value=value, reward=reward, terminated=terminated,
                truncated=truncated, bootstrap_value=bootstrap_value,
                completed_return=jnp.where(done, running_return, 0.0),
                completed_length=jnp.where(done, running_length, 0),
                info={name: jnp.asarray(info[name], jnp.float32) for name in self.info_keys},
            )
            carry = (env_state, next_observation, new_hidden, done, key, jnp.where(done, 0.0, running_return),
                     jnp.where(done, 0, running_length))
            return carry, transition

        carry = (runner_state.env_state, runner_state.observation, runner_state.hidden, runner_state.episode_start,
                 runner_state.key, runner_state.episode_return, runner_state.episode_length)
        carry, transitions = jax.lax.scan(step, carry, None, length=self.config.num_steps)
        env_state, observation, hidden, episode_start, key, episode_return, episode_length = carry
        _, _, last_value = network.apply(params, hidden, observation, episode_start)
        rollout = Rollout(initial_hidden=runner_state.hidden, last_value=last_value, **transitions)
        runner_state = runner_state.replace(env_state=env_state, observation=observation, hidden=hidden,
                                            episode_start=episode_start, key=key, episode_return=episode_return,
                                            episode_length=episode_length)
        return runner_state, rollout

    def evaluate_actions(self, params, initial_hidden, observation, episode_start, action):
        """(log_prob, entropy, value) of stored actions, as the loss computes them.

        Recurrent networks: inputs are [T, B, ...] and the network re-runs over time from
        ``initial_hidden`` ([B, ...]) with the stored ``episode_start`` flags. Feed-forward
        networks: inputs are any [N, ...] batch of transitions (``initial_hidden`` is unused).
        """
        if not self.recurrent:
            size = episode_start.shape[0]
            _, logits, value = self.network.apply(params, self.network.initialize_hidden(size), observation,
                                                  episode_start)
            return log_probability(logits, action), entropy(logits), value

        if has_split_encoder(self.network):
            # The encoder sees no hidden state: run it once on all [T * B] observations and
            # scan only the recurrent step (one big batched CNN instead of T small ones).
            steps, batch = episode_start.shape[:2]
            flat = jax.tree_util.tree_map(lambda leaf: leaf.reshape((steps * batch,) + leaf.shape[2:]), observation)
            features = self.network.apply(params, flat, method="encode")
            features = features.reshape((steps, batch) + features.shape[1:])

            def recurrent_step(hidden, inputs):
                features_t, start_t, action_t = inputs
                hidden, logits, value = self.network.apply(params, hidden, features_t, start_t, method="recurrent_step")
                return hidden, (log_probability(logits, action_t), entropy(logits), value)

            _, outputs = jax.lax.scan(recurrent_step, initial_hidden, (features, episode_start, action))
            return outputs

        def step(hidden, inputs):
            observation_t, start_t, action_t = inputs
            hidden, logits, value = self.network.apply(params, hidden, observation_t, start_t)
            return hidden, (log_probability(logits, action_t), entropy(logits), value)

        _, outputs = jax.lax.scan(step, initial_hidden, (observation, episode_start, action))
        return outputs

    def clip_range(self, update_index):
        """The PPO clip range at update ``update_index`` (``PPOConfig.clip_decay``)."""
        config = self.config
        if not config.clip_decay:
            return jnp.float32(config.clip_epsilon)
        rate = self.learning_rate(update_index * self.steps_per_update) / config.learning_rate
        return jnp.asarray(config.clip_epsilon * rate, jnp.float32)

    def _loss(self, params, minibatch: Batch, initial_hidden, clip):
        config = self.config
        log_prob, entropies, value = self.evaluate_actions(params, initial_hidden, minibatch.observation,
                                                           minibatch.episode_start, minibatch.action)
        clipped_value = minibatch.value + jnp.clip(value - minibatch.value, -clip, clip)
        value_loss = 0.5 * jnp.mean(jnp.maximum(jnp.square(value - minibatch.target),
                                                jnp.square(clipped_value - minibatch.target)))
        log_ratio = log_prob - minibatch.log_prob
        ratio = jnp.exp(log_ratio)
        advantage = minibatch.advantage
        if config.normalize_advantages:
            advantage = (advantage - advantage.mean()) / (advantage.std() + 1e-8)
        policy_loss = -jnp.mean(jnp.minimum(ratio * advantage, jnp.clip(ratio, 1.0 - clip, 1.0 + clip) * advantage))
        mean_entropy = jnp.mean(entropies)
        total_loss = policy_loss + config.value_coefficient * value_loss - config.entropy_coefficient * mean_entropy
        metrics = dict(
            total_loss=total_loss, value_loss=value_loss, policy_loss=policy_loss, entropy=mean_entropy,
            # The low-variance estimator of KL(old || new) (Schulman's k3).
            approx_kl=jnp.mean((ratio - 1.0) - log_ratio),
            clip_fraction=jnp.mean((jnp.abs(ratio - 1.0) > clip).astype(jnp.float32)),
        )
        return total_loss, metrics

    def pure_update(self, runner_state: RunnerState, env_params):
        config = self.config
        update_index = runner_state.update_index
        runner_state, rollout = self.pure_collect(runner_state, env_params)
        terminated, truncated = episode_ends(rollout.terminated, rollout.truncated, config.bootstrap_truncated)
        advantages, targets = generalized_advantages(
            rollout.reward, rollout.value, terminated, truncated, rollout.bootstrap_value,
            rollout.last_value, config.gamma, config.gae_lambda)
        clip = self.clip_range(update_index)
        batch = Batch(observation=rollout.observation, episode_start=rollout.episode_start, action=rollout.action,
                      log_prob=rollout.log_prob, value=rollout.value, advantage=advantages, target=targets)
        key, epochs_key = jax.random.split(runner_state.key)
        gradient = jax.grad(self._loss, has_aux=True)

        def minibatch_step(carry, minibatch):
            params, opt_state = carry
            minibatch, hidden = minibatch
            grads, metrics = gradient(params, minibatch, hidden, clip)
            # Before clipping to max_grad_norm: how much of each step the clip keeps is max_grad_norm / this.
            metrics = {**metrics, "gradient_norm": optax.global_norm(grads)}
            updates, opt_state = self.optimizer.update(grads, opt_state, params)
            return (optax.apply_updates(params, updates), opt_state), metrics

        def epoch(carry, epoch_key):
            if self.recurrent:
                minibatches = minibatches_along_envs(epoch_key, batch, rollout.initial_hidden, config.num_minibatches)
            else:
                flat = minibatches_of_transitions(epoch_key, batch, config.num_minibatches)
                minibatches = (flat, jnp.zeros(config.num_minibatches))  # no hidden to carry
            if not self.unroll_epochs:
                return jax.lax.scan(minibatch_step, carry, minibatches)
            rows = []
            for index in range(config.num_minibatches):
                carry, row = minibatch_step(carry, jax.tree_util.tree_map(lambda leaf, i=index: leaf[i], minibatches))
                rows.append(row)
            return carry, jax.tree_util.tree_map(lambda *values: jnp.stack(values), *rows)

        epoch_keys = jax.random.split(epochs_key, config.update_epochs)
        carry = (runner_state.params, runner_state.opt_state)
        if self.unroll_epochs:
            rows = []
            for index in range(config.update_epochs):
                carry, row = epoch(carry, epoch_keys[index])
                rows.append(row)
            loss_metrics = jax.tree_util.tree_map(lambda *values: jnp.stack(values), *rows)
        else:
            carry, loss_metrics = jax.lax.scan(epoch, carry, epoch_keys)
        params, opt_state = carry
        done = rollout.terminated | rollout.truncated
        episodes_done = jnp.sum(done.astype(jnp.int32))
        metrics = {name: jnp.mean(value) for name, value in loss_metrics.items()}
        metrics.update(
            learning_rate=jnp.asarray(self.learning_rate(update_index * self.steps_per_update), jnp.float32),
            clip_range=clip,
            mean_reward=jnp.mean(rollout.reward),
            episodes_done=episodes_done,
            episode_return=_masked_mean(rollout.completed_return, done, episodes_done),
            episode_length=_masked_mean(rollout.completed_length.astype(jnp.float32), done, episodes_done),
            frames=(update_index + 1) * config.batch_size,
        )
        for name in self.info_keys:
            metrics[name] = _masked_mean(rollout.info[name], done, episodes_done)
        runner_state = runner_state.replace(params=params, opt_state=opt_state, key=key,
                                            update_index=update_index + 1)
        return runner_state, metrics


def seed_slice(tree, index: int):
    """Seed ``index`` of a pytree with a leading seed axis (arrays or ``jax.ShapeDtypeStruct``s)."""
    return jax.tree_util.tree_map(lambda leaf: _abstract(leaf, leaf.shape[1:]) if _is_abstract(leaf)
                                  else leaf[index], tree)


def add_seed_axis(tree):
    """``tree`` as the only seed of a pytree with a leading seed axis (arrays or ``jax.ShapeDtypeStruct``s)."""
    return jax.tree_util.tree_map(lambda leaf: _abstract(leaf, (1, *leaf.shape)) if _is_abstract(leaf)
                                  else jnp.expand_dims(leaf, 0), tree)


def _is_abstract(leaf) -> bool:
    return isinstance(leaf, jax.ShapeDtypeStruct)


def _abstract(leaf: jax.ShapeDtypeStruct, shape) -> jax.ShapeDtypeStruct:
    return jax.ShapeDtypeStruct(shape, leaf.dtype)


def make_trainer(config: PPOConfig, env, env_params, network, info_keys: tuple[str, ...] = (),
                 unroll_epochs: bool | None = None) -> Trainer:
    """A ``Trainer`` for ``network`` on ``env`` (see the module docstring for the protocols).

    ``info_keys`` name entries of the step's info whose mean over the steps where an episode
    ended goes into the metrics (jaxcam: success, spl, progress, ppl, motor_use).
    ``unroll_epochs``: run the epochs and minibatches as unrolled code (None: on the CPU only).
    """
    return Trainer(config, env, env_params, network, info_keys, unroll_epochs)


def windowed_episode_return(episode_return, episodes_done, window: int = 10) -> np.ndarray:
    """Mean return of the episodes that finished within each run of ``window`` updates (NumPy, off the hot path).

    ``episode_return`` and ``episodes_done`` are the per-update metrics; entry ``i`` of the result
    covers updates ``i .. i + window - 1`` (so it belongs to update ``i + window - 1``), 0 where none ended.
    """
    counts = np.asarray(episodes_done, np.float64)
    returns = np.asarray(episode_return, np.float64) * counts
    kernel = np.ones(window)
    return np.convolve(returns, kernel, "valid") / np.maximum(np.convolve(counts, kernel, "valid"), 1.0)


@partial(jax.jit, static_argnames=("env", "network", "num_envs", "num_steps", "greedy"))
def evaluate_policy(key, params, env, env_params, network, num_envs: int, num_steps: int, greedy: bool = False):
    """Mean undiscounted return and count of the episodes that end within ``num_steps`` steps of fresh envs."""
    reset_key, key = jax.random.split(key)
    observation, env_state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(reset_key, num_envs),
                                                                    env_params)

    def step(carry, _):
        env_state, observation, hidden, episode_start, key, running, total, count = carry
        key, action_key, step_key = jax.random.split(key, 3)
        hidden, logits, _ = network.apply(params, hidden, observation, episode_start)
        action = greedy_actions(logits) if greedy else sample_actions(action_key, logits)
        observation, env_state, reward, terminated, truncated, _ = jax.vmap(
            env.step, in_axes=(0, 0, 0, None))(jax.random.split(step_key, num_envs), env_state, action, env_params)
        done = jnp.asarray(terminated, bool) | jnp.asarray(truncated, bool)
        running = running + jnp.asarray(reward, jnp.float32)
        total = total + jnp.sum(jnp.where(done, running, 0.0))
        count = count + jnp.sum(done.astype(jnp.int32))
        return (env_state, observation, hidden, done, key, jnp.where(done, 0.0, running), total, count), None

    carry = (env_state, observation, network.initialize_hidden(num_envs), jnp.ones(num_envs, bool), key,
             jnp.zeros(num_envs, jnp.float32), jnp.zeros((), jnp.float32), jnp.zeros((), jnp.int32))
    carry, _ = jax.lax.scan(step, carry, None, length=num_steps)
    total, count = carry[-2], carry[-1]
    return total / jnp.maximum(count, 1).astype(jnp.float32), count
