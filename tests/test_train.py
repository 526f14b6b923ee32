"""``python -m jaxcam.train`` (``jaxcam.training``): exact resume, config mismatch, damaged files, NaN stop,
Ctrl-C, CLI errors, run directories that are never overwritten unasked, finished runs, a SIGKILL fault
test, and ``python -m jaxcam.evaluate`` loading the trained camera. The run directory's other guarantees
(lock, torn records, SIGTERM, a full disk, non-finite weights) are in tests/test_run_directory.py."""

import dataclasses
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np
import pytest

import jaxcam
from jaxcam import checkpoint, evaluate
from jaxcam import train as entry_point
from jaxcam.agents.networks import ExpoConfig
from jaxcam.config import AgentConfig
from jaxcam.ppo import PPOConfig
from jaxcam.training import RunDirectory, TrainConfig, TrainingFailed, build, evaluation, loop, signals, train
from jaxcam.training import config as config_module

# 4 envs x 8 steps = 32 frames per update; 4 updates; chunks (and checkpoints) of 2 updates; a small map
# encoder (8-channel convs, FC 32) keeps compilation short on the CPU.
TINY = dict(family="procgen", split="train", num_scenes=4, num_train_episodes=8, num_envs=4, num_steps=8,
            num_minibatches=2, update_epochs=1, total_frames=128, log_every=64, checkpoint_every=64, eval_every=0,
            final_eval=False, hidden_size=16, map_channels=(8, 8, 8), map_features=32, progress=False)


def _config(out, **changes) -> TrainConfig:
    return TrainConfig.flat(out=str(out), **{**TINY, **changes})


def _arguments(out, **changes) -> list[str]:
    """The command-line options of ``_config(out, **changes)``."""
    arguments = ["--out", str(out)]
    for name, value in {**TINY, **changes}.items():
        option = "--" + name.replace("_", "-")
        if isinstance(value, bool):
            arguments.append(option if value else "--no-" + name.replace("_", "-"))
        elif isinstance(value, tuple):
            arguments += [option, *map(str, value)]
        elif value is not None:
            arguments += [option, str(value)]
    return arguments


def _updates(run_dir):
    lines = (run_dir / "metrics.jsonl").read_text().splitlines()
    return [json.loads(line) for line in lines if "eval" not in json.loads(line)]


@pytest.fixture
def no_build(monkeypatch):
    """Fail the test if ``train`` builds (samples episodes, compiles): what the files tell must be
    told before that minute of setup."""
    def build(config):
        raise AssertionError("train built the env and trainer; the run directory should have decided first")

    monkeypatch.setattr(loop, "build", build)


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


def test_one_seed_trains_bit_for_bit_as_the_bare_ppo_update(straight_run):
    """The training stack adds nothing to a one-seed run's numbers: its weights are those of
    ``Trainer.init`` and four jitted ``Trainer.pure_update`` calls, bit for bit. (The runner state
    carries a seed axis of one, taken off outside the compiled update: ``vmap`` over it, or a reshape
    inside the update's program, moves the weights in their last bits.)"""
    straight, _ = straight_run
    setup = build(_config(straight))
    state = setup.trainer.init(jax.random.PRNGKey(0))
    update = jax.jit(setup.trainer.pure_update)
    for _ in range(4):
        state, _ = update(state, setup.env_params)
    for trained, bare in zip(_policy(straight), jax.tree_util.tree_leaves(state.params), strict=True):
        np.testing.assert_array_equal(trained, np.asarray(bare))


