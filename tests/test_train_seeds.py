"""Several training seeds in one process (``--num-seeds``): one vmapped program, a run directory
per seed, the mean in the run's own directory, and the final tables' mean and spread over seeds."""

import json

import numpy as np
import pytest

from jaxcam import checkpoint, evaluate
from jaxcam.training import TrainConfig, seed_directory_name, train, write_seed_summary

# 4 envs x 8 steps = 32 frames per update; 4 updates; chunks (and checkpoints) of 2 updates; a small map
# encoder (8-channel convs, FC 32) keeps compilation short on the CPU.
TINY = dict(family="procgen", split="train", num_scenes=4, num_train_episodes=8, num_envs=4, num_steps=8,
            num_minibatches=2, update_epochs=1, total_frames=128, log_every=64, checkpoint_every=64, eval_every=0,
            final_eval=False, hidden_size=16, map_channels=(8, 8, 8), map_features=32, progress=False)


def _updates(run_dir):
    records = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    return [record for record in records if "eval" not in record]


def _policy(run_dir):
    with np.load(run_dir / checkpoint.POLICY) as archive:
        return [archive[name] for name in sorted(archive.files, key=lambda n: int(n.split("_")[1]))]

@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    single = tmp_path_factory.mktemp("single")
    several = tmp_path_factory.mktemp("several")
    train(TrainConfig.flat(out=str(single), seed=3, **TINY))
    summary = train(TrainConfig.flat(out=str(several), seed=3, num_seeds=2, **TINY))
    return single, several, summary


def test_each_seed_gets_a_run_directory_of_its_own(runs):
    _, several, summary = runs
    assert summary["frames"] == 128
    for seed in (3, 4):
        directory = several / seed_directory_name(seed)
        assert [record["update"] for record in _updates(directory)] == [1, 2, 3, 4]
        saved = checkpoint.read_json(directory / checkpoint.CONFIG)
        assert saved["train"]["seed"] == seed and saved["train"]["num_seeds"] == 1 and "network" in saved
        assert checkpoint.read_json(directory / checkpoint.CHECKPOINT_INFO)["update_index"] == 4
        assert (directory / checkpoint.POLICY).exists()
    # The run's own log holds the mean over the seeds.
    mean, first, second = (_updates(path) for path in (several, several / "seed-3", several / "seed-4"))
    for row, a, b in zip(mean, first, second, strict=True):
        assert row["episode_return"] == pytest.approx((a["episode_return"] + b["episode_return"]) / 2, rel=1e-5)
    # The two seeds learn different weights.
    assert not np.allclose(_policy(several / "seed-3")[0], _policy(several / "seed-4")[0])


def test_the_first_seed_trains_as_a_single_seed_run_would(runs):
    """Seed s of a several-seed run started at --seed s is the single run with --seed s (the
    training episodes come from --seed in both): vmapping changes nothing but float rounding."""
    single, several, _ = runs
    for alone, together in zip(_policy(single), _policy(several / "seed-3"), strict=True):
        np.testing.assert_allclose(together, alone, rtol=1e-3, atol=1e-5)


def test_a_finished_several_seed_run_reruns_to_run_complete(runs, capsys):
    _, several, _ = runs
    summary = train(TrainConfig.flat(out=str(several), seed=3, num_seeds=2, **TINY))
    assert summary["status"] == "complete" and summary["frames"] == 128


def test_a_seed_s_damaged_records_are_restored_from_the_run_s_checkpoint(runs, capsys):
    """The checkpoint of a several-seed run keeps every seed's journal: a seed's damaged line is restored."""
    _, several, _ = runs
    path = several / "seed-4" / "metrics.jsonl"
    whole = path.read_text()
    path.write_text(whole.replace('"update": 2', '"update": 2,,', 1))
    summary = train(TrainConfig.flat(out=str(several), seed=3, num_seeds=2, **TINY))
    assert summary["status"] == "complete" and path.read_text() == whole
    assert f"{path}: line 2 is damaged; its first 4 lines (to update 4) are restored" in capsys.readouterr().err


def test_evaluate_names_the_seed_directories_of_a_several_seed_run(runs, capsys):
    _, several, _ = runs
    assert evaluate.main(["--agents", "occant+expo", "--checkpoint", str(several), "--family", "transfer",
                          "--num-episodes", "1", "--seeds", "0", "--no-progress"]) == 2
    assert f"trained 2 seeds side by side; pass one seed's run directory, e.g. {several / 'seed-3'}" in \
        capsys.readouterr().err


def test_num_seeds_is_checked():
    with pytest.raises(ValueError, match="num-seeds"):
        TrainConfig(num_seeds=0).validate()
    with pytest.raises(ValueError, match="one device"):
        TrainConfig(num_seeds=2, devices=4).validate()


def test_seed_summary_is_the_mean_and_spread_over_training_seeds(tmp_path):
    config = TrainConfig(out=str(tmp_path), seed=0, num_seeds=3, final_eval_families=("transfer",))
    for seed, spl in zip((0, 1, 2), (60.0, 70.0, 80.0), strict=True):
        directory = tmp_path / seed_directory_name(seed)
        directory.mkdir()
        result = {"agent": f"occant+expo (seed-{seed})", "family": "transfer", "split": "test", "num_goals": 3,
                  "num_episodes": 10, "seeds": [0, 1], "num_steps": 500, "episode_set": "x", "seconds": 1.0,
                  "device": "cpu", "curves": {"explored_area": [float(seed)] * 3},
                  "per_episode": {"spl": [spl / 100, 0.0]}}
        for name in (*evaluate.METRICS, "camera_return"):
            result[name], result[f"{name}_std"] = spl, 1.0
        (directory / "final_transfer.json").write_text(json.dumps({"command": "c", "results": [result]}))
    results = write_seed_summary(config)
    assert results["transfer"]["spl"] == pytest.approx(70.0)
    saved = json.loads((tmp_path / "final_transfer.json").read_text())["results"][0]
    assert saved["spl_std"] == pytest.approx(np.std([60.0, 70.0, 80.0]))
    assert saved["spl_per_training_seed"] == [60.0, 70.0, 80.0]
    assert saved["curves"]["explored_area"] == [1.0, 1.0, 1.0]
    assert saved["per_episode"]["spl"] == pytest.approx([0.7, 0.0])  # not the first seed's
    assert "3 training seeds" in (tmp_path / "final_transfer.md").read_text()
