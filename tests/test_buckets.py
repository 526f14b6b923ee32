"""Size-bucketed scene banks (jaxcam.buckets): same episodes, same results, envs in proportion.

Two HouseExpo test plans of different size (174 x 85 and 73 x 73 cells) make a padded bank of
176 x 88 and two buckets (88 x 88, 176 x 88), small enough for the CPU.
"""

from __future__ import annotations

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxcam import buckets, registry
from jaxcam.config import CoreConfig, EpisodeConfig, MapConfig, WorldConfig
from jaxcam.env import EnvConfig
from jaxcam.episodes import sample_episodes
from jaxcam.evaluate import Evaluator
from jaxcam.scenario import ScenarioConfig
from jaxcam.training import TrainConfig, evaluation, train
from jaxcam.training.setup import policy_template

NUM_SCENES = 2


@pytest.fixture(scope="module")
def episode_set():
    scenes = registry.load_scenes("houseexpo", "test", NUM_SCENES, world=WorldConfig())
    episode_set, _ = sample_episodes(scenes.navigable, scenes.cell_size, 6, 0, EpisodeConfig(num_goals=2),
                                     scene_names=scenes.names)
    return episode_set


def test_bucketed_evaluation_gives_the_padded_per_episode_results(episode_set):
    # occant + heuristic reads every part that could see the padding: the anticipated mapper near
    # the scene's edge, the frontier planner (unexplored padding once counted as navigable) and the
    # heuristic's bounded wavefront. Before the planners and the heuristic stopped at the scene's
    # extent, this failed (SPL 0.646 padded against 0.603 bucketed on one episode at 150 steps).
    summaries = []
    for num_buckets in (1, 2):
        scenario = ScenarioConfig(family="houseexpo", split="test", num_goals=episode_set.num_goals)
        evaluator = Evaluator("occant+heuristic", scenario, episode_set,
                              num_steps=150, batch_size=64, progress=False, num_buckets=num_buckets)
        assert len(evaluator.bucket_params) == num_buckets
        summaries.append(evaluator(seeds=(0,)))
    padded, bucketed = summaries
    assert [p.scenes.shape for p in evaluator.bucket_params] == [(88, 88), (176, 88)]
    assert padded["per_episode"] == bucketed["per_episode"]
    for name in ("success", "spl", "progress", "ppl", "motor_use", "camera_return"):
        assert padded[name] == bucketed[name], name
    assert padded["curves"] == bucketed["curves"]


def _bucketed_env(episode_set, step_budget: int):
    world = WorldConfig(step_budget=step_budget)
    config = EnvConfig(core=CoreConfig(world=world, map=MapConfig(mapper="anticipated")),
                       episode=EpisodeConfig(num_goals=2))
    env, params = registry.make(family="houseexpo", split="test", episode_set=episode_set, config=config)
    return env, params


