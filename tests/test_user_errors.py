"""User errors of the public entry points that used to fail late, silently or with a traceback:
``jaxcam.make``, episode sets, and the options of ``python -m jaxcam.evaluate`` (each named in one
``error:`` line, exit 2, before anything is built)."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import jaxcam
from jaxcam import episodes, evaluate
from jaxcam.config import EpisodeConfig


@pytest.fixture
def no_evaluation(monkeypatch):
    def evaluate_agent(*arguments, **options):
        raise AssertionError("evaluate started an evaluation; the options should have been refused first")

    monkeypatch.setattr(evaluate, "evaluate_agent", evaluate_agent)


def _houseexpo_test_set():
    return episodes.EpisodeSet.load(episodes.shipped_set_path("houseexpo", "test", 3))


@pytest.mark.parametrize("option, value", [("--steps", "-3"), ("--steps", "0"), ("--batch-size", "0"),
                                           ("--num-episodes", "0"), ("--num-episodes", "1001")])
def test_evaluate_names_a_bad_option(option, value, no_evaluation, capsys):
    arguments = ["--agents", "occant+fixed", "--family", "transfer", "--no-progress", option, value]
    assert evaluate.main(arguments) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith(f"error: {option} ") and "\n" not in error, error


@pytest.fixture(scope="module")
def trained_camera(untrained_run):
    """A run directory as ``python -m jaxcam.train --agent occant+expo`` leaves it (untrained weights)."""
    return untrained_run("occant+expo")


@pytest.mark.parametrize("options, words", [
    (["--agents", "fbe+expo"], "trained its camera on the occant planner, not fbe; pass --agents occant+expo"),
    (["--agents", "occant+expo", "--num-goals", "1"], "was trained on 3-ON, not --num-goals 1; pass --num-goals 3"),
])
def test_evaluate_refuses_a_checkpoint_of_another_planner_or_goal_count(trained_camera, options, words,
                                                                        no_evaluation, capsys):
    arguments = [*options, "--checkpoint", str(trained_camera), "--family", "transfer", "--no-progress"]
    assert evaluate.main(arguments) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("error: ") and "\n" not in error and words in error, error


@pytest.mark.parametrize("seed", ["-1", "4294967296"])
def test_evaluate_refuses_a_seed_that_is_no_32_bit_key(seed, no_evaluation, capsys):
    assert evaluate.main(["--agents", "occant+fixed", "--family", "transfer", "--seeds", "0", seed]) == 2
    error = capsys.readouterr().err.strip()
    assert error == (f"error: --seeds must be whole numbers from 0 to 4294967295 (32-bit random-key seeds; a "
                     f"negative one would wrap around to another seed's key), got {seed}")


def test_evaluate_names_the_family_of_an_episode_set(no_evaluation, capsys):
    path = episodes.shipped_set_path("houseexpo", "test", 3)
    assert evaluate.main(["--agents", "occant+fixed", "--episodes", str(path), "--family", "transfer"]) == 2
    error = capsys.readouterr().err
    assert "made on houseexpo/test scenes, not transfer/test; pass --family houseexpo --split test" in error


def test_make_refuses_zero_episodes():
    for count in (0, -1, 2.5):
        with pytest.raises(ValueError, match="num_episodes must be an int >= 1"):
            jaxcam.make(family="procgen", split="train", num_scenes=2, num_episodes=count)
    with pytest.raises(ValueError, match="num_episodes must be an int >= 1"):
        episodes.sample_episodes(np.ones((1, 40, 40), bool), 0.08, 0, 0, EpisodeConfig())


def test_make_names_the_family_of_an_episode_set():
    with pytest.raises(ValueError, match="made on houseexpo/test scenes, not transfer/test"):
        jaxcam.make(family="transfer", split="test", episode_set=_houseexpo_test_set())


def test_a_set_for_another_grid_names_where_it_was_made():
    episode_set = _houseexpo_test_set()
    with pytest.raises(ValueError, match=r"episode set of houseexpo/test was made for grid \(360, 368\)"):
        episode_set.check_compatible(3, (128, 128), episode_set.cell_size)


def test_the_origin_of_a_set_comes_from_its_description_or_its_scene_names():
    assert _houseexpo_test_set().origin == "houseexpo/test"
    transfer = episodes.EpisodeSet.load(episodes.shipped_set_path("transfer", "test", 1))
    assert dataclasses.replace(transfer, description="").origin == "transfer/test"  # FAMILY/SPLIT/SEED names
    assert dataclasses.replace(_houseexpo_test_set(), description="").origin is None  # plan names tell nothing
    assert dataclasses.replace(transfer, description="my own set", scene_names=("a",)).origin is None


def test_a_missing_episode_set_names_the_command_that_makes_sets(tmp_path):
    with pytest.raises(ValueError) as error:
        episodes.EpisodeSet.load(tmp_path / "missing.npz")
    assert "`python -m experiments.make_episode_sets`" in str(error.value)
    maker = Path(jaxcam.__file__).parents[1] / "experiments" / "make_episode_sets.py"
    assert "def main(" in maker.read_text() and 'if __name__ == "__main__":' in maker.read_text()
