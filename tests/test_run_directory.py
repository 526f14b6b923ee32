"""The guarantees of the run directory (``jaxcam.training.run_directory``), each by fault injection:
one process at a time (a lock held by a live process refuses, a dead one's is taken over), torn and
damaged records repaired from the checkpoint or redone, SIGTERM handled as Ctrl-C, a full disk named
in one line with nothing half-written, non-finite weights never checkpointed nor scored, and old run
directories (checkpoints without a journal copy) still resuming."""

import dataclasses
import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import jax
import numpy as np
import pytest

import jaxcam
from jaxcam import checkpoint, evaluate
from jaxcam.training import RunDirectory, TrainConfig, journal, loop, main, train
from jaxcam.training.lock import LOCK_FILE
from jaxcam.training.run_directory import JOURNALS, NonFiniteWeights
from jaxcam.training.setup import ChunkRunner
from jaxcam.training.signals import EXIT_TERMINATED

# 4 envs x 8 steps = 32 frames per update; 4 updates; chunks (and checkpoints) of 2 updates; a small map
# encoder (8-channel convs, FC 32) keeps compilation short on the CPU (as tests/test_train.py).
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


def _lines(run_dir) -> list[str]:
    return (Path(run_dir) / journal.METRICS_FILE).read_text().splitlines()


def _updates(run_dir) -> list[int]:
    return [json.loads(line)["update"] for line in _lines(run_dir) if "eval" not in json.loads(line)]


def _policy(run_dir):
    with np.load(Path(run_dir) / checkpoint.POLICY) as archive:
        return [archive[f"arr_{index}"] for index in range(len(archive.files))]


def _same_policy(run_dir, reference) -> None:
    for new, old in zip(_policy(run_dir), _policy(reference), strict=True):
        np.testing.assert_array_equal(new, old)


def _checkpointed(run_dir) -> int:
    return json.loads((Path(run_dir) / checkpoint.CHECKPOINT_INFO).read_text())["update_index"]


def _one_error_line(capsys) -> str:
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert error.startswith("error: "), error
    return error


@pytest.fixture
def no_build(monkeypatch):
    def build(config):
        raise AssertionError("train built the env and trainer; the run directory should have decided first")

    monkeypatch.setattr(loop, "build", build)


@pytest.fixture(scope="module")
def straight_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("straight")
    train(_config(out))
    return out


@pytest.fixture
def finished_copy(straight_run, tmp_path):
    shutil.copytree(straight_run, tmp_path / "run")
    return tmp_path / "run"


# ------------------------------------------------------------------ 1. one process at a time
HOLD_LOCK = """
import fcntl, os, sys, time
descriptor = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT)
fcntl.flock(descriptor, fcntl.LOCK_EX)
os.write(descriptor, f"process {os.getpid()} on the test host".encode())
print("held", flush=True)
time.sleep(120)
"""