def test_resume_after_ctrl_c_continues_exactly(straight_run, tmp_path, capsys):
    straight, _ = straight_run
    config = _config(tmp_path / "resumed")
    with pytest.raises(KeyboardInterrupt):
        train(config, interrupt_after_chunks=1)
    # The run said, before its first update, what each checkpoint weighs: the file it wrote.
    size = re.search(r"^checkpoint: ([\d.]+) MB each \(weights ([\d.]+) MB", capsys.readouterr().err, re.MULTILINE)
    assert size, "no checkpoint size line"
    assert float(size.group(1)) == pytest.approx((tmp_path / "resumed" / checkpoint.CHECKPOINT).stat().st_size / 1e6,
                                                 abs=0.05)
    assert float(size.group(2)) == pytest.approx((tmp_path / "resumed" / checkpoint.POLICY).stat().st_size / 1e6,
                                                 abs=0.05)
    info = json.loads((tmp_path / "resumed" / checkpoint.CHECKPOINT_INFO).read_text())
    assert info["update_index"] == 2  # Ctrl-C saved the state it had reached
    train(config)
    for resumed, reference in zip(_policy(tmp_path / "resumed"), _policy(straight), strict=True):
        np.testing.assert_array_equal(resumed, reference)
    assert [r["total_loss"] for r in _updates(tmp_path / "resumed")] == [r["total_loss"] for r in _updates(straight)]


def test_a_checkpoint_of_another_config_is_refused_by_name_before_setup(straight_run, tmp_path, no_build):
    straight, _ = straight_run
    shutil.copytree(straight, tmp_path / "run")
    with pytest.raises(ValueError, match=r"another config \(seed: 0 there, 1 now\)"):
        train(_config(tmp_path / "run", seed=1))


