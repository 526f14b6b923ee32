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
    # Only the sizes and the learning rate differ from the authors' PPO.
    authors = PPOConfig()
    changed = {field.name for field in dataclasses.fields(PPOConfig)
               if getattr(CPU.ppo, field.name) != getattr(authors, field.name)}
    assert changed == {"num_envs", "num_steps", "total_frames", "learning_rate"}
    # The authors' settings are two options away.
    authors_run = cli.parse_arguments(["--preset", "cpu", "--learning-rate", "2.5e-4", "--initial-stay-probability",
                                       "None"])
    assert authors_run.ppo.learning_rate == authors.learning_rate
    assert authors_run.network.initial_stay_probability is None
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
    """The preset's network, planner, seeds and PPO rules, on 3 houseexpo scenes for 2 updates of 4 envs x 8
    steps, one epoch of 2 minibatches: its sizes shrunk (the CPU unrolls the epochs' minibatch steps, and the
    preset's 2 x 4 took 60 s more to compile), and 2 of its 3 buckets (each bucket compiles an env step of its
    own). This is also the suite's training on a bucketed bank (test_buckets.py's own run is in the slow suite)."""
    config = CPU.replace(num_scenes=3, num_train_episodes=6, num_envs=4, num_steps=8, total_frames=64,
                         log_every=32, checkpoint_every=64, final_eval=False, progress=False, out=str(tmp_path),
                         num_buckets=2, update_epochs=1, num_minibatches=2)
    summary = train(config)
    assert summary["frames"] == 64
    saved = json.loads((tmp_path / "config.json").read_text())["train"]
    assert saved["agents"]["planner"] == "incremental" and saved["agents"]["planning_stride"] == 2
    assert saved["network"] == json.loads(json.dumps(dataclasses.asdict(CPU.network)))
    assert saved["ppo"]["learning_rate"] == CPU.ppo.learning_rate and saved["num_seeds"] == 3
    for seed in CPU.seeds:
        records = [json.loads(line) for line in (tmp_path / f"seed-{seed}" / "metrics.jsonl").read_text().splitlines()]
        assert [record["update"] for record in records] == [1, 2]
        numbers = [value for record in records for value in record.values() if isinstance(value, float)]
        assert numbers and all(np.isfinite(numbers)), records
        assert all(name in record for record in records for name in ("total_loss", "entropy"))


def test_the_command_of_a_config_trains_that_config():
    from jaxcam.training.config import command_line
    from jaxcam.training.presets import shortest_command

    changed = CPU.replace(learning_rate=1e-3, use_map=False, num_envs=8, out="runs/x")
    assert shortest_command(changed) == ("python -m jaxcam.train --preset cpu --out runs/x --num-envs 8 "
                                         "--learning-rate 0.001 --no-map-input")
    for config in (changed, TrainConfig().replace(agent="fbe+expo", final_eval_seeds=(0, 1), no_turn_penalty=True)):
        for command in (command_line(config), shortest_command(config)):
            assert cli.parse_arguments(command.split()[3:]) == config
