"""The generic PPO (jaxcam.ppo): GAE, truncation bootstrapping, recurrence, action heads, determinism, CartPole."""

import dataclasses

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from jaxcam import spaces
from jaxcam.ppo import (
    MLPActorCritic,
    PPOConfig,
    RecurrentMLPActorCritic,
    action_dimensions,
    entropy,
    evaluate_policy,
    generalized_advantages,
    learning_rate_schedule,
    log_probability,
    make_trainer,
    minibatches_along_envs,
    minibatches_of_transitions,
    sample_actions,
    windowed_episode_return,
)


# ---------------------------------------------------------------------------- toy environments
@struct.dataclass
class ToyState:
    time: jax.Array  # int32 steps into the episode
    cue: jax.Array  # int32 a random bit drawn at every step / reset


class ConstantRewardEnv:
    """Reward 1 every step, never terminates, truncated after ``horizon`` steps.

    ``observation`` is "ones" (a constant, so V cannot tell the time) or "time" (time / horizon,
    so the final observation differs from the next episode's first). ``ending`` is "truncate"
    (with ``info["final_observation"]`` if ``final_observation``) or "terminate" (the wrong
    treatment, as a control).
    """

    def __init__(self, horizon=10, final_observation=True, observation="ones", ending="truncate"):
        self.horizon = horizon
        self.final_observation = final_observation
        self.observation_kind = observation
        self.ending = ending

    def action_space(self, params=None):
        return spaces.Discrete(2)

    def _observe(self, time):
        if self.observation_kind == "ones":
            return jnp.ones(1, jnp.float32)
        return jnp.full(1, time / self.horizon, jnp.float32)

    def reset(self, key, params):
        return self._observe(jnp.int32(0)), ToyState(time=jnp.int32(0), cue=jnp.int32(0))

    def step(self, key, state, action, params):
        self.traces = getattr(self, "traces", 0) + 1  # counts tracings (a Python side effect)
        time = state.time + 1
        ended = time >= self.horizon
        info = {"time_at_step": time.astype(jnp.float32)}
        if self.final_observation:
            info["final_observation"] = self._observe(time)
        state = ToyState(time=jnp.where(ended, 0, time), cue=state.cue)
        terminated, truncated = (ended, jnp.bool_(False)) if self.ending == "terminate" else (jnp.bool_(False), ended)
        reward = jnp.float32(1.0) if params is None else params.reward
        return self._observe(state.time), state, reward, terminated, truncated, info


@struct.dataclass
class RewardParams:
    reward: jax.Array


class TwoHeadEnv:
    """A MultiDiscrete((3, 2)) action; reward 0.5 for head 0 choosing 2, 0.5 for head 1 matching the cue bit.

    Dict observation (a pytree); truncated after 4 steps. Random play earns 0.5/3 + 0.25 = 0.417 a step.
    """

    def action_space(self, params=None):
        return spaces.MultiDiscrete((3, 2))

    def _observe(self, state):
        return {"cue": jax.nn.one_hot(state.cue, 2), "time": state.time}

    def reset(self, key, params):
        state = ToyState(time=jnp.int32(0), cue=jax.random.randint(key, (), 0, 2))
        return self._observe(state), state

    def step(self, key, state, action, params):
        assert action.shape == (2,) and action.dtype == jnp.int32, (action.shape, action.dtype)
        reward = 0.5 * (action[0] == 2) + 0.5 * (action[1] == state.cue)
        time = state.time + 1
        truncated = time >= 4
        state = ToyState(time=jnp.where(truncated, 0, time), cue=jax.random.randint(key, (), 0, 2))
        return self._observe(state), state, reward.astype(jnp.float32), jnp.bool_(False), truncated, {}


class CueMemoryEnv:
    """Episodes of 3 steps: the cue bit is shown on the first observation only; the last step pays 1 for
    naming it. A memoryless policy earns 0.5 a step-3 on average; a recurrent one can earn 1.
    Episodes end by termination, so GAE cuts there.
    """

    def action_space(self, params=None):
        return spaces.Discrete(2)

    def _observe(self, state):
        shown = jnp.where(state.time == 0, jax.nn.one_hot(state.cue, 2), jnp.zeros(2))
        return jnp.concatenate([shown, jax.nn.one_hot(state.time, 3)])

    def reset(self, key, params):
        state = ToyState(time=jnp.int32(0), cue=jax.random.randint(key, (), 0, 2))
        return self._observe(state), state

    def step(self, key, state, action, params):
        last = state.time == 2
        reward = jnp.where(last, (action == state.cue).astype(jnp.float32), 0.0)
        reset = ToyState(time=jnp.int32(0), cue=jax.random.randint(key, (), 0, 2))
        moved = ToyState(time=state.time + 1, cue=state.cue)
        state = jax.tree.map(lambda a, b: jnp.where(last, a, b), reset, moved)
        return self._observe(state), state, reward, last, jnp.bool_(False), {"success": reward}