@pytest.mark.parametrize("damage", ["garbage", "truncated"])
def test_a_damaged_checkpoint_is_named_before_setup(straight_run, tmp_path, no_build, damage):
    straight, _ = straight_run
    shutil.copytree(straight, tmp_path / "run")
    path = tmp_path / "run" / checkpoint.CHECKPOINT
    path.write_bytes(b"not a checkpoint" if damage == "garbage" else path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(ValueError, match="damaged or truncated"):
        train(_config(tmp_path / "run"))


def _copy_without_checkpoint(straight, target):
    """A finished run as the committed run directories ship: no checkpoint.npz, no policy.npz."""
    shutil.copytree(straight, target)
    (target / checkpoint.CHECKPOINT).unlink()
    (target / checkpoint.POLICY).unlink()
    return {path.name: path.read_bytes() for path in target.iterdir() if path.is_file()}


def test_a_run_without_a_checkpoint_is_not_overwritten(straight_run, tmp_path, no_build, capsys):
    straight, _ = straight_run
    before = _copy_without_checkpoint(straight, tmp_path / "run")
    assert entry_point.main(_arguments(tmp_path / "run")) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("error: ") and "\n" not in error
    assert "no checkpoint.npz to resume from; pass --overwrite" in error
    assert {path.name: path.read_bytes() for path in (tmp_path / "run").iterdir()} == before


def test_a_committed_run_directory_is_not_overwritten(tmp_path, no_build, capsys):
    shipped = Path(jaxcam.__file__).parents[1] / "experiments" / "results" / "runs" / "expo-occant"
    shutil.copytree(shipped, tmp_path / "expo-occant")
    before = sorted(path.name for path in (tmp_path / "expo-occant").iterdir())
    assert entry_point.main(["--out", str(tmp_path / "expo-occant"), "--no-progress"]) == 2
    assert "no checkpoint.npz to resume from" in capsys.readouterr().err
    assert sorted(path.name for path in (tmp_path / "expo-occant").iterdir()) == before


@pytest.mark.parametrize("start_over", [{"overwrite": True}, {"resume": False}])
def test_starting_over_moves_the_old_run_aside(straight_run, tmp_path, start_over):
    straight, _ = straight_run
    before = _copy_without_checkpoint(straight, tmp_path / "run")
    (tmp_path / "run" / "notes.txt").write_text("mine")  # not a run's file: stays where it is
    train(_config(tmp_path / "run", **start_over))
    [previous] = (tmp_path / "run").glob("previous-*")
    assert {path.name: path.read_bytes() for path in previous.iterdir()} == before
    assert (tmp_path / "run" / "notes.txt").read_text() == "mine"
    assert [r["update"] for r in _updates(tmp_path / "run")] == [1, 2, 3, 4]
    for new, reference in zip(_policy(tmp_path / "run"), _policy(straight), strict=True):
        np.testing.assert_array_equal(new, reference)


def test_a_run_stopped_before_its_first_checkpoint_restarts_from_its_seed(straight_run, tmp_path, capsys):
    straight, _ = straight_run
    (tmp_path / "run").mkdir()
    shutil.copy(straight / checkpoint.CONFIG, tmp_path / "run")
    first = (straight / "metrics.jsonl").read_text().splitlines()[0]
    (tmp_path / "run" / "metrics.jsonl").write_text(first + "\n" + first[:20])  # a kill cut the second line
    train(_config(tmp_path / "run"))
    assert "at update 0" in capsys.readouterr().err
    assert [r["update"] for r in _updates(tmp_path / "run")] == [1, 2, 3, 4]
    for new, reference in zip(_policy(tmp_path / "run"), _policy(straight), strict=True):
        np.testing.assert_array_equal(new, reference)


def test_a_log_longer_than_a_first_checkpoint_without_one_is_not_restarted(straight_run, tmp_path, no_build):
    straight, _ = straight_run
    (tmp_path / "run").mkdir()
    shutil.copy(straight / checkpoint.CONFIG, tmp_path / "run")
    shutil.copy(straight / "metrics.jsonl", tmp_path / "run")  # 4 updates; the first checkpoint comes after 2
    with pytest.raises(ValueError, match="no checkpoint.npz to resume from"):
        train(_config(tmp_path / "run"))


def test_out_naming_a_file_is_refused_at_once(tmp_path, no_build, capsys):
    (tmp_path / "file").write_text("")
    assert entry_point.main(_arguments(tmp_path / "file")) == 2
    assert "is a file, not a directory" in capsys.readouterr().err
    assert entry_point.main(_arguments(tmp_path / "file" / "run")) == 2
    assert "which is a file" in capsys.readouterr().err


def test_out_holding_other_files_is_refused_at_once(tmp_path, no_build, capsys):
    mine = tmp_path / "mine"
    (mine / "data").mkdir(parents=True)
    (mine / "notes.txt").write_text("mine")
    assert entry_point.main(_arguments(mine)) == 2
    error = capsys.readouterr().err.strip()
    assert error == (f"error: --out {mine} holds files that are not a training run's (data, notes.txt); choose a "
                     f"new or empty directory, e.g. --out {mine / 'run'}")
    assert sorted(path.name for path in mine.iterdir()) == ["data", "notes.txt"]  # untouched, no lock left


def test_a_finished_run_reruns_to_run_complete(straight_run, tmp_path, no_build, capsys):
    straight, _ = straight_run
    shutil.copytree(straight, tmp_path / "run")
    before = {path.name: path.read_bytes() for path in (tmp_path / "run").iterdir() if path.is_file()}
    start = time.perf_counter()
    assert entry_point.main(_arguments(tmp_path / "run")) == 0
    assert time.perf_counter() - start < 5
    assert capsys.readouterr().out.strip() == f"run complete: 128 frames, see {tmp_path / 'run'}"
    assert {path.name: path.read_bytes() for path in (tmp_path / "run").iterdir() if path.is_file()} == before


def test_a_finished_run_without_its_final_tables_only_evaluates(straight_run, tmp_path, no_build, monkeypatch,
                                                                capsys):
    straight, _ = straight_run
    shutil.copytree(straight, tmp_path / "run")
    evaluated = []

    def final_family(config, agent, camera, params, mesh, family, episode_set):
        evaluated.append((family, episode_set.num_episodes))
        result = {"seeds": list(config.final_eval_seeds), "num_goals": config.num_goals,
                  "num_episodes": episode_set.num_episodes}
        (Path(config.out) / f"final_{family}.json").write_text(json.dumps({"results": [result]}))
        return {}

    monkeypatch.setattr(evaluation, "final_family", final_family)
    arguments = _arguments(tmp_path / "run", final_eval=True, final_eval_families=("transfer",))
    assert entry_point.main(arguments) == 0
    captured = capsys.readouterr()
    assert evaluated == [("transfer", 2)]  # 128 frames: the smallest default, 2 episodes
    assert "final evaluation: 2 episodes x 5 seeds x 1 family" in captured.err
    assert "run complete: 128 frames; final evaluation written" in captured.out
    assert entry_point.main(arguments) == 0 and evaluated == [("transfer", 2)]  # the table is there now
    assert entry_point.main(arguments + ["--final-eval-seeds", "0"]) == 0  # another size: evaluated again
    assert evaluated == [("transfer", 2), ("transfer", 2)]


def test_the_default_final_evaluation_scales_with_the_run():
    assert TrainConfig().final_episodes() == 1000  # the paper's 2 M frames: the whole test set
    assert TrainConfig.flat(total_frames=4096, num_envs=8).final_episodes() == 2
    assert TrainConfig.flat(total_frames=100_000).final_episodes() == 50
    assert TrainConfig.flat(total_frames=4096, final_eval_episodes=500).final_episodes() == 500
    line = evaluation.describe_final_evaluation({"houseexpo": 2, "transfer": 2}, (0, 1, 2, 3, 4))
    assert line.startswith("final evaluation: 2 episodes x 5 seeds x 2 families")
    # No time guessed from the training's speed (it was 5x off): the bars show the measured one.
    assert "20 episodes of up to 500 steps, one compilation per family" in line and " min" not in line
    with pytest.raises(ValueError, match="--final-eval-episodes must be >= 1"):
        TrainConfig(final_eval_episodes=0).validate()


def test_metrics_of_a_chunk_reach_the_disk_before_its_checkpoint(straight_run, monkeypatch, tmp_path):
    """A Ctrl-C that lands after a chunk ran but before its records were written (here: while they
    are read back) must not leave a checkpoint past the last written record."""
    straight, _ = straight_run
    original, calls = loop.chunk_records, []

    def interrupted(*arguments):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return original(*arguments)

    monkeypatch.setattr(loop, "chunk_records", interrupted)
    config = _config(tmp_path / "run")
    with pytest.raises(KeyboardInterrupt):
        train(config)
    saved = json.loads((tmp_path / "run" / checkpoint.CHECKPOINT_INFO).read_text())["update_index"]
    assert [r["update"] for r in _updates(tmp_path / "run")] == list(range(1, saved + 1))
    monkeypatch.setattr(loop, "chunk_records", original)
    train(config)
    assert [r["update"] for r in _updates(tmp_path / "run")] == [1, 2, 3, 4]
    for resumed, reference in zip(_policy(tmp_path / "run"), _policy(straight), strict=True):
        np.testing.assert_array_equal(resumed, reference)


def test_a_ctrl_c_while_the_files_are_written_waits_for_them():
    # Python's own handler, as an interactive run has it (a test runner started in the background
    # inherits SIGINT ignored, and then a Ctrl-C could not arrive at all).
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        finished = []
        with pytest.raises(KeyboardInterrupt):
            with signals.interrupts_held():
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)
                finished.append(True)
        assert finished == [True]
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, inherited)


