"""``jaxcam.viz``: ``record_episode`` plays the evaluation's own episode (same env, start and steps), for rule
cameras and for trained agents read from a run directory; the figures draw what it records."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxcam import episodes, evaluate, viz
from jaxcam.agents import AgentPolicy, create, load_agent
from jaxcam.scenario import ScenarioConfig

TRANSFER_1ON = ScenarioConfig(family="transfer", split="test", num_goals=1)


@pytest.fixture(scope="module")
def two_episodes():
    return episodes.subset(evaluate.episode_set_for("transfer", "test", 1), 2)


def _sweep_area(agent, episode_set, index, seed, steps):
    """The explored-area curve the evaluation's sweep gives episode ``index`` for ``seed``."""
    played = AgentPolicy.of(agent)
    wrapped, params = create(played, TRANSFER_1ON, episode_set=episode_set)
    camera = played.camera(wrapped.config.core.world.heading_step_degrees)
    keys = jax.random.fold_in(jax.random.PRNGKey(seed), index)[None]
    _, curves = evaluate.make_sweep(wrapped, camera, steps)(params, jnp.array([index], jnp.int32), keys,
                                                            camera.params)
    return np.asarray(curves["explored_area"])[0]


@pytest.mark.slow  # the trained camera's test below checks the same for a learned agent in make test
def test_a_recorded_episode_is_the_one_the_evaluation_scores(tmp_path, two_episodes):
    # The random camera draws from the step keys, so any difference in keys or steps shows.
    steps, seed, index = 40, 3, 1
    episode = viz.record_episode("fbe+random", TRANSFER_1ON, two_episodes, episode_index=index, seed=seed,
                                 num_steps=steps, images=False)
    length = episode["length"]
    np.testing.assert_array_equal(episode["explored_area"], _sweep_area("fbe+random", two_episodes, index, seed,
                                                                        steps)[:length])
    assert len(episode["position"]) == length + 1  # the start pose, then one per step
    viz.trajectory_figure(episode, tmp_path / "trajectory.png")  # arrows at the world's heading step
    assert (tmp_path / "trajectory.png").stat().st_size > 0


def test_a_trained_camera_is_recorded_from_its_run_directory_and_drawn(tmp_path, two_episodes, untrained_run):
    # Its weights are zeros: the camera samples uniformly, from the step keys, as the evaluation's does.
    trained = load_agent(untrained_run("occant+expo", num_goals=1))
    assert trained.name.startswith("occant+expo (") and trained.num_goals == 1
    steps, seed = 30, 2
    episode = viz.record_episode(trained, TRANSFER_1ON, two_episodes, episode_index=0, seed=seed, num_steps=steps)
    np.testing.assert_array_equal(episode["explored_area"],
                                  _sweep_area(trained, two_episodes, 0, seed, steps)[:episode["length"]])
    assert len(episode["position"]) == episode["length"] + 1  # the start pose, then one per step
    relative = np.mod(episode["camera_heading"] - episode["body_heading"], 12)
    assert (relative != 0).any()  # a camera of its own, not the body's
    viz.trajectory_figure(episode, tmp_path / "expo.png")
    viz.episode_gif(episode, tmp_path / "expo.gif", every=10)
    assert (tmp_path / "expo.png").stat().st_size > 0 and (tmp_path / "expo.gif").stat().st_size > 0
    with pytest.raises(ValueError, match="was trained on 1-ON, not --num-goals 3"):
        viz.record_episode(trained, TRANSFER_1ON.replace(num_goals=3), two_episodes)


def test_a_learned_agent_without_its_policy_is_one_clear_error(two_episodes):
    with pytest.raises(ValueError, match=r"occant\+expo is learned: pass its trained policy, "
                                         r"jaxcam.agents.load_agent\(RUN_DIR\)"):
        viz.record_episode("occant+expo", TRANSFER_1ON, two_episodes, num_steps=5)


def test_an_end_to_end_agent_is_recorded_and_drawn_with_its_four_views(tmp_path, two_episodes, untrained_run):
    trained = load_agent(untrained_run("ddppo+four", num_goals=1))
    episode = viz.record_episode(trained, TRANSFER_1ON, two_episodes, episode_index=1, num_steps=12)
    assert episode["rgb"].shape[1:] == (4, 36, 36, 3)  # the four cameras at the network's image size
    viz.trajectory_figure(episode, tmp_path / "ddppo.png")
    viz.episode_gif(episode, tmp_path / "ddppo.gif", every=4)
    assert (tmp_path / "ddppo.png").stat().st_size > 0 and (tmp_path / "ddppo.gif").stat().st_size > 0


def test_curves_figure_takes_evaluation_summaries(tmp_path, two_episodes, untrained_run):
    trained = load_agent(untrained_run("occant+expo", num_goals=1))
    summary = evaluate.Evaluator(trained, TRANSFER_1ON, two_episodes, num_steps=30, progress=False)((0,))
    viz.curves_figure([summary], tmp_path / "curves.png")
    assert summary["agent"] == trained.name and (tmp_path / "curves.png").stat().st_size > 0