def test_a_second_process_on_the_same_out_is_refused(finished_copy, no_build, capsys):
    before = {path.name: path.read_bytes() for path in finished_copy.iterdir()}
    holder = subprocess.Popen([sys.executable, "-c", HOLD_LOCK, str(finished_copy / LOCK_FILE)],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert main(_arguments(finished_copy)) == 2
        error = _one_error_line(capsys)
        assert f"is in use by another training process (process {holder.pid} on the test host" in error
        assert "choose another --out" in error
    finally:
        holder.kill()
        holder.wait()
        holder.stdout.close()
    assert {path.name: path.read_bytes() for path in finished_copy.iterdir() if path.name != LOCK_FILE} == before


def test_the_lock_of_a_dead_process_is_taken_over(finished_copy, no_build, capsys):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    (finished_copy / LOCK_FILE).write_text(f"process {dead.stdout.strip()} on the test host\n")  # killed, say
    assert main(_arguments(finished_copy)) == 0
    captured = capsys.readouterr()
    assert f"took over the lock of {finished_copy} from process {dead.stdout.strip()}" in captured.err
    assert captured.out.startswith("run complete")
    assert not (finished_copy / LOCK_FILE).exists()  # released: a finished run directory holds no lock


def test_a_run_that_stops_before_writing_leaves_no_directory_behind(tmp_path, no_build):
    """The directory made to hold the lock goes again when nothing was written into it."""
    with pytest.raises(AssertionError, match="built the env"):
        train(_config(tmp_path / "out" / "run"))
    assert not (tmp_path / "out" / "run").exists()


# A training process (the CLI) on OUT, and a second one on the same OUT, then SIGTERM to the first.
@pytest.fixture(scope="module")
def terminated_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("terminated")
    out = root / "run"
    environment = dict(os.environ, JAX_PLATFORMS="cpu", PYTHONPATH=os.pathsep.join(
        [str(Path(jaxcam.__file__).parents[1]), os.environ.get("PYTHONPATH", "")]))
    command = [sys.executable, "-m", "jaxcam.train", *_arguments(out, total_frames=32 * 1000, log_every=32)]
    with open(root / "first.txt", "w") as log:
        first = subprocess.Popen(command, env=environment, stdout=log, stderr=log)
        try:
            deadline = time.monotonic() + 400
            while first.poll() is None and time.monotonic() < deadline and not (
                    (out / journal.METRICS_FILE).exists() and _lines(out)):
                time.sleep(0.05)
            second = subprocess.run(command, env=environment, capture_output=True, text=True, timeout=300)
            first.send_signal(signal.SIGTERM)
            first.wait(timeout=300)
        finally:
            if first.poll() is None:
                first.kill()
    return out, first.returncode, (root / "first.txt").read_text(), second


def test_a_second_training_process_is_refused_in_one_line(terminated_run):
    out, _, _, second = terminated_run
    assert second.returncode == 2, second.stderr
    assert second.stderr.strip().count("\n") == 0 and second.stderr.startswith("error: ")
    assert f"{out} is in use by another training process (process " in second.stderr


def test_sigterm_saves_a_checkpoint_and_says_so(terminated_run):
    out, returncode, stderr, _ = terminated_run
    assert returncode == EXIT_TERMINATED, stderr
    line = stderr.strip().splitlines()[-1]
    assert line.startswith("terminated (SIGTERM) at update ") and "metrics and checkpoint saved" in line, stderr
    update = int(line.split("at update ")[1].split(":")[0])
    assert update >= 1 and _checkpointed(out) == update
    assert _updates(out) == list(range(1, update + 1))
    assert not (out / LOCK_FILE).exists()


def test_sigterm_in_process_resumes_exactly(straight_run, tmp_path, monkeypatch, capsys):
    """SIGTERM landing after a chunk ran and before its records are written: the state reached before
    it is saved, exit 143, and the resumed run is the straight one."""
    original, calls = loop.chunk_records, []

    def terminated(*arguments):
        calls.append(1)
        if len(calls) == 2:
            os.kill(os.getpid(), signal.SIGTERM)
        return original(*arguments)

    monkeypatch.setattr(loop, "chunk_records", terminated)
    inherited = signal.signal(signal.SIGTERM, signal.SIG_DFL)  # what a process started by a scheduler has
    try:
        assert main(_arguments(tmp_path / "run")) == EXIT_TERMINATED
    finally:
        signal.signal(signal.SIGTERM, inherited)
    assert "terminated (SIGTERM) at update 2: metrics and checkpoint saved" in capsys.readouterr().err
    assert _checkpointed(tmp_path / "run") == 2 and _updates(tmp_path / "run") == [1, 2]
    monkeypatch.setattr(loop, "chunk_records", original)
    assert main(_arguments(tmp_path / "run")) == 0
    assert _updates(tmp_path / "run") == [1, 2, 3, 4]
    _same_policy(tmp_path / "run", straight_run)


# ------------------------------------------------------------------ 2. no record lost, none twice
def test_a_torn_last_line_is_reported_and_redone_from_the_checkpoint(straight_run, tmp_path, capsys):
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        train(_config(out), interrupt_after_chunks=1)  # checkpoint of update 2
    third = _lines(straight_run)[2]
    with open(out / journal.METRICS_FILE, "a") as handle:
        handle.write(third[: len(third) // 2])  # a crash while the record of update 3 was written
    capsys.readouterr()
    train(_config(out))
    err = capsys.readouterr().err
    assert "a last line cut short (a crash while it was written) after the checkpoint (update 2): dropped" in err
    assert _updates(out) == [1, 2, 3, 4]
    _same_policy(out, straight_run)


@pytest.mark.parametrize("damage", ["torn last line", "damaged middle line", "missing lines"])
def test_records_the_checkpoint_covers_are_restored_from_its_copy(finished_copy, no_build, capsys, damage):
    path = finished_copy / journal.METRICS_FILE
    whole = path.read_text()
    lines = whole.splitlines(keepends=True)
    if damage == "torn last line":
        path.write_text("".join(lines[:-1]) + lines[-1][:25])
    elif damage == "damaged middle line":
        path.write_text(lines[0] + lines[1].replace(",", ";", 3) + "".join(lines[2:]))
    else:
        path.write_text(lines[0])
    (finished_copy / "learning_curves.png").unlink()
    assert main(_arguments(finished_copy)) == 0
    err = capsys.readouterr().err
    assert f"{path}: " in err and "restored from the checkpoint's copy" in err
    assert path.read_text() == whole
    assert (finished_copy / "learning_curves.png").exists()  # drawn again from the restored records


def test_an_old_checkpoint_without_a_journal_copy_still_resumes(straight_run, tmp_path, capsys):
    """A run directory from before checkpoints kept the journal: resumed as it always was."""
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        train(_config(out), interrupt_after_chunks=1)
    path = out / checkpoint.CHECKPOINT
    with np.load(path) as archive:
        assert JOURNALS in archive.files
        leaves = [archive[f"arr_{index}"] for index in range(len(archive.files) - 1)]
    np.savez(path, *leaves)  # as jaxcam wrote it before: the leaves alone
    capsys.readouterr()
    train(_config(out))
    assert "resuming" in capsys.readouterr().err
    assert _updates(out) == [1, 2, 3, 4]
    _same_policy(out, straight_run)


# ------------------------------------------------------------------ 3. a full disk
def _full_disk_after(calls: int, monkeypatch, target, name: str):
    """``target.name`` writes some bytes then fails for want of space from its ``calls``-th call on."""
    original, count = getattr(target, name), []

    def failing(file, *arguments, **options):
        count.append(1)
        if len(count) >= calls:
            (file.write if hasattr(file, "write") else (lambda data: os.write(file, data)))(b"PK\x03\x04 half")
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return original(file, *arguments, **options)

    monkeypatch.setattr(target, name, failing)


def test_a_full_disk_while_checkpointing_is_one_line_and_leaves_nothing_half_written(straight_run, tmp_path,
                                                                                      monkeypatch, capsys):
    out = tmp_path / "run"
    _full_disk_after(3, monkeypatch, checkpoint.np, "savez")  # checkpoint, policy, then the second checkpoint
    assert main(_arguments(out)) == 1
    error = _one_error_line(capsys)
    assert error == (f"error: the disk is full writing {out / checkpoint.CHECKPOINT} (No space left on device); "
                     f"nothing is left half-written and the checkpoint of update 2 in {out} is kept: free some "
                     "space and rerun the same command to resume")
    assert not [path.name for path in out.iterdir() if "partial" in path.name]
    assert _checkpointed(out) == 2 and _updates(out) == [1, 2, 3, 4]
    monkeypatch.undo()
    assert main(_arguments(out)) == 0
    assert "the records of updates 3-4 after the checkpoint (update 2): dropped" in capsys.readouterr().err
    assert _updates(out) == [1, 2, 3, 4]
    _same_policy(out, straight_run)


def test_a_full_disk_while_logging_cuts_the_append_back_off(tmp_path, monkeypatch):
    path = tmp_path / journal.METRICS_FILE
    journal.append(path, [{"update": 1}])
    _full_disk_after(1, monkeypatch, journal.os, "fsync")
    with pytest.raises(OSError, match="No space left") as error:
        journal.append(path, [{"update": 2}, {"update": 3}])
    assert error.value.filename == str(path)
    assert path.read_text() == '{"update": 1}\n'


# ------------------------------------------------------------------ 4. finite weights only
def _poisoned_after(chunks: int, monkeypatch):
    """Training whose chunks from the ``chunks``-th on end with NaN weights (their losses stay finite)."""
    original, count = loop.build, []

    def build(config):
        setup = original(config)

        def run_chunk(runner_state, count_of_updates):
            state, metrics = setup.run_chunk(runner_state, count_of_updates)
            count.append(1)
            if len(count) >= chunks:
                params = jax.tree_util.tree_map(lambda leaf: leaf * np.float32("nan"), state.params)
                state = state.replace(params=params)
            return state, metrics

        # The poisoned runner compiles the program it wraps (training compiles it ahead of the first chunk).
        return dataclasses.replace(setup, run_chunk=ChunkRunner(run_chunk, setup.run_chunk.compile))

    monkeypatch.setattr(loop, "build", build)


def test_weights_gone_nan_stop_the_run_at_the_last_finite_update(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run"
    _poisoned_after(2, monkeypatch)
    assert main(_arguments(out, checkpoint_every=128)) == 1  # no checkpoint before the end
    error = _one_error_line(capsys)
    assert (f"the weights of seed 0 became NaN or infinite in updates 3-4 (frames up to 128); training stopped; "
            f"the last update with finite weights, update 2, is the checkpoint kept in {out}") in error
    assert _checkpointed(out) == 2 and _updates(out) == [1, 2]
    assert checkpoint.count_non_finite(_policy(out))[0] == 0


def test_weights_gone_nan_in_the_first_chunk_name_no_checkpoint(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run"
    _poisoned_after(1, monkeypatch)
    assert main(_arguments(out)) == 1
    assert f"training stopped before its first update was kept, so {out} holds no checkpoint" in \
        _one_error_line(capsys)
    assert not (out / checkpoint.CHECKPOINT).exists() and not (out / checkpoint.POLICY).exists()


def test_save_refuses_non_finite_weights(tmp_path):
    state = types.SimpleNamespace(params={"w": np.array([[1.0, np.inf]], np.float32)}, update_index=np.array([3]))
    with pytest.raises(NonFiniteWeights, match="update 3 hold 1 NaN or infinite values of 2: not saved"):
        RunDirectory(tmp_path).save(state, 96)
    assert list(tmp_path.iterdir()) == []


@pytest.fixture
def nan_policy(finished_copy):
    path = finished_copy / checkpoint.POLICY
    with np.load(path) as archive:
        leaves = [archive[f"arr_{index}"] for index in range(len(archive.files))]
    leaves[0] = np.full_like(leaves[0], np.nan)
    np.savez(path, *leaves)  # what a run that diverged wrote before weights were checked
    return finished_copy


def test_evaluate_refuses_a_policy_with_non_finite_weights(nan_policy, capsys):
    arguments = ["--agents", "occant+expo", "--checkpoint", str(nan_policy), "--family", "transfer",
                 "--num-episodes", "1", "--seeds", "0", "--steps", "5", "--no-progress"]
    assert evaluate.main(arguments) == 2
    error = _one_error_line(capsys)
    assert f"the policy {nan_policy / checkpoint.POLICY} holds " in error and "NaN or infinite weights" in error


def test_a_finished_run_with_non_finite_weights_is_not_scored(nan_policy, no_build, capsys):
    assert main(_arguments(nan_policy, final_eval=True, final_eval_families=("transfer",))) == 2
    assert "NaN or infinite weights" in _one_error_line(capsys)


def test_a_learning_rate_that_overflows_float32_is_refused_by_name(tmp_path, capsys):
    assert main(_arguments(tmp_path / "run", learning_rate=1e39)) == 2
    assert "learning_rate = 1e+39 overflows float32" in _one_error_line(capsys)
    assert main(_arguments(tmp_path / "run", learning_rate=1e-46)) == 2
    assert "learning_rate must be positive in float32" in _one_error_line(capsys)
    assert main(_arguments(tmp_path / "run", seed=-1)) == 2
    assert "--seed (and --seed + --num-seeds - 1) must be whole numbers from 0 to 4294967295" in \
        _one_error_line(capsys)
    assert not (tmp_path / "run").exists()