def test_repairing_the_log_drops_a_line_a_kill_cut_short(tmp_path):
    lines = [json.dumps({"update": update, "frames": 32 * update}) for update in (1, 2, 3)]
    (tmp_path / "metrics.jsonl").write_text("\n".join(lines) + "\n" + lines[2][:9])
    checkpoint.save_tree(tmp_path / "checkpoint.npz", [np.zeros(1)])  # as checkpoints were: no journal copy
    [note] = RunDirectory(tmp_path).repair_journals(2)
    assert (tmp_path / "metrics.jsonl").read_text() == lines[0] + "\n" + lines[1] + "\n"
    assert "the records of update 3 and a last line cut short" in note and "redone" in note


def test_a_nan_loss_stops_training_and_keeps_the_last_good_checkpoint(monkeypatch, tmp_path):
    original = loop.chunk_records

    def poisoned(metrics, first_update, count, batch_size, seconds):
        records, seed_records = original(metrics, first_update, count, batch_size, seconds)
        for record in records:
            if record["update"] == 3:
                record["total_loss"] = float("nan")
        return records, seed_records

    monkeypatch.setattr(loop, "chunk_records", poisoned)
    out = tmp_path / "nan"
    with pytest.raises(TrainingFailed, match=r"NaN at update 3 \(frame 96\).*update 2, is the checkpoint kept"):
        train(_config(out))
    assert json.loads((out / checkpoint.CHECKPOINT_INFO).read_text())["update_index"] == 2
    assert [r["update"] for r in _updates(out)] == [1, 2]


