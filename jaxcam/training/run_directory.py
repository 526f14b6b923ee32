"""The run directory of ``python -m jaxcam.train --out DIR``: one object for its files and the rules that keep them.

A single-seed run keeps its files in DIR:

- ``config.json``: the config that made the run (a resume must match it);
- ``metrics.jsonl``: one record a line per PPO update and per periodic evaluation (``journal``);
- ``checkpoint.npz``: the whole runner state, so a resume continues exactly where the run stopped, and
  a copy of the metrics journal as it stood then; ``checkpoint.json`` (frames, update) beside it;
- ``policy.npz``: the trained weights alone, what ``python -m jaxcam.evaluate --checkpoint DIR`` loads;
- ``learning_curves.png``, ``final_<family>.md`` / ``.json``, ``tensorboard/``.

A run of several seeds keeps in DIR the mean records, the checkpoint of all seeds (a leading seed axis)
and the mean final tables, and in ``DIR/seed-<s>/`` a single-seed run directory per seed (config,
records, policy, ``checkpoint.json``, final tables); the checkpoint in DIR holds every seed's journal
copy. The runner state in memory always has the seed axis; a single-seed checkpoint is stored
without it, as it always was, so old run directories resume.

The guarantees (each checked by a fault-injection test in ``tests/test_run_directory.py``):

1. **One process at a time.** ``locked()`` holds an exclusive lock (``lock``); a second process on the
   same DIR is refused in one line (exit 2), naming the holder; the lock of a process that died is
   taken over, and that is said.
2. **Never overwritten unasked.** A directory that holds a run is only started over with
   ``--overwrite`` / ``--no-resume``, and then its files first move to ``DIR/previous-<time>/``; a config
   that does not match the directory's, a damaged checkpoint, or a directory of files no run wrote, is
   refused before the setup's minute.
3. **No record lost, none twice.** Records are fsynced (``log``) before the checkpoint that covers
   them is written (``save``), and the checkpoint carries a copy of every journal as it stood. On
   resume (``repair_journals``) a torn last line, a damaged line or a missing one is reported in one
   line, the lines the checkpoint covers are restored from its copy, and the updates past it are
   redone, so each update is logged exactly once.
4. **Whole files only.** Every file is written to a temporary name and renamed (a reader, a kill or a
   full disk sees the old file or the new one); a journal append that fails is cut back off. A full
   disk ends the run with one line (``disk_full``) naming the file and the checkpoint that is kept.
5. **Finite weights only.** ``save`` refuses weights with a NaN or an infinity (``NonFiniteWeights``),
   and ``load`` / ``load_policy`` refuse a checkpoint or a policy that holds them (written before
   this rule), so the last checkpoint is always one a run can continue from or be scored by.

The training loop (``jaxcam.training.loop``) adds the last piece: a Ctrl-C or a SIGTERM never lands
between the records and the checkpoint (``signals.interrupts_held``), and it saves a checkpoint.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import json
import math
import os
import sys
import time
import zipfile
from pathlib import Path

import numpy as np

from jaxcam import checkpoint, evaluate
from jaxcam.agents.learned import finite_policy, learned_network, weights_template
from jaxcam.ppo import add_seed_axis, seed_slice
from jaxcam.training import journal
from jaxcam.training.config import SCHEDULE_FIELDS, TrainConfig, saved_train_fields, seed_directory_name
from jaxcam.training.lock import Lock, RunDirectoryLocked
from jaxcam.training.monitoring import PARTIAL_CURVES

PREVIOUS_PREFIX = "previous-"  # where an overwritten run's files go: DIR/previous-<UTC time>/
# What ``train`` does with a run directory, decided from its files before the slow setup.
FRESH, RESUME, FINISHED = "fresh", "resume", "finished"
JOURNALS = "metrics_journals"  # the checkpoint's attachment: {journal path relative to DIR: its text}
DISK_FULL = (errno.ENOSPC, errno.EDQUOT)

__all__ = ["FINISHED", "FRESH", "RESUME", "DiskFull", "NonFiniteWeights", "RunDirectory", "RunDirectoryLocked",
           "TrainingFailed"]


class TrainingFailed(RuntimeError):
    """Training stopped on something a rerun with the same options would meet again (exit 1)."""


class DiskFull(TrainingFailed):
    """A file of the run directory could not be written: the disk (or the quota) is full."""


class NonFiniteWeights(TrainingFailed):
    """Weights with a NaN or an infinity were about to be saved."""


def _is_run_file(name: str) -> bool:
    """Whether ``name`` (an entry of a run directory) was written by a training run."""
    return (name in (checkpoint.CONFIG, journal.METRICS_FILE, checkpoint.CHECKPOINT, checkpoint.CHECKPOINT_INFO,
                     checkpoint.POLICY, "learning_curves.png", "tensorboard")
            or name.endswith((".partial", PARTIAL_CURVES))
            or (name.startswith("final_") and name.endswith((".md", ".json")))
            or name.startswith(seed_directory_name("")))


def is_disk_full(error: BaseException) -> bool:
    return isinstance(error, OSError) and error.errno in DISK_FULL


class RunDirectory:
    """A training run's files (see the module docstring for the files and the guarantees).

    ``seeds``: the training seeds of a several-seed run, each with its own ``DIR/seed-<s>/``; empty for
    a single-seed run, whose seed's files are DIR's own.
    """

    def __init__(self, path, seeds=()):
        self.path = Path(path)
        self.seeds = tuple(seeds)
        self.seed_directories = [RunDirectory(self.path / seed_directory_name(seed)) for seed in self.seeds]
        self.checkpointed_update: int | None = None  # the update of the last checkpoint read or written
        self._journals: dict[RunDirectory, str] = {}  # what each journal holds, written by this process
        self._lock = Lock(self.path)

    @classmethod
    def of(cls, config: TrainConfig) -> RunDirectory:
        return cls(config.out, config.seeds if config.num_seeds > 1 else ())

    @property
    def directories(self) -> list[RunDirectory]:
        """This directory and its seeds' (each has a journal, a policy and a checkpoint.json)."""
        return [self, *self.seed_directories]

    @property
    def seed_runs(self) -> list[RunDirectory]:
        """The directory of each training seed's own files (its records, policy, final tables): DIR itself
        for one seed, DIR/seed-<s>/ each for several."""
        return self.seed_directories or [self]

    @property
    def has_checkpoint(self) -> bool:
        return (self.path / checkpoint.CHECKPOINT).exists()

    def run_files(self) -> list[str]:
        if not self.path.is_dir():
            return []
        return sorted(entry.name for entry in self.path.iterdir() if _is_run_file(entry.name))

    # ------------------------------------------------------------------ guarantee 1: one process at a time
    @contextlib.contextmanager
    def locked(self):
        """Hold the directory's exclusive lock for the block (made if missing; a directory this made and
        nothing wrote into is removed again). ``RunDirectoryLocked`` if another process holds it."""
        self.check_usable()
        made = not self.path.exists()
        self.path.mkdir(parents=True, exist_ok=True)
        try:
            self._lock.acquire()
        except BaseException:
            if made:
                _remove_if_empty(self.path)
            raise
        try:
            if self._lock.previous_holder:
                print(f"took over the lock of {self.path} from {self._lock.previous_holder}, which is no longer "
                      "running", file=sys.stderr)
            yield self
        finally:
            self._lock.release()
            if made:
                _remove_if_empty(self.path)

    # ------------------------------------------------------------------ guarantee 2: what a rerun does
    def check_usable(self) -> None:
        """ValueError unless ``path`` is, or can be made as, a writable directory."""
        if self.path.exists() and not self.path.is_dir():
            raise ValueError(f"--out {self.path} is a file, not a directory; choose a directory for the run "
                             "(it is made if missing)")
        existing = next(parent for parent in (self.path, *self.path.parents) if parent.exists())
        if not existing.is_dir():
            raise ValueError(f"--out {self.path} lies under {existing}, which is a file; choose another --out")
        if not os.access(existing, os.W_OK | os.X_OK):
            raise ValueError(f"--out {self.path}: {existing} is not writable; choose another --out")

    def prepare(self, config: TrainConfig) -> str:
        """FRESH, RESUME or FINISHED for ``config``, checked on the files alone; moves the files of a
        run aside first when the config says start over. ValueError naming the problem and the fix
        for a directory that can not be used as it is."""
        self.check_usable()
        files = self.run_files()
        self.check_no_other_files()
        if not files:
            return FRESH
        if not config.resume or config.overwrite:
            moved = self.move_aside(files)
            print(f"moved the files of the run in {self.path} to {moved}", file=sys.stderr)
            return FRESH
        if self.has_checkpoint:
            self.check_config(config)
            self.check_checkpoint_readable()
            info = self.checkpoint_info()
            finished = info is not None and info.get("update_index", -1) >= config.ppo.num_updates
            return FINISHED if finished and (self.path / checkpoint.POLICY).exists() else RESUME
        # Stopped before its first checkpoint: the run restarts from its seed, which redoes the
        # logged updates exactly, so nothing is lost. Anything more (a checkpoint.json, a policy,
        # final tables, more updates than come before a first checkpoint: a run whose checkpoint
        # was deleted) would be lost: refuse.
        ignorable = {checkpoint.CONFIG, journal.METRICS_FILE, "tensorboard"}
        if checkpoint.CONFIG in files and all(name in ignorable or name.endswith(".partial") for name in files):
            self.check_config(config)
            if self._stopped_before_first_checkpoint(config):
                return RESUME
        raise ValueError(f"{self.path} holds a training run ({', '.join(files)}) but no {checkpoint.CHECKPOINT} to "
                         f"resume from; pass --overwrite to move its files into {self.path / PREVIOUS_PREFIX}<time>/ "
                         "and start over, or choose another --out")

    def other_files(self) -> list[str]:
        """Entries of the directory that no training run wrote (hidden ones, the lock and the folders of
        runs moved aside left out), sorted."""
        if not self.path.is_dir():
            return []
        return sorted(entry.name for entry in self.path.iterdir()
                      if not (_is_run_file(entry.name) or entry.name.startswith((".", PREVIOUS_PREFIX))))

    def check_no_other_files(self) -> None:
        """ValueError if the directory holds files a run did not write: a run would scatter its files among
        them (and ``--overwrite`` would then move only its own), so it gets a directory of its own."""
        others = self.other_files()
        if others and not self.run_files():
            shown = ", ".join(others[:5]) + (f" and {len(others) - 5} more" if len(others) > 5 else "")
            raise ValueError(f"--out {self.path} holds files that are not a training run's ({shown}); choose a new "
                             f"or empty directory, e.g. --out {self.path / 'run'}")

    def _stopped_before_first_checkpoint(self, config: TrainConfig) -> bool:
        """Whether metrics.jsonl holds no update past the first checkpoint of the run that wrote it
        (its log and checkpoint intervals, from its config.json)."""
        try:
            saved = saved_train_fields(checkpoint.read_json(self.path / checkpoint.CONFIG))
            log_every, checkpoint_every = int(saved["log_every"]), int(saved["checkpoint_every"])
        except (ValueError, KeyError, TypeError):
            return False
        ppo = config.ppo
        chunk = max(1, min(ppo.num_updates, log_every // ppo.batch_size))
        updates_to_checkpoint = math.ceil(checkpoint_every / ppo.batch_size)
        first_checkpoint = math.ceil(updates_to_checkpoint / chunk) * chunk  # it is written after a whole chunk
        logged = [record.get("update", 0) for record in self.records()]
        return max(logged, default=0) <= first_checkpoint

    def move_aside(self, files) -> Path:
        """Move ``files`` (names in the directory) into a new ``previous-<UTC time>`` folder."""
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        target = self.path / f"{PREVIOUS_PREFIX}{stamp}"
        suffix = 1
        while target.exists():
            suffix += 1
            target = self.path / f"{PREVIOUS_PREFIX}{stamp}-{suffix}"
        target.mkdir()
        for name in files:
            os.replace(self.path / name, target / name)
        return target

    def check_config(self, config: TrainConfig) -> None:
        # A config.json written before --num-buckets existed trained on the padded bank (1).
        saved = {"num_buckets": 1, **saved_train_fields(checkpoint.read_json(self.path / checkpoint.CONFIG))}
        current = json.loads(json.dumps(config.identity()))
        differing = sorted(name for name in set(saved) | set(current)
                           if name not in SCHEDULE_FIELDS and saved.get(name) != current.get(name))
        if differing:
            pairs = ", ".join(f"{name}: {saved.get(name)!r} there, {current.get(name)!r} now" for name in differing)
            previous = self.path / PREVIOUS_PREFIX
            raise ValueError(f"the checkpoint in {self.path} was made by another config ({pairs}); rerun with "
                             f"its config, pass --no-resume to start over (its files move to {previous}<time>/), "
                             "or choose another --out")

    def check_checkpoint_readable(self) -> None:
        """ValueError if checkpoint.npz is not a whole archive (its shapes are checked when it is loaded)."""
        path = self.path / checkpoint.CHECKPOINT
        try:
            with zipfile.ZipFile(path) as archive:
                damaged = archive.testzip()
        except (zipfile.BadZipFile, OSError, EOFError) as error:
            damaged = f"{type(error).__name__}: {error}"
        if damaged is not None:
            raise ValueError(f"the checkpoint {path} is damaged or truncated ({damaged}); delete it to start over, "
                             "or restore a good copy")

    def checkpoint_info(self) -> dict | None:
        path = self.path / checkpoint.CHECKPOINT_INFO
        return checkpoint.read_json(path) if path.exists() else None

    # ------------------------------------------------------------------ writing
    def write_config(self, config: TrainConfig) -> None:
        """config.json of the run, and of each seed's directory (made here)."""
        configs = [config, *(config.seed_configs() if self.seed_directories else ())]
        for directory, seed_config in zip(self.directories, configs, strict=True):
            directory.path.mkdir(parents=True, exist_ok=True)
            checkpoint.write_json(directory.path / checkpoint.CONFIG, {
                "train": json.loads(json.dumps(dataclasses.asdict(seed_config))),
                "network": json.loads(json.dumps(dataclasses.asdict(seed_config.network))),
            })

    def log(self, records, seed_records=()) -> None:
        """Append ``records`` (dicts) to the run's journal and ``seed_records[i]`` to seed i's, each on disk
        (fsynced) when this returns. One seed: its records are the run's own (it has no seed directories)."""
        rows_of = [records, *(seed_records if self.seed_directories else ())]
        for directory, rows in zip(self.directories, rows_of, strict=True):
            self._journals[directory] = self._journal(directory) + journal.append(directory.path / journal.METRICS_FILE,
                                                                                  rows)

    def _journal(self, directory: RunDirectory) -> str:
        """What ``directory``'s journal holds: as this process wrote it, or as the file has it."""
        if directory not in self._journals:
            self._journals[directory] = journal.read(directory.path / journal.METRICS_FILE)
        return self._journals[directory]

    def save(self, runner_state, frames: int) -> None:
        """The checkpoint of ``runner_state`` (seed axis first) with a copy of every journal, then the
        policies, then checkpoint.json; ``NonFiniteWeights`` (nothing written) if a weight is NaN or
        infinite."""
        update = update_index(runner_state)
        bad, total = checkpoint.count_non_finite(runner_state.params)
        if bad:
            raise NonFiniteWeights(f"the weights of update {update} hold {bad:,} NaN or infinite values of {total:,}: "
                                   f"not saved, the checkpoint in {self.path} stays at update "
                                   f"{self.checkpointed_update or 0}")
        copies = {self._relative(directory): self._journal(directory) for directory in self.directories}
        checkpoint.save_tree(self.path / checkpoint.CHECKPOINT, self._stored(runner_state),
                             attachments={JOURNALS: json.dumps(copies).encode()})
        self._stored_policies(runner_state.params, frames, update)
        self.checkpointed_update = update

    def _stored_policies(self, params, frames: int, update: int) -> None:
        self.save_policy(self._stored(params), frames, update)
        for index, directory in enumerate(self.seed_directories):
            directory.save_policy(seed_slice(params, index), frames, update)

    def save_policy(self, params, frames: int, update: int) -> None:
        # checkpoint.json last: when it names an update, the checkpoint and the policy hold it.
        checkpoint.save_tree(self.path / checkpoint.POLICY, params)
        checkpoint.write_json(self.path / checkpoint.CHECKPOINT_INFO, {"frames": frames, "update_index": update})

    def _stored(self, tree):
        """``tree`` (seed axis first) as the checkpoint stores it: a single-seed run without the axis (the
        layout of the run directories made before the axis was always there)."""
        return tree if self.seed_directories else seed_slice(tree, 0)

    def _relative(self, directory: RunDirectory) -> str:
        return (directory.path / journal.METRICS_FILE).relative_to(self.path).as_posix()

    # ------------------------------------------------------------------ reading
    def load(self, template):
        """The runner state of the checkpoint, seed axis first (``template``: its shapes, e.g.
        ``setup.initial_runner_state(..., shape_only=True)``). ValueError for a file of another config, a
        damaged one, or one whose weights are not finite."""
        path = self.path / checkpoint.CHECKPOINT
        stored = checkpoint.load_tree(path, self._stored(template))
        bad, total = checkpoint.count_non_finite(stored.params)
        if bad:  # written before checkpoints were checked: nothing to continue from
            raise ValueError(f"the checkpoint {path} holds {bad:,} NaN or infinite weights of {total:,} (the run "
                             "diverged); start over with --no-resume and a lower --learning-rate or --max-grad-norm")
        state = stored if self.seed_directories else add_seed_axis(stored)
        self.checkpointed_update = update_index(state)
        return state

    def load_policy(self, config: TrainConfig):
        """The trained weights of a single-seed run directory; ValueError if any is NaN or infinite."""
        agent = config.parsed_agent
        network = learned_network(agent.navigation, agent.camera, config.network, config.end_to_end, config.num_goals)
        return finite_policy(checkpoint.load_tree(self.path / checkpoint.POLICY, weights_template(network)),
                             self.path / checkpoint.POLICY)

    def records(self) -> list[dict]:
        """The intact records of metrics.jsonl."""
        return journal.records(self.path / journal.METRICS_FILE)

    def repair_journals(self, update: int) -> list[str]:
        """Make every journal (the run's and each seed's) hold exactly the records up to ``update``, the
        checkpoint's, restoring them from the checkpoint's copy where a line is torn, damaged or missing
        (guarantee 3); one line for each thing that was wrong."""
        copies = self._journal_copies()
        notes = []
        for directory in self.directories:
            path = directory.path / journal.METRICS_FILE
            text, found = journal.repair(path, copies.get(self._relative(directory)), update,
                                         since_checkpoint=self.has_checkpoint)
            if text != journal.read(path):
                journal.rewrite(path, text)
            self._journals[directory] = text
            notes += found
        return notes

    def _journal_copies(self) -> dict[str, str]:
        """The journals the checkpoint keeps, by path relative to DIR: empty ones for a run without a checkpoint
        (it restarts from its seed), none for a checkpoint made before they were kept (``journal.repair`` then
        checks the files on their own)."""
        if not self.has_checkpoint:
            return {self._relative(directory): "" for directory in self.directories}
        path = self.path / checkpoint.CHECKPOINT
        data = checkpoint.load_attachment(path, JOURNALS)
        try:
            return {} if data is None else json.loads(data.decode())
        except (UnicodeDecodeError, json.JSONDecodeError) as error:
            raise ValueError(f"the checkpoint {path} is damaged (its copy of the metrics: {error}); delete it to "
                             "start over, or restore a good copy") from None

    def final_families_to_run(self, config: TrainConfig) -> tuple[str, ...]:
        """The families of ``final_eval_families`` whose final table is missing or of another size."""
        missing = []
        for family in config.final_eval_families:
            path = self.path / f"final_{family}.json"
            try:
                result = json.loads(path.read_text())["results"][0]
                available = evaluate.episode_set_for(family, "test", config.num_goals).num_episodes
                done = (result["seeds"] == list(config.final_eval_seeds) and result["num_goals"] == config.num_goals
                        and result["num_episodes"] == min(config.final_episodes(), available))
            except (OSError, ValueError, KeyError, IndexError, TypeError):
                done = False  # no table, a damaged one, or no test set (the evaluation names that)
            if not done:
                missing.append(family)
        return tuple(missing)

    # ------------------------------------------------------------------ guarantee 4: a full disk
    def disk_full(self, error: OSError) -> DiskFull:
        """The one-line error of a write that failed for want of space (``error``)."""
        where = f" writing {error.filename}" if error.filename else ""
        kept = (f"the checkpoint of update {self.checkpointed_update} in {self.path} is kept"
                if self.checkpointed_update else f"{self.path} holds no checkpoint yet")
        return DiskFull(f"the disk is full{where} ({error.strerror or os.strerror(error.errno)}); nothing is left "
                        f"half-written and {kept}: free some space and rerun the same command to resume")


def update_index(runner_state) -> int:
    """Updates done (every seed of a several-seed state has done the same number)."""
    return int(np.asarray(runner_state.update_index).reshape(-1)[0])


def _remove_if_empty(path: Path) -> None:
    with contextlib.suppress(OSError):
        path.rmdir()

