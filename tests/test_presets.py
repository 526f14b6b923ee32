"""The named presets of ``python -m jaxcam.train --preset NAME`` (``jaxcam.training.presets``): what the CPU
preset keeps of the authors' settings, how the command line changes it, and a few updates of it on a tiny bank
so it cannot rot."""

import dataclasses
import json

import numpy as np

from jaxcam.agents.networks import ExpoConfig
from jaxcam.ppo import PPOConfig
from jaxcam.training import TrainConfig, cli, train
from jaxcam.training.presets import PRESETS, preset

CPU = preset("cpu")


def test_the_cpu_preset_keeps_the_authors_reward_and_ppo_rules():
    assert CPU.agent == "occant+expo" and CPU.family == "houseexpo" and CPU.split == "train"
    assert CPU.num_seeds == 3 and CPU.reward_scales() == {}  # paper Eq. 1, no ablation
    # Only the sizes differ from the authors' PPO: envs, rollout length, frames.
    sizes = {"num_envs", "num_steps", "total_frames"}
    authors = PPOConfig()
    changed = {field.name for field in dataclasses.fields(PPOConfig)
               if getattr(CPU.ppo, field.name) != getattr(authors, field.name)}
    assert changed == sizes
    # The network keeps the authors' inputs and layout; only its widths shrink.
    network, full = CPU.network, ExpoConfig()
    assert (network.use_map, network.use_heuristic, network.use_navigation_action) == (True, True, True)
    assert network.map_strides == full.map_strides and network.embedding_size == full.embedding_size
    assert network.hidden_size < full.hidden_size and network.map_features < full.map_features
    assert CPU.training_step_budget == TrainConfig().training_step_budget
    CPU.validate()
    for config in PRESETS.values():
        config.validate()


def test_the_command_line_starts_from_the_preset_and_changes_what_it_is_told():
    config = cli.parse_arguments(["--preset", "cpu", "--seed", "4", "--num-envs", "8", "--out", "runs/x"])
    assert config == CPU.replace(seed=4, num_envs=8, out="runs/x")
    assert cli.parse_arguments(["--seed", "4"]) == TrainConfig().replace(seed=4)  # no preset: the defaults


def test_an_unknown_preset_is_one_line_and_exit_2(capsys):
    assert cli.main(["--preset", "laptop"]) == cli.EXIT_USER_ERROR
    error = capsys.readouterr().err.strip()
    assert error == "error: no preset 'laptop'; the presets are: cpu"


def test_the_cpu_preset_trains_a_few_updates_on_a_tiny_bank(tmp_path):
    """The preset's network, planner, buckets, seeds and PPO rules, on 3 houseexpo scenes for 2 updates of
    4 envs x 8 steps (its sizes shrunk, nothing else)."""
    config = CPU.replace(num_scenes=3, num_train_episodes=6, num_envs=4, num_steps=8, total_frames=64,
                         log_every=32, checkpoint_every=64, final_eval=False, progress=False, out=str(tmp_path))
    summary = train(config)
    assert summary["frames"] == 64
    saved = json.loads((tmp_path / "config.json").read_text())["train"]
    assert saved["agents"]["planner"] == "incremental" and saved["agents"]["planning_stride"] == 2
    assert saved["network"]["hidden_size"] == CPU.network.hidden_size and saved["num_buckets"] == 3
    for seed in CPU.seeds:
        records = [json.loads(line) for line in (tmp_path / f"seed-{seed}" / "metrics.jsonl").read_text().splitlines()]
        assert [record["update"] for record in records] == [1, 2]
        assert all(np.isfinite(record[name]) for record in records for name in ("total_loss", "entropy"))