def test_cli_errors_exit_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        entry_point.main(["--no-such-option"])
    assert exit_info.value.code == 2
    assert entry_point.main(["--agent", "occant+fixed", "--out", str(tmp_path / "x")]) == 2
    assert "NAVIGATION+expo" in capsys.readouterr().err
    assert entry_point.main(["--num-envs", "6", "--num-minibatches", "4", "--out", str(tmp_path / "x")]) == 2
    assert entry_point.main(["--agent", "occant+expo", "--family", "mars", "--out", str(tmp_path / "x")]) == 2
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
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
    config = _config("unused").replace(use_map=False, no_turn_penalty=True, no_area_reward=True)
    assert not config.network.use_map and config.network.use_heuristic
    assert config.reward_scales() == {"turn_penalty": 0.0, "area_scale": 0.0}
    assert TrainConfig().reward_scales() == {}


# -------------------------------------------------------------------------- fault test
def _logged_updates(run_dir) -> list[int]:
    """The update of every training record of metrics.jsonl (a last line a kill cut short aside)."""
    path = run_dir / "metrics.jsonl"
    lines = [line for line in path.read_text().split("\n") if line] if path.exists() else []
    records = []
    for number, line in enumerate(lines):
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            assert number == len(lines) - 1, f"line {number + 1} of {path} is damaged"
    return [record["update"] for record in records if "eval" not in record]


def _checkpointed_update(run_dir) -> int:
    path = run_dir / checkpoint.CHECKPOINT_INFO
    return json.loads(path.read_text())["update_index"] if path.exists() else 0


def _kill_during_training(process, out, log_path, generator, update: int) -> None:
    """SIGKILL ``process`` a random fraction of an update after metrics.jsonl holds ``update``
    updates that this process wrote (past its "resuming" line, when it resumes), or once it ended."""
    deadline = time.monotonic() + 300

    def running():
        return process.poll() is None and time.monotonic() < deadline

    while running() and out.exists() and "resuming" not in log_path.read_text():
        time.sleep(0.01)
    while running() and len(_logged_updates(out)) < update:
        time.sleep(0.005)
    time.sleep(generator.uniform(0.0, 0.3))
    process.send_signal(signal.SIGKILL)
    process.wait()


