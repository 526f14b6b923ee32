"""``python -m jaxcam.train``: exact resume, config mismatch, damaged files, NaN stop, Ctrl-C, CLI errors,
and ``python -m jaxcam.evaluate`` loading the trained camera."""

import dataclasses
import json
import shutil

import numpy as np
import pytest

from jaxcam import checkpoint, evaluate
from jaxcam import train as train_module
from jaxcam.train import TrainConfig, TrainingFailed, train

# 4 envs x 8 steps = 32 frames per update; 4 updates; chunks (and checkpoints) of 2 updates.
TINY = dict(family="procgen", split="train", num_scenes=4, num_train_episodes=8, num_envs=4, num_steps=8,
            num_minibatches=2, update_epochs=1, total_frames=128, log_every=64, checkpoint_every=64, eval_every=0,
            final_eval=False, hidden_size=16, progress=False)


def _config(out, **changes) -> TrainConfig:
    return TrainConfig(out=str(out), **{**TINY, **changes})


def _updates(run_dir):
    lines = (run_dir / "metrics.jsonl").read_text().splitlines()
    return [json.loads(line) for line in lines if "eval" not in json.loads(line)]


def _policy(run_dir):
    with np.load(run_dir / checkpoint.POLICY) as archive:
        return [archive[name] for name in sorted(archive.files, key=lambda n: int(n.split("_")[1]))]


@pytest.fixture(scope="module")
def straight_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("straight")
    summary = train(_config(out))
    return out, summary


def test_a_run_writes_what_it_promises(straight_run):
    out, summary = straight_run
    assert summary["frames"] == 128 and summary["updates"] == 4
    records = _updates(out)
    assert [r["update"] for r in records] == [1, 2, 3, 4]
    assert all(np.isfinite(r["total_loss"]) for r in records)
    for name in ("config.json", "checkpoint.npz", "checkpoint.json", "policy.npz", "learning_curves.png"):
        assert (out / name).exists(), name
    saved = json.loads((out / "config.json").read_text())
    assert saved["train"]["agent"] == "occant+expo" and saved["network"]["hidden_size"] == 16


def test_resume_after_ctrl_c_continues_exactly(straight_run, tmp_path):
    straight, _ = straight_run
    config = _config(tmp_path / "resumed")
    with pytest.raises(KeyboardInterrupt):
        train(config, interrupt_after_chunks=1)
    info = json.loads((tmp_path / "resumed" / checkpoint.CHECKPOINT_INFO).read_text())
    assert info["update_index"] == 2  # Ctrl-C saved the state it had reached
    train(config)
    for resumed, reference in zip(_policy(tmp_path / "resumed"), _policy(straight), strict=True):
        np.testing.assert_array_equal(resumed, reference)
    assert [r["total_loss"] for r in _updates(tmp_path / "resumed")] == [r["total_loss"] for r in _updates(straight)]


def test_a_checkpoint_of_another_config_is_refused_by_name(straight_run, tmp_path):
    straight, _ = straight_run
    shutil.copytree(straight, tmp_path / "run")
    with pytest.raises(ValueError, match=r"another config \(seed: 0 there, 1 now\)"):
        train(_config(tmp_path / "run", seed=1))


def test_a_damaged_checkpoint_is_named(straight_run, tmp_path):
    straight, _ = straight_run
    shutil.copytree(straight, tmp_path / "run")
    (tmp_path / "run" / checkpoint.CHECKPOINT).write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="damaged or truncated"):
        train(_config(tmp_path / "run"))


def test_a_nan_loss_stops_training_and_keeps_the_last_good_checkpoint(monkeypatch, tmp_path):
    original = train_module._records

    def poisoned(metrics, first_update, count, batch_size, seconds):
        records = original(metrics, first_update, count, batch_size, seconds)
        for record in records:
            if record["update"] == 3:
                record["total_loss"] = float("nan")
        return records

    monkeypatch.setattr(train_module, "_records", poisoned)
    out = tmp_path / "nan"
    with pytest.raises(TrainingFailed, match=r"NaN at update 3 \(frame 96\).*update 2"):
        train(_config(out))
    assert json.loads((out / checkpoint.CHECKPOINT_INFO).read_text())["update_index"] == 2
    assert [r["update"] for r in _updates(out)] == [1, 2]


def test_cli_errors_exit_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        train_module.main(["--no-such-option"])
    assert exit_info.value.code == 2
    assert train_module.main(["--agent", "occant+fixed", "--out", str(tmp_path / "x")]) == 2
    assert "NAVIGATION+expo" in capsys.readouterr().err
    assert train_module.main(["--num-envs", "6", "--num-minibatches", "4", "--out", str(tmp_path / "x")]) == 2
    assert train_module.main(["--agent", "occant+expo", "--family", "mars", "--out", str(tmp_path / "x")]) == 2
    assert not (tmp_path / "x").exists()


def test_evaluate_loads_the_trained_camera(straight_run, tmp_path, capsys):
    straight, _ = straight_run
    arguments = ["--agents", "occant+expo", "occant+fixed", "--checkpoint", str(straight), "--family", "transfer",
                 "--num-episodes", "2", "--seeds", "0", "--steps", "5", "--no-progress", "--out",
                 str(tmp_path / "table")]
    assert evaluate.main(arguments) == 0
    results = json.loads((tmp_path / "table.json").read_text())["results"]
    assert results[0]["agent"].startswith("occant+expo") and results[0]["checkpoint"] == str(straight)
    assert evaluate.main(["--agents", "occant+expo", "--family", "transfer"]) == 2
    assert evaluate.main(["--agents", "occant+expo", "--checkpoint", str(tmp_path / "missing"), "--family",
                          "transfer"]) == 2
    assert "no training run" in capsys.readouterr().err


def test_ablation_switches_reach_the_network_and_the_rewards():
    config = dataclasses.replace(_config("unused"), no_map_input=True, no_turn_penalty=True, no_area_reward=True)
    assert not config.network_config().use_map and config.network_config().use_heuristic
    assert config.reward_scales() == {"turn_penalty": 0.0, "area_scale": 0.0}
    assert TrainConfig().reward_scales() == {}