def _as_numpy(leaf) -> np.ndarray:
    if jnp.issubdtype(jnp.asarray(leaf).dtype, jax.dtypes.prng_key):
        leaf = jax.random.key_data(leaf)
    return np.asarray(leaf)


def _tree_equal(a, b) -> bool:
    """Bit-identical pytrees (PRNG keys compared by their data)."""
    return all(jax.tree.leaves(jax.tree.map(lambda x, y: bool(np.array_equal(_as_numpy(x), _as_numpy(y))), a, b)))


# ---------------------------------------------------------------------------- GAE
def _reference_gae(rewards, values, terminated, truncated, bootstrap, last_value, gamma, gae_lambda):
    steps = len(rewards)
    advantages = np.zeros(steps)
    running = 0.0
    for t in reversed(range(steps)):
        if terminated[t]:
            next_value, keep = 0.0, 0.0
        elif truncated[t]:
            next_value, keep = bootstrap[t], 0.0
        else:
            next_value, keep = (values[t + 1] if t + 1 < steps else last_value), 1.0
        running = rewards[t] + gamma * next_value - values[t] + gamma * gae_lambda * keep * running
        advantages[t] = running
    return advantages, advantages + values


def test_gae_matches_numpy_reference():
    gamma, gae_lambda = 0.9, 0.8
    rewards = np.array([1.0, 2.0, 0.5, -1.0, 0.0, 3.0, 1.0, 2.0])
    values = np.array([0.5, 1.0, 2.0, 1.5, 0.2, 0.7, 1.1, 0.3])
    terminated = np.array([0, 1, 0, 0, 0, 0, 0, 0], bool)  # step 1 ends by termination
    truncated = np.array([0, 0, 0, 1, 0, 1, 0, 0], bool)  # step 3 truncated (final value given), step 5 (none)
    final_value = 4.0
    bootstrap = values.copy()
    bootstrap[3] = final_value  # V(final observation) at step 3; step 5 falls back on V(s_5)
    last_value = 0.9
    advantages, targets = generalized_advantages(rewards, values, terminated, truncated, bootstrap, last_value,
                                                 gamma, gae_lambda)
    expected_advantages, expected_targets = _reference_gae(rewards, values, terminated, truncated, bootstrap,
                                                           last_value, gamma, gae_lambda)
    np.testing.assert_allclose(advantages, expected_advantages, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(targets, expected_targets, rtol=1e-6, atol=1e-6)
    # Hand values at the episode ends: no chain through them.
    assert advantages[1] == pytest.approx(2.0 - 1.0)  # terminated: r - V
    assert advantages[3] == pytest.approx(-1.0 + gamma * final_value - 1.5)  # truncated: r + gamma V(final) - V
    assert advantages[5] == pytest.approx(3.0 + gamma * 0.7 - 0.7)  # truncated, no final obs: V(s_t) stands in
    assert advantages[7] == pytest.approx(2.0 + gamma * last_value - 0.3)
    # Batched [T, B] gives the same per column.
    stacked = [np.stack([x, x[::-1]], 1) for x in (rewards, values, terminated, truncated, bootstrap)]
    batched, _ = generalized_advantages(*stacked, np.array([last_value, 0.1]), gamma, gae_lambda)
    np.testing.assert_allclose(batched[:, 0], expected_advantages, rtol=1e-6, atol=1e-6)
    reversed_reference, _ = _reference_gae(*(x[:, 1] for x in stacked), 0.1, gamma, gae_lambda)
    np.testing.assert_allclose(batched[:, 1], reversed_reference, rtol=1e-6, atol=1e-6)


def test_truncation_targets_keep_the_infinite_horizon_fixed_point():
    # Reward 1 forever, truncation every 10 steps: the true value is 1 / (1 - gamma) at every step,
    # and with V at that value the bootstrapped targets must reproduce it; as terminal they would not.
    gamma, horizon, steps = 0.99, 10, 40
    true_value = 1.0 / (1.0 - gamma)
    ends = (np.arange(steps) % horizon) == horizon - 1
    values = np.full(steps, true_value)
    rewards = np.ones(steps)
    for gae_lambda in (0.95, 1.0):
        _, targets = generalized_advantages(rewards, values, np.zeros(steps, bool), ends, values, true_value, gamma,
                                            gae_lambda)
        np.testing.assert_allclose(targets, true_value, rtol=1e-5)
    # As terminal, the Monte-Carlo (lambda = 1) target at an episode's start is the 10-step sum instead.
    _, as_terminal = generalized_advantages(rewards, values, ends, np.zeros(steps, bool), values, true_value, gamma,
                                            1.0)
    np.testing.assert_allclose(as_terminal[0], (1 - gamma**horizon) / (1 - gamma), rtol=1e-5)
    assert as_terminal[horizon - 1] == pytest.approx(1.0)


def _value_of_ones(trainer, runner_state):
    network = trainer.network
    return float(network.apply(runner_state.params, network.initialize_hidden(1), jnp.ones((1, 1)),
                               jnp.ones(1, bool))[2][0])


@pytest.mark.parametrize("final_observation, ending", [(True, "truncate"), (False, "truncate"),
                                                       pytest.param(True, "terminate", marks=pytest.mark.slow)])
def test_truncation_bootstrap_learns_the_infinite_horizon_value(final_observation, ending):
    gamma, horizon = 0.9, 10
    env = ConstantRewardEnv(horizon, final_observation=final_observation, ending=ending)
    config = PPOConfig(num_envs=4, num_steps=20, total_frames=4 * 20 * 150, update_epochs=4, num_minibatches=2,
                       learning_rate=1e-2, learning_rate_decay_updates=0, gamma=gamma, max_grad_norm=10.0,
                       bootstrap_truncated=True)
    trainer = make_trainer(config, env, None, MLPActorCritic(2, hidden_sizes=(8,)))
    runner_state, metrics = trainer.train(jax.random.key(0))
    value = _value_of_ones(trainer, runner_state)
    infinite, ten_steps = 1 / (1 - gamma), (1 - gamma**horizon) / (1 - gamma)
    if ending == "truncate":
        assert value == pytest.approx(infinite, abs=0.5), value  # 10, not the 6.5 of ten steps
    else:
        assert value < ten_steps, value  # as terminal: a mix of the 1..10-step sums
    assert int(metrics["episodes_done"].sum()) == config.num_updates * config.batch_size // horizon


def test_rollout_bootstraps_with_the_final_observation_value():
    horizon = 5
    config = PPOConfig(num_envs=2, num_steps=12, total_frames=24, num_minibatches=2)
    network = MLPActorCritic(2, hidden_sizes=(8,))
    for final_observation in (True, False):
        env = ConstantRewardEnv(horizon, final_observation=final_observation, observation="time")
        trainer = make_trainer(config, env, None, network)
        runner_state = trainer.init(jax.random.key(1))
        _, rollout = trainer.collect(runner_state)
        truncated = np.asarray(rollout.truncated)
        assert truncated.sum() == 2 * 2 and not np.asarray(rollout.terminated).any()
        final_value = float(network.apply(runner_state.params, network.initialize_hidden(1), jnp.ones((1, 1)),
                                          jnp.zeros(1, bool))[2][0])
        bootstrap, value = np.asarray(rollout.bootstrap_value), np.asarray(rollout.value)
        expected = final_value if final_observation else value[truncated]
        np.testing.assert_allclose(bootstrap[truncated], expected, rtol=1e-6)
        np.testing.assert_array_equal(bootstrap[~truncated], value[~truncated])
        # The obs after a truncation is the next episode's first (time 0), flagged as an episode start.
        starts = np.asarray(rollout.episode_start)
        np.testing.assert_array_equal(starts[1:], truncated[:-1])
        np.testing.assert_array_equal(np.asarray(rollout.observation)[1:][truncated[:-1]], 0.0)


@pytest.mark.slow
def test_seeds_vmapped_in_one_program_equal_separate_runs():
    config = PPOConfig(num_envs=4, num_steps=8, total_frames=4 * 8 * 2, num_minibatches=2)
    trainer = make_trainer(config, CueMemoryEnv(), None, RecurrentMLPActorCritic(2, encoder_size=8, hidden_size=8))
    keys = jax.random.split(jax.random.key(5), 3)
    together = jax.jit(trainer.pure_init_seeds)(keys, None)
    update = jax.jit(trainer.pure_update_seeds)
    for _ in range(config.num_updates):
        together, metrics = update(together, None)
    assert metrics["total_loss"].shape == (3,)
    for seed in range(3):
        alone = trainer.init(keys[seed])
        for _ in range(config.num_updates):
            alone, _ = trainer.update(alone)
        chex.assert_trees_all_close(jax.tree_util.tree_map(lambda leaf, s=seed: leaf[s], together.params),
                                    alone.params, rtol=1e-5, atol=1e-6)
    # Different seeds learn different weights.
    assert not np.allclose(jax.tree_util.tree_leaves(together.params)[0][0],
                           jax.tree_util.tree_leaves(together.params)[0][1])


def test_env_params_are_traced_arguments_not_constants():
    env = ConstantRewardEnv(5)
    config = PPOConfig(num_envs=2, num_steps=4, total_frames=8, num_minibatches=2)
    trainer = make_trainer(config, env, RewardParams(jnp.float32(2.0)), MLPActorCritic(2, hidden_sizes=(4,)))
    runner_state = trainer.init(jax.random.key(0))
    traces = getattr(env, "traces", 0)
    _, rollout = trainer.collect(runner_state)
    _, other = trainer.collect(runner_state, RewardParams(jnp.float32(-3.0)))
    np.testing.assert_array_equal(rollout.reward, 2.0)
    np.testing.assert_array_equal(other.reward, -3.0)
    assert env.traces == traces + 1  # new params, same program


def test_episode_metrics_and_info_keys():
    horizon = 5
    env = ConstantRewardEnv(horizon, observation="time")
    config = PPOConfig(num_envs=2, num_steps=10, total_frames=40, num_minibatches=2)
    trainer = make_trainer(config, env, None, MLPActorCritic(2, hidden_sizes=(8,)), info_keys=("time_at_step",))
    _, metrics = trainer.train(jax.random.key(0))
    np.testing.assert_array_equal(metrics["episodes_done"], [4, 4])
    np.testing.assert_allclose(metrics["episode_return"], horizon)
    np.testing.assert_allclose(metrics["episode_length"], horizon)
    np.testing.assert_allclose(metrics["time_at_step"], horizon)  # info mean over the steps where episodes end
    np.testing.assert_array_equal(metrics["frames"], [20, 40])
    np.testing.assert_allclose(metrics["mean_reward"], 1.0)
    assert float(metrics["learning_rate"][0]) == pytest.approx(config.learning_rate)
    # No episode ends in the first rollout: zeros, not NaN.
    long_env = ConstantRewardEnv(horizon=15, observation="time")
    trainer = make_trainer(config, long_env, None, MLPActorCritic(2, hidden_sizes=(8,)), info_keys=("time_at_step",))
    _, metrics = trainer.train(jax.random.key(0))
    for name in ("episode_return", "episode_length", "time_at_step"):
        assert float(metrics[name][0]) == 0.0 and np.isfinite(np.asarray(metrics[name])).all()
    assert int(metrics["episodes_done"][0]) == 0 and int(metrics["episodes_done"][1]) == 2
    assert float(metrics["episode_return"][1]) == 15.0
    expected_keys = {"total_loss", "value_loss", "policy_loss", "entropy", "approx_kl", "clip_fraction",
                     "gradient_norm", "learning_rate", "clip_range", "mean_reward", "episodes_done", "episode_return",
                     "episode_length", "frames", "time_at_step"}
    assert set(metrics) == expected_keys
    with pytest.raises(ValueError, match="not_there"):
        make_trainer(config, env, None, MLPActorCritic(2), info_keys=("not_there",)).train(jax.random.key(0))


# ---------------------------------------------------------------------------- recurrence
def test_recurrent_network_resets_hidden_at_episode_start():
    network = RecurrentMLPActorCritic(3, encoder_size=8, hidden_size=6)
    observation = jax.random.normal(jax.random.key(0), (4, 5))
    hidden = jax.random.normal(jax.random.key(1), (4, 6))
    starts = jnp.array([True, False, True, False])
    params = jax.jit(network.init)(jax.random.key(2), network.initialize_hidden(4), observation, starts)
    assert network.initialize_hidden(4).shape == (4, 6) and not network.initialize_hidden(4).any()
    apply = jax.jit(network.apply)
    with_starts = apply(params, hidden, observation, starts)
    from_zeros = apply(params, jnp.zeros_like(hidden), observation, jnp.zeros(4, bool))
    without_starts = apply(params, hidden, observation, jnp.zeros(4, bool))
    for got, zero, kept in zip(jax.tree.leaves(with_starts), jax.tree.leaves(from_zeros),
                               jax.tree.leaves(without_starts), strict=True):
        np.testing.assert_allclose(got[np.array([0, 2])], zero[np.array([0, 2])], rtol=1e-6)
        np.testing.assert_allclose(got[np.array([1, 3])], kept[np.array([1, 3])], rtol=1e-6)
        assert not np.allclose(got[np.array([0, 2])], kept[np.array([0, 2])])


def test_minibatches_keep_whole_env_sequences():
    steps, num_envs, num_minibatches = 5, 8, 4
    env_index = np.broadcast_to(np.arange(num_envs), (steps, num_envs))
    time_index = np.broadcast_to(np.arange(steps)[:, None], (steps, num_envs))
    sequences = {"env": jnp.asarray(env_index), "time": jnp.asarray(time_index),
                 "wide": jnp.asarray(env_index[..., None] * np.ones(3))}
    hidden = jnp.asarray(np.arange(num_envs)[:, None] * np.ones((1, 2)))
    cut, cut_hidden = minibatches_along_envs(jax.random.key(3), sequences, hidden, num_minibatches)
    assert cut["env"].shape == (num_minibatches, steps, num_envs // num_minibatches)
    assert cut["wide"].shape == (num_minibatches, steps, num_envs // num_minibatches, 3)
    assert cut_hidden.shape == (num_minibatches, num_envs // num_minibatches, 2)
    env_of_column = np.asarray(cut["env"])[:, 0, :]
    assert (np.asarray(cut["env"]) == env_of_column[:, None, :]).all()  # one env per column, all its steps
    np.testing.assert_array_equal(np.asarray(cut["time"]), np.broadcast_to(np.arange(steps)[None, :, None],
                                                                           cut["time"].shape))  # time order kept
    np.testing.assert_array_equal(np.asarray(cut_hidden)[..., 0], env_of_column)  # hidden follows its env
    assert sorted(env_of_column.ravel().tolist()) == list(range(num_envs))
    assert env_of_column.ravel().tolist() != list(range(num_envs))  # it is shuffled
    # Feed-forward minibatches: a permutation of all transitions.
    flat = minibatches_of_transitions(jax.random.key(3), sequences, num_minibatches)
    pairs = sorted(zip(np.asarray(flat["env"]).ravel().tolist(), np.asarray(flat["time"]).ravel().tolist(),
                       strict=True))
    assert pairs == sorted((e, t) for e in range(num_envs) for t in range(steps))


def test_recurrent_loss_rerun_reproduces_the_rollout():
    config = PPOConfig(num_envs=4, num_steps=16, total_frames=64 * 4, num_minibatches=2)
    network = RecurrentMLPActorCritic(2, encoder_size=8, hidden_size=8)
    trainer = make_trainer(config, CueMemoryEnv(), None, network)
    runner_state = trainer.init(jax.random.key(0))
    runner_state, _ = trainer.collect(runner_state)
    runner_state, rollout = trainer.collect(runner_state)  # starts mid-episode: a non-zero stored hidden
    assert np.abs(np.asarray(rollout.initial_hidden)).max() > 0
    starts = np.asarray(rollout.episode_start)
    assert starts[1:].any() and not starts.all()
    log_prob, entropies, value = trainer.evaluate_actions(runner_state.params, rollout.initial_hidden,
                                                          rollout.observation, rollout.episode_start, rollout.action)
    np.testing.assert_allclose(log_prob, rollout.log_prob, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(value, rollout.value, rtol=1e-5, atol=1e-6)
    assert np.all(np.asarray(entropies) > 0)
    # Without the stored flags the re-run would carry state across episodes and disagree.
    _, _, wrong = trainer.evaluate_actions(runner_state.params, rollout.initial_hidden, rollout.observation,
                                           jnp.zeros_like(rollout.episode_start), rollout.action)
    assert not np.allclose(wrong, rollout.value, atol=1e-4)


@pytest.mark.slow
def test_recurrent_policy_learns_to_remember_the_cue():
    config = PPOConfig(num_envs=8, num_steps=24, total_frames=8 * 24 * 120, update_epochs=4, num_minibatches=2,
                       learning_rate=3e-3, entropy_coefficient=0.01, max_grad_norm=0.5)
    trainer = make_trainer(config, CueMemoryEnv(), None, RecurrentMLPActorCritic(2, encoder_size=16, hidden_size=16),
                           info_keys=("success",))
    _, metrics = trainer.train(jax.random.key(0))
    success = np.asarray(metrics["success"])
    assert success[:5].mean() < 0.75  # starts at chance
    assert success[-10:].mean() > 0.95, success[-10:]  # memoryless play cannot beat 0.5


# ---------------------------------------------------------------------------- action heads
def test_multi_head_log_prob_and_entropy_sum_over_heads():
    logits = (jax.random.normal(jax.random.key(0), (5, 3)), jax.random.normal(jax.random.key(1), (5, 2)))
    actions = sample_actions(jax.random.key(2), logits)
    assert actions.shape == (5, 2) and actions.dtype == jnp.int32
    assert (np.asarray(actions[:, 0]) < 3).all() and (np.asarray(actions[:, 1]) < 2).all()
    expected = sum(np.asarray(jax.nn.log_softmax(head))[np.arange(5), np.asarray(actions[:, i])]
                   for i, head in enumerate(logits))
    np.testing.assert_allclose(log_probability(logits, actions), expected, rtol=1e-6)
    expected_entropy = sum(-np.sum(np.asarray(jax.nn.softmax(h)) * np.asarray(jax.nn.log_softmax(h)), -1)
                           for h in logits)
    np.testing.assert_allclose(entropy(logits), expected_entropy, rtol=1e-5)
    single = sample_actions(jax.random.key(2), logits[0])
    assert single.shape == (5,)
    np.testing.assert_allclose(log_probability(logits[0], single),
                               np.asarray(jax.nn.log_softmax(logits[0]))[np.arange(5), np.asarray(single)], rtol=1e-6)


@pytest.mark.slow
def test_two_head_env_learns_both_heads():
    config = PPOConfig(num_envs=8, num_steps=16, total_frames=8 * 16 * 60, update_epochs=4, num_minibatches=4,
                       learning_rate=3e-3, max_grad_norm=0.5)
    trainer = make_trainer(config, TwoHeadEnv(), None, MLPActorCritic((3, 2), hidden_sizes=(16,)))
    runner_state, metrics = trainer.train(jax.random.key(0))
    reward = np.asarray(metrics["mean_reward"])
    assert reward[:3].mean() < 0.6
    assert reward[-5:].mean() > 0.9, reward[-5:]
    assert runner_state.observation["cue"].shape == (8, 2)
    with pytest.raises(ValueError, match="action"):
        make_trainer(config, TwoHeadEnv(), None, MLPActorCritic(3)).init(jax.random.key(0))


# ---------------------------------------------------------------------------- determinism and resume
@pytest.mark.slow
def test_train_is_deterministic_and_chunked_runs_resume_exactly():
    # The recurrent network: the hidden state and episode flags must carry across chunks too.
    network = RecurrentMLPActorCritic(2, encoder_size=8, hidden_size=8)
    config = PPOConfig(num_envs=4, num_steps=8, total_frames=4 * 8 * 4, num_minibatches=2,
                       entropy_coefficient=0.01)
    trainer = make_trainer(config, CueMemoryEnv(), None, network, info_keys=("success",))
    first, first_metrics = trainer.train(jax.random.key(7))
    second, second_metrics = trainer.train(jax.random.key(7))
    assert _tree_equal(first.params, second.params) and _tree_equal(first_metrics, second_metrics)
    other, _ = trainer.train(jax.random.key(8))
    assert not _tree_equal(first.params, other.params)

    start = trainer.init(jax.random.key(7))
    whole, whole_metrics = trainer.run(start, 4)
    half, half_metrics = trainer.run(start, 2)
    resumed, rest_metrics = trainer.run(half, 2)
    assert _tree_equal(whole, resumed)
    assert _tree_equal(whole_metrics, jax.tree.map(lambda a, b: jnp.concatenate([a, b]), half_metrics, rest_metrics))
    assert int(resumed.update_index) == 4
    # train == init + run of num_updates (same program in one jit).
    assert _tree_equal(first.params, whole.params)


# ---------------------------------------------------------------------------- config
@pytest.mark.parametrize("changes, field", [
    ({"num_envs": 0}, "num_envs"),
    ({"num_steps": -1}, "num_steps"),
    ({"update_epochs": 1.5}, "update_epochs"),
    ({"num_envs": 6, "num_minibatches": 4}, "num_minibatches"),
    ({"total_frames": 100}, "total_frames"),
    ({"gamma": 0.0}, "gamma"),
    ({"gamma": 1.5}, "gamma"),
    ({"gae_lambda": -0.1}, "gae_lambda"),
    ({"learning_rate": 0.0}, "learning_rate"),
    ({"learning_rate": float("nan")}, "learning_rate"),
    ({"clip_epsilon": 0.0}, "clip_epsilon"),
    ({"entropy_coefficient": -1.0}, "entropy_coefficient"),
    ({"max_grad_norm": 0.0}, "max_grad_norm"),
    ({"normalize_advantages": 1}, "normalize_advantages"),
    ({"learning_rate_decay_updates": -1}, "learning_rate_decay_updates"),
    ({"learning_rate_decay_updates": 2.5}, "learning_rate_decay_updates"),
])
def test_config_validate_rejects_bad_values(changes, field):
    config = dataclasses.replace(PPOConfig(), **changes)
    with pytest.raises(ValueError, match=field):
        config.validate()
    with pytest.raises(ValueError, match=field):
        make_trainer(config, CueMemoryEnv(), None, MLPActorCritic(2))


def test_windowed_episode_return_weights_by_episode_count():
    windowed = windowed_episode_return([10.0, 0.0, 30.0, 50.0], [1, 0, 3, 1], window=2)
    np.testing.assert_allclose(windowed, [10.0, 30.0, 35.0])


def test_config_defaults_and_sizes():
    config = PPOConfig()
    config.validate()
    # The reference's settings (ppo_multinav.yaml; paper Suppl. E where they agree).
    assert (config.num_envs, config.num_steps, config.update_epochs, config.num_minibatches) == (36, 128, 2, 4)
    assert (config.learning_rate, config.gamma, config.gae_lambda, config.clip_epsilon) == (2.5e-4, 0.99, 0.95, 0.2)
    assert (config.entropy_coefficient, config.value_coefficient, config.max_grad_norm) == (0.01, 0.5, 0.2)
    assert config.learning_rate_decay_updates == 300_000 and config.normalize_advantages is False
    assert config.batch_size == 4608 and config.minibatch_size == 1152
    # The released checkpoint's 3.69 M frames: 801 updates, 6,408 gradient steps (the paper's 2 M: 434, 3,472).
    assert config.total_frames == 3_691_008
    assert config.num_updates == 801 and config.num_updates * config.update_epochs * config.num_minibatches == 6408
    assert config.replace(total_frames=2_000_000).num_updates == 434
    # The reference's clip range decays with the learning rate; its truncated steps end returns.
    assert config.clip_decay is True and config.bootstrap_truncated is False


def test_a_truncated_step_ends_the_return_unless_bootstrapped():
    from jaxcam.ppo import episode_ends, generalized_advantages

    rewards = jnp.ones((4, 1))
    values = jnp.full((4, 1), 5.0)
    terminated = jnp.zeros((4, 1), bool)
    truncated = jnp.zeros((4, 1), bool).at[1, 0].set(True)
    common = dict(bootstrap_values=values, last_value=jnp.full((1,), 5.0), gamma=0.9, gae_lambda=1.0)
    as_reference, _ = generalized_advantages(rewards, values, *episode_ends(terminated, truncated, False), **common)
    as_terminal, _ = generalized_advantages(rewards, values, truncated, terminated, **common)
    bootstrapped, _ = generalized_advantages(rewards, values, *episode_ends(terminated, truncated, True), **common)
    np.testing.assert_allclose(as_reference, as_terminal)
    # Step 1 truncated: the reference's target there is its reward alone, 1 - 5; bootstrapped, 1 + 0.9 * 5 - 5.
    assert float(as_reference[1, 0]) == pytest.approx(-4.0)
    assert float(bootstrapped[1, 0]) == pytest.approx(0.5)


def test_the_clip_range_decays_with_the_learning_rate():
    from jaxcam.ppo import Trainer

    class Stub:
        config = PPOConfig(learning_rate_decay_updates=100)
        steps_per_update = 8
        learning_rate = staticmethod(learning_rate_schedule(config, 8))

    assert float(Trainer.clip_range(Stub(), jnp.int32(0))) == pytest.approx(0.2)
    assert float(Trainer.clip_range(Stub(), jnp.int32(50))) == pytest.approx(0.1)
    Stub.config = Stub.config.replace(clip_decay=False)
    assert float(Trainer.clip_range(Stub(), jnp.int32(50))) == pytest.approx(0.2)


def test_learning_rate_schedules():
    config = PPOConfig()
    reference = learning_rate_schedule(config, 8)
    # Decayed over 300,000 updates: after a whole 3.69 M-frame run it has lost 0.27 %.
    assert float(reference(0)) == pytest.approx(2.5e-4)
    assert float(reference(801 * 8)) == pytest.approx(2.5e-4 * (1 - 801 / 300_000), rel=1e-5)
    assert float(learning_rate_schedule(config.replace(learning_rate_decay_updates=0), 8)(10**6)) == 2.5e-4
    to_the_end = learning_rate_schedule(config.replace(learning_rate_decay_updates=None), 8)
    assert float(to_the_end(801 * 8)) == pytest.approx(0.0, abs=1e-12)


# ---------------------------------------------------------------------------- the CartPole reference check
CARTPOLE_CONFIG = PPOConfig(num_envs=4, num_steps=128, total_frames=500_000, update_epochs=4, num_minibatches=4,
                            learning_rate=2.5e-4, learning_rate_decay_updates=None, normalize_advantages=True,
                            gamma=0.99, gae_lambda=0.95, clip_epsilon=0.2, entropy_coefficient=0.01,
                            value_coefficient=0.5, max_grad_norm=0.5, clip_decay=False,
                            bootstrap_truncated=True)  # PureJaxRL's constant clip; truncation bootstrapped


def test_cartpole_reaches_475():
    gymnax = pytest.importorskip("gymnax")
    env, env_params = gymnax.make("CartPole-v1")
    network = MLPActorCritic(action_dimensions(env.action_space(env_params)))
    trainer = make_trainer(CARTPOLE_CONFIG, env, env_params, network)
    runner_state, metrics = trainer.train(jax.random.key(0))
    assert int(metrics["frames"][-1]) <= 500_000
    # Honest measure 1: the training (stochastic) episodes that finished in the last 10 updates.
    windowed = windowed_episode_return(metrics["episode_return"], metrics["episodes_done"], window=10)
    assert windowed[-1] >= 475, windowed[-20:]
    # Honest measure 2: the final stochastic policy on fresh envs, all of 32 full episodes.
    mean_return, count = evaluate_policy(jax.random.key(123), runner_state.params, env, env_params, network, 32, 500)
    assert int(count) >= 32 and float(mean_return) >= 475, (float(mean_return), int(count))


# ---------------------------------------------------------------------------- jaxcam's own env
HOUSE = """
##############
#......#.....#
#......#.....#
#............#
#......#.....#
##############
"""


@pytest.mark.slow
def test_multion_two_heads_runs_with_the_cli_info_keys(tiny_house):
    from jaxcam.env import EnvConfig, MultiON

    house = tiny_house(HOUSE, scale=4, num_episodes=4, num_goals=1)
    episode_config = house.episode_config
    core = EnvConfig().core
    core = core.replace(world=core.world.__class__(step_budget=6))  # truncations within the rollout
    env = MultiON(EnvConfig(core=core, episode=episode_config))
    params = house.params
    info_keys = ("success", "spl", "progress", "ppl", "motor_use")
    config = PPOConfig(num_envs=2, num_steps=8, total_frames=32, num_minibatches=2)
    trainer = make_trainer(config, env, params, MLPActorCritic(action_dimensions(env.action_space(params))),
                           info_keys=info_keys)
    runner_state = trainer.init(jax.random.key(0))
    _, rollout = trainer.collect(runner_state)
    assert rollout.action.shape == (8, 2, 2)
    truncated = np.asarray(rollout.truncated)
    assert truncated.any()
    # jaxcam gives no final observation: V(s_t) stands in for V(s_{t+1}) at truncations.
    np.testing.assert_array_equal(np.asarray(rollout.bootstrap_value), np.asarray(rollout.value))
    _, metrics = trainer.run(runner_state, 2)
    assert set(info_keys) <= set(metrics)
    assert all(np.isfinite(np.asarray(value, np.float64)).all() for value in metrics.values())
    assert int(metrics["episodes_done"].sum()) >= 2