def test_a_run_killed_at_random_points_resumes_exactly(straight_run, tmp_path):
    """SIGKILL (no handler runs) a CLI training run at random points of its chunks and rerun it each
    time: metrics.jsonl always holds every update up to the checkpoint exactly once, the rerun
    resumes from the checkpoint, the finished run equals the straight one, and rerunning it then
    says "run complete". Chunks of one update and checkpoints every two (schedule options: the same
    training) put kills between records and checkpoints. A compilation cache makes reruns quick."""
    straight, _ = straight_run
    out = tmp_path / "run"
    command = [sys.executable, "-m", "jaxcam.train", *_arguments(out, log_every=32, checkpoint_every=64)]
    environment = dict(os.environ, JAX_PLATFORMS="cpu", JAX_COMPILATION_CACHE_DIR=str(tmp_path / "cache"),
                       JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0", JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0",
                       PYTHONPATH=os.pathsep.join([str(Path(jaxcam.__file__).parents[1]),
                                                   os.environ.get("PYTHONPATH", "")]))
    generator = random.Random(13)
    after_kill = {}
    # Past update 1 (no checkpoint yet), then past update 2 of the rerun (its checkpoint is being written, or
    # the rerun resumed from it); a third kill, past update 3, cost 30 s more of the suite and met no other case.
    kill_after = (1, 2)
    for attempt in range(len(kill_after) + 1):
        log_path = tmp_path / f"stderr-{attempt}.txt"
        with open(log_path, "w") as log:
            process = subprocess.Popen(command, env=environment, stdout=log, stderr=log)
            if attempt == len(kill_after):  # the last rerun finishes
                assert process.wait(timeout=300) == 0, log_path.read_text()
                break
            _kill_during_training(process, out, log_path, generator, update=kill_after[attempt])
        checkpointed, logged = _checkpointed_update(out), _logged_updates(out)
        assert logged == list(range(1, len(logged) + 1)) and len(logged) >= checkpointed, (logged, checkpointed)
        after_kill[attempt] = (checkpointed, len(logged))
    assert _logged_updates(out) == [1, 2, 3, 4]
    assert _checkpointed_update(out) == 4
    for resumed, reference in zip(_policy(out), _policy(straight), strict=True):
        np.testing.assert_array_equal(resumed, reference)
    for attempt, (checkpointed, logged) in after_kill.items():
        text = (tmp_path / f"stderr-{attempt + 1}.txt").read_text()
        if "resuming" in text:  # from the checkpoint (checkpoint.json is written last: it may lag the file)
            update = int(text.split("resuming", 1)[1].split("at update ", 1)[1].split()[0])
            assert checkpointed <= update <= logged, (text, checkpointed, logged)
    rerun = subprocess.run(command, env=environment, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0 and rerun.stdout.strip() == f"run complete: 128 frames, see {out}", rerun.stderr


# -------------------------------------------------------------------------- the nested config
def test_the_command_line_stays_flat_and_fills_the_nested_configs():
    arguments = ["--num-envs", "36", "--learning-rate", "1e-4", "--hidden-size", "16", "--total-frames", "4096",
                 "--no-map-input", "--replan-interval", "4", "--agent", "fbe+expo", "--no-turn-penalty"]
    config = entry_point.parse_arguments(arguments)
    assert config.ppo == PPOConfig(num_envs=36, learning_rate=1e-4, total_frames=4096)
    assert config.network == ExpoConfig(hidden_size=16, use_map=False)
    assert config.agents == AgentConfig(replan_interval=4)
    assert config.agent == "fbe+expo" and config.no_turn_penalty
    assert config == TrainConfig.flat(num_envs=36, learning_rate=1e-4, hidden_size=16, total_frames=4096,
                                      use_map=False, replan_interval=4, agent="fbe+expo", no_turn_penalty=True)
    assert entry_point.parse_arguments([]) == TrainConfig()
    with pytest.raises(TypeError, match="no field"):
        TrainConfig.flat(no_such_field=1)


def test_help_lists_the_flat_options_with_their_help(capsys):
    with pytest.raises(SystemExit):
        entry_point.parse_arguments(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    for option, words in [("--num-envs", "Parallel environments"), ("--hidden-size", "GRU width"),
                          ("--no-map-input", "egocentric map"), ("--learning-rate-decay-updates", "falls linearly"),
                          ("--replan-interval", "wavefront"), ("--agent", "NAVIGATION+expo")]:
        assert option in text and words in text, option
    assert "--ppo." not in text and "--network." not in text


def _old_layout(config: TrainConfig) -> dict:
    """config.json as train wrote it before TrainConfig nested its configs."""
    network = json.loads(json.dumps(dataclasses.asdict(config.network)))
    train = {name: value for name, value in json.loads(json.dumps(dataclasses.asdict(config))).items()
             if name not in ("scenario", "ppo", "network", "agents", "end_to_end")}  # it had no EndToEndConfig
    train.update(json.loads(json.dumps(dataclasses.asdict(config.scenario))))
    train.update(json.loads(json.dumps(dataclasses.asdict(config.ppo))))
    net = config.network
    train.update(hidden_size=net.hidden_size, initial_stay_probability=net.initial_stay_probability,
                 no_map_input=not net.use_map, no_heuristic_input=not net.use_heuristic,
                 no_navigation_action_input=not net.use_navigation_action)
    return {"train": train, "network": network}


def test_training_episodes_run_to_their_own_budget_and_evaluations_to_500_steps():
    from jaxcam.training.setup import training_env

    config = _config("unused", training_step_budget=2500, found_rule="agent")
    env, _ = training_env(config)
    assert env.config.core.world.step_budget == 2500 and env.config.episode.found_rule == "agent"
    assert TrainConfig().training_step_budget == 2500
    with pytest.raises(ValueError, match="--found-rule"):
        _config("unused", found_rule="sometimes").validate()


def test_saved_configs_of_either_layout_read_alike(tmp_path):
    # A committed run directory of the old, flat layout.
    committed_file = Path(jaxcam.__file__).parents[1] / "experiments/results/runs/expo-occant/config.json"
    committed = json.loads(committed_file.read_text())
    fields = config_module.saved_train_fields(committed)
    assert fields["agent"] == "occant+expo" and fields["num_envs"] == 128 and fields["total_frames"] == 2_000_000
    assert fields["hidden_size"] == 512 and fields["map_features"] == 512 and fields["use_map"] is True
    assert fields["replan_interval"] == AgentConfig().replan_interval  # such runs took AgentConfig's defaults
    # Made before these options: 500-step training episodes, the oracle's FOUND, constant clip, bootstrapping.
    assert (fields["training_step_budget"], fields["found_rule"]) == (500, "oracle")
    assert fields["clip_decay"] is False and fields["bootstrap_truncated"] is True
    assert (fields["planner"], fields["planning_stride"]) == ("exact", 1)  # the planner of then
    assert "no_map_input" not in fields
    # The layout written now, and the old layout of the same config, read as the config's own fields.
    # (the old layout stored no AgentConfig: its runs planned with the exact planner at stride 1)
    config = _config(tmp_path / "run", use_map=False, learning_rate=1e-4, planner="exact", planning_stride=1)
    RunDirectory(tmp_path / "run").write_config(config)
    saved = json.loads((tmp_path / "run" / "config.json").read_text())
    assert saved["train"]["ppo"]["num_envs"] == 4 and saved["train"]["network"]["use_map"] is False
    expected = json.loads(json.dumps(config_module.flat_fields(dataclasses.asdict(config))))
    assert config_module.saved_train_fields(saved) == expected
    assert config_module.saved_train_fields(_old_layout(config)) == expected
    # As written before the scenario was nested: its fields at the top of "train", the body and noise unknown.
    before_scenario = json.loads(json.dumps(saved))
    scenario = before_scenario["train"].pop("scenario")
    before_scenario["train"].update({name: scenario[name] for name in ("family", "split", "num_goals", "found_rule")})
    assert config_module.saved_train_fields(before_scenario) == expected
    # A run that the old layout names resumes under the same config, and is refused under another.
    (tmp_path / "run" / "config.json").write_text(json.dumps(_old_layout(config)))
    RunDirectory(tmp_path / "run").check_config(config)
    with pytest.raises(ValueError, match="learning_rate: 0.0001 there, 0.00025 now"):
        RunDirectory(tmp_path / "run").check_config(config.replace(learning_rate=2.5e-4))
    with pytest.raises(ValueError, match="use_map: False there, True now"):
        RunDirectory(tmp_path / "run").check_config(config.replace(use_map=True))