def test_buckets_hold_the_cropped_banks_and_resets_stay_in_them(episode_set):
    env, params = _bucketed_env(episode_set, step_budget=2)
    bucketed, bucket_params = buckets.make_bucketed(env, params, 2, num_envs=6)
    _, episode_indices = buckets.split_params(params, 2)
    assert sorted(np.concatenate(episode_indices).tolist()) == list(range(episode_set.num_episodes))
    for part, indices in zip(bucket_params, episode_indices, strict=True):
        rows, cols = part.scenes.shape
        original_scenes = np.asarray(params.episodes.scene_index)[indices]
        local_scenes = np.asarray(part.episodes.scene_index)
        assert [part.scenes.names[i] for i in local_scenes] == [params.scenes.names[i] for i in original_scenes]
        padded_fields = params.episodes.goal_fields[indices]
        np.testing.assert_array_equal(part.episodes.goal_fields, padded_fields[..., :rows, :cols])
        # Nothing of the cropped-away padding was reachable.
        assert not np.isfinite(np.asarray(params.episodes.goal_fields[indices][..., rows:, :])).any()
        assert not np.isfinite(np.asarray(params.episodes.goal_fields[indices][..., :, cols:])).any()
        for local, name in enumerate(part.scenes.names):
            original = params.scenes.names.index(name)
            np.testing.assert_array_equal(part.scenes.occupancy[local], params.scenes.occupancy[original][:rows, :cols])
            np.testing.assert_array_equal(part.scenes.extent[local], params.scenes.extent[original])

    keys = jax.random.split(jax.random.PRNGKey(0), bucketed.total_envs)
    observation, states = jax.jit(bucketed.reset_batch)(keys, bucket_params)
    assert observation["map"].shape == (6, *observation["map"].shape[1:])
    step = jax.jit(bucketed.step_batch)
    actions = jnp.zeros((bucketed.total_envs, 2), jnp.int32)
    resets = 0
    for index in range(5):  # a step budget of 2: every env starts new episodes
        observation, states, reward, terminated, truncated, _ = step(
            jax.random.split(jax.random.PRNGKey(index + 1), bucketed.total_envs), states, actions, bucket_params)
        assert reward.shape == terminated.shape == (bucketed.total_envs,)
        resets += int(np.sum(np.asarray(terminated | truncated)))
        for state, part in zip(states, bucket_params, strict=True):
            episode = np.asarray(state.episode_index)
            assert ((episode >= 0) & (episode < part.episodes.num_episodes)).all()
            assert state.global_map.shape[1:] == part.scenes.shape
    assert resets > 0


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(1, 500), min_size=1, max_size=5), st.integers(1, 4), st.integers(0, 300))
def test_envs_are_dealt_in_proportion_to_episodes(episode_counts, multiple, extra):
    num_envs = multiple * (len(episode_counts) + extra)
    counts = buckets.envs_per_bucket(episode_counts, num_envs, multiple)
    assert sum(counts) == num_envs
    assert all(count >= multiple and count % multiple == 0 for count in counts)
    quota = num_envs * np.asarray(episode_counts) / sum(episode_counts)
    counts = np.asarray(counts)
    # Within one device share of the quota, plus what the minimum of one share lifted small buckets by
    # (taken from the others); a bucket left at the minimum had a quota under two shares.
    lifted = np.maximum(0.0, multiple - quota).sum()
    assert np.all(np.abs(counts - quota) < multiple + lifted + 1e-9), (counts, quota)
    assert np.all(quota[counts == multiple] < 2 * multiple + lifted + 1e-9), (counts, quota)


def test_too_few_envs_for_the_buckets_is_a_clear_error():
    with pytest.raises(ValueError, match="--num-envs"):
        buckets.envs_per_bucket([10, 20, 30], 2)
    with pytest.raises(ValueError, match="num_buckets"):
        buckets.split_params(None, 0)


@pytest.mark.slow  # tests/test_presets.py trains the CPU preset in 2 buckets in make test
def test_a_short_training_run_on_the_bucketed_bank_has_finite_metrics(tmp_path):
    config = TrainConfig.flat(
        out=str(tmp_path / "run"), family="houseexpo", split="test", num_scenes=NUM_SCENES, num_buckets=2,
        num_train_episodes=6, num_envs=4, num_steps=8, num_minibatches=2, update_epochs=1, total_frames=32,
        log_every=32, checkpoint_every=32, eval_every=0, final_eval=False, hidden_size=16, map_channels=(8, 8, 8),
        map_features=32, progress=False)
    train(config)
    rows = [line for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines() if '"eval"' not in line]
    assert len(rows) == 1
    for row in map(json.loads, rows):
        numbers = [value for value in row.values() if isinstance(value, float)]
        assert numbers and all(math.isfinite(value) for value in numbers), row


def test_the_evaluations_of_a_training_run_sweep_in_its_buckets(episode_set):
    # The run's goal count is the episode set's: the evaluation plays the training's scenario.
    config = TrainConfig.flat(family="houseexpo", split="test", num_goals=episode_set.num_goals,
                              num_scenes=NUM_SCENES, num_buckets=2, num_envs=4, hidden_size=16,
                              map_channels=(8, 8, 8), map_features=32, progress=False).validate()
    evaluator = evaluation.final_evaluator(config, config.parsed_agent, policy_template(config), None, "houseexpo",
                                           episode_set)
    assert [p.scenes.shape for p in evaluator.bucket_params] == [(88, 88), (176, 88)]
