"""``python -m jaxcam.train``: train the EXPO camera policy with PPO on top of a planner, or an end-to-end agent.

The camera network (``jaxcam.agents.networks``) learns on ``PlannerCameraEnv`` (the planner
drives the body; the camera policy's only action is the camera's; reward = paper Eq. 1's camera
reward) with ``jaxcam.ppo``. Defaults: EXPO + occant on houseexpo train, 3-ON, 2 M frames,
the PPO settings of paper Suppl. E. Example::

    python -m jaxcam.train --agent occant+expo --total-frames 2000000 --num-envs 128 --seed 0 \\
        --out runs/expo-occant

An end-to-end agent (``ddppo+fixed``, ``multion+expo``, ...: ``jaxcam.agents.end_to_end``) is one
network on the MultiON env itself, trained on its variant's reward (the paper: 30 M frames)::

    python -m jaxcam.train --agent multion+expo --total-frames 30000000 --num-envs 256 --num-seeds 3 \\
        --out runs/multion-expo

The run directory gets ``config.json``, ``metrics.jsonl`` (one line per PPO update and per
evaluation), ``checkpoint.npz`` (the whole runner state; rerunning the same command resumes
exactly where it stopped), ``policy.npz`` (the camera weights, for ``python -m jaxcam.evaluate
--agents occant+expo --checkpoint DIR``), ``learning_curves.png`` and the final evaluation
tables on houseexpo test and on the transfer family (``final_<family>.md`` / ``.json``).
Ctrl-C saves a checkpoint first; a NaN loss stops the run and keeps the last good checkpoint.

Nothing is lost: every record of an update is on disk before a checkpoint that includes it, so a
rerun after a crash or a kill resumes from the last checkpoint with each update logged once; a
finished run reruns to "run complete" in seconds; a directory that holds a run is never
overwritten unless ``--no-resume`` or ``--overwrite`` says so, and then its files are first
moved into ``DIR/previous-<time>/``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import signal
import sys
import threading
import time
import zipfile
from pathlib import Path
from typing import Annotated

import jax
import jax.numpy as jnp
import numpy as np
import tyro

from jaxcam import buckets, checkpoint, distributed, episodes, evaluate
from jaxcam.agents import MAPPER_OF, Agent, PlannerCameraEnv
from jaxcam.agents.end_to_end import EndToEndConfig, EndToEndEnv, env_config
from jaxcam.agents.learned import learned_network, policy_of, weights_template
from jaxcam.agents.networks import ExpoConfig
from jaxcam.config import AgentConfig, WorldConfig, _require
from jaxcam.ppo import PPOConfig, make_trainer
from jaxcam.registry import FAMILIES, make

INFO_KEYS = evaluate.METRICS  # episode metrics of the step's info averaged per update
EXIT_USER_ERROR = 2
EXIT_FAILED = 1
EXIT_INTERRUPTED = 130
FULL_TEST_SET = 1000  # episodes of a shipped test set (experiments/make_episode_sets.py)
FRAMES_PER_FINAL_EPISODE = 2000
MIN_FINAL_EPISODES = 2

# Fields that may differ between a run and its resume (they do not change what is trained).
SCHEDULE_FIELDS = frozenset({
    "out", "resume", "overwrite", "progress", "log_every", "checkpoint_every", "eval_every", "eval_episodes",
    "final_eval", "final_eval_episodes", "final_eval_seeds", "final_eval_families", "eval_batch_size", "devices",
})


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Train a learned camera (EXPO) with PPO on top of a navigation planner (paper Sec. 3.2 and Suppl. E)."""

    agent: str = "occant+expo"
    """NAVIGATION+expo: the planner that drives the body (occant, fbe or oracle) and the learned camera; or an
    end-to-end agent, ddppo or multion + fixed, naive, expo, separated, four or enhanced (jaxcam.agents.end_to_end)."""
    family: str = "houseexpo"
    """Scene family to train on (houseexpo, procgen, transfer)."""
    split: str = "train"
    """Split of the family to train on."""
    num_goals: int = 3
    """N of N-ON (1, 2 or 3)."""
    num_scenes: int | None = None
    """Use only the first K scenes of the split (default: all)."""
    num_train_episodes: int = 512
    """Training episodes sampled on the split from --seed (an episode bank; resets draw from it)."""
    num_buckets: int = 1
    """Scene buckets of similar size, each stepped on a grid its size (jaxcam.buckets; 1: one padded bank). The
    envs are dealt in proportion to the buckets' episodes; episodes and auto-reset stay as on the padded bank. The
    periodic and final evaluations sweep their sets in as many buckets (the same per-episode results)."""
    seed: int = 0
    """Seed of the network, the training episodes and the rollouts."""
    num_seeds: int = 1
    """Training seeds trained side by side in one program (vmapped): --seed, --seed + 1, ...; they share the
    training episodes (sampled from --seed). With more than one, OUT/seed-<s>/ holds each seed's metrics, policy
    and final tables (a run directory of its own for python -m jaxcam.evaluate --checkpoint), and OUT their mean."""
    out: str = "runs/expo-occant"
    """Run directory (config, metrics, checkpoints, evaluation tables, pictures)."""

    ppo: Annotated[PPOConfig, tyro.conf.OmitArgPrefixes] = dataclasses.field(default_factory=PPOConfig)
    """PPO (jaxcam.ppo.PPOConfig; its options are flat: --num-envs, --total-frames, --learning-rate, ...)."""
    network: Annotated[ExpoConfig, tyro.conf.OmitArgPrefixes] = dataclasses.field(default_factory=ExpoConfig)
    """The camera network (jaxcam.agents.networks.ExpoConfig: --hidden-size, --no-map-input, ...)."""
    agents: Annotated[AgentConfig, tyro.conf.OmitArgPrefixes] = dataclasses.field(default_factory=AgentConfig)
    """The planner agents (jaxcam.config.AgentConfig: --replan-interval, ...)."""
    end_to_end: Annotated[EndToEndConfig, tyro.conf.OmitArgPrefixes] = dataclasses.field(
        default_factory=EndToEndConfig)
    """The end-to-end networks (jaxcam.agents.end_to_end.EndToEndConfig: --rgbd-features, --image-size, ...)."""
    no_heuristic_reward: bool = False
    """Ablation: alpha = 0 in the camera reward (no heuristic-direction term)."""
    no_area_reward: bool = False
    """Ablation: beta = 0 in the camera reward (no explored-area term)."""
    no_turn_penalty: bool = False
    """Ablation: no -1 when the camera motor moves."""

    log_every: int = 50_000
    """Frames between progress/metrics flushes (one compiled chunk of updates)."""
    checkpoint_every: int = 250_000
    """Frames between checkpoints."""
    eval_every: int = 500_000
    """Frames between evaluations on houseexpo val (0: never)."""
    eval_episodes: int = 50
    """Episodes of the val set per periodic evaluation (one seed)."""
    final_eval: bool = True
    """Evaluate on houseexpo test and the transfer family at the end."""
    final_eval_episodes: int | None = None
    """Episodes of each final test set (default: one per 2,000 frames trained, 2 to 1,000; 2 M frames: all)."""
    final_eval_seeds: tuple[int, ...] = evaluate.DEFAULT_SEEDS
    final_eval_families: tuple[str, ...] = ("houseexpo", "transfer")
    eval_batch_size: int = 1024
    """Envs per compiled evaluation chunk."""
    devices: int | None = None
    """Local devices to spread the envs over (default: all; --num-envs must be a multiple)."""
    resume: bool = True
    """Continue from the run directory's checkpoint (--no-resume: start over; its files go to OUT/previous-<time>/)."""
    overwrite: bool = False
    """Start over even when --out holds a run; its files are first moved into OUT/previous-<time>/."""
    progress: bool = True
    """Show progress bars."""

    # ---------------------------------------------------------------- derived
    @property
    def parsed_agent(self) -> Agent:
        return Agent.parse(self.agent)

    @classmethod
    def flat(cls, **values) -> TrainConfig:
        """The default config with ``values`` changed, by flat field names (``num_envs``,
        ``hidden_size``, ``replan_interval``, ``use_map`` for --no-map-input: a field of ``ppo``,
        ``network`` or ``agents``, or of the config itself); see ``replace``."""
        return cls().replace(**values)

    def replace(self, **values) -> TrainConfig:
        """This config with ``values`` changed, each named by its field's own name: a field of the
        config itself, or of its ``ppo``, ``network`` or ``agents`` (the names are unique)."""
        nested: dict[str, dict] = {name: {} for name in NESTED_CONFIGS}
        top = {}
        for name, value in values.items():
            owner = _FIELD_OWNER.get(name)
            if owner is None:
                raise TypeError(f"TrainConfig has no field {name!r}")
            (nested[owner] if owner else top)[name] = value
        for owner, changes in nested.items():
            if changes:
                top[owner] = dataclasses.replace(top.get(owner, getattr(self, owner)), **changes)
        return dataclasses.replace(self, **top)

    def reward_scales(self) -> dict:
        scales = {}
        if self.no_heuristic_reward:
            scales["heuristic_scale"] = 0.0
        if self.no_area_reward:
            scales["area_scale"] = 0.0
        if self.no_turn_penalty:
            scales["turn_penalty"] = 0.0
        return scales

    def validate(self) -> TrainConfig:
        agent = self.parsed_agent
        _require(agent.learned, f"--agent must be NAVIGATION+expo (a learned camera) or an end-to-end agent "
                                f"(ddppo+..., multion+...), got {self.agent!r}; rule-based cameras need no "
                                "training: score them with python -m jaxcam.evaluate")
        _require(self.family in FAMILIES, f"unknown --family {self.family!r}; use one of {', '.join(FAMILIES)}")
        _require(self.num_goals in (1, 2, 3), f"--num-goals must be 1, 2 or 3, got {self.num_goals}")
        _require(self.num_train_episodes >= 1, f"--num-train-episodes must be >= 1, got {self.num_train_episodes}")
        _require(self.num_seeds >= 1, f"--num-seeds must be >= 1, got {self.num_seeds}")
        _require(self.num_buckets >= 1, f"--num-buckets must be >= 1, got {self.num_buckets}")
        _require(self.num_seeds == 1 or self.devices in (None, 1),
                 f"--num-seeds {self.num_seeds} trains the seeds side by side on one device; leave --devices out")
        for name in ("log_every", "checkpoint_every"):
            _require(getattr(self, name) > 0, f"--{name.replace('_', '-')} must be > 0 frames")
        _require(self.eval_every >= 0, "--eval-every must be >= 0 (0: no periodic evaluation)")
        _require(self.eval_episodes >= 1, "--eval-episodes must be >= 1")
        _require(self.final_eval_episodes is None or self.final_eval_episodes >= 1,
                 f"--final-eval-episodes must be >= 1, got {self.final_eval_episodes}; --no-final-eval skips it")
        _require(len(self.final_eval_seeds) >= 1, "--final-eval-seeds needs at least one seed")
        _require(self.eval_batch_size >= 1, f"--eval-batch-size must be >= 1, got {self.eval_batch_size}")
        for family in self.final_eval_families:
            _require(family in FAMILIES, f"unknown family {family!r} in --final-eval-families")
        for owner, kind in NESTED_CONFIGS.items():
            _require(isinstance(getattr(self, owner), kind),
                     f"TrainConfig.{owner} must be a {kind.__name__}, got {getattr(self, owner)!r}")
        self.ppo.validate()
        self.network.validate()
        self.agents.validate()
        self.end_to_end.validate()
        return self

    @property
    def seeds(self) -> tuple[int, ...]:
        """The training seeds of the run."""
        return tuple(range(self.seed, self.seed + self.num_seeds))

    def for_seed(self, seed: int) -> TrainConfig:
        """The config of one seed of a several-seed run: a single-seed run in OUT/seed-<seed>/."""
        return dataclasses.replace(self, seed=seed, num_seeds=1, out=str(Path(self.out) / seed_directory_name(seed)))

    def final_episodes(self) -> int:
        """Episodes of each final test set: --final-eval-episodes, or scaled to the frames trained."""
        if self.final_eval_episodes is not None:
            return self.final_eval_episodes
        return default_final_eval_episodes(self.ppo.total_frames)

    def identity(self) -> dict:
        """The fields a resume must match, by their flat names (those of ``replace``)."""
        return {name: value for name, value in flat_fields(dataclasses.asdict(self)).items()
                if name not in SCHEDULE_FIELDS}


# The nested configs of a TrainConfig: field -> class. Their fields are options of the command line
# without a prefix (--num-envs, not --ppo.num-envs), so every field name is unique over all four.
NESTED_CONFIGS = {"ppo": PPOConfig, "network": ExpoConfig, "agents": AgentConfig, "end_to_end": EndToEndConfig}
_FIELD_OWNER = {field.name: "" for field in dataclasses.fields(TrainConfig) if field.name not in NESTED_CONFIGS}
for _owner, _kind in NESTED_CONFIGS.items():
    for _field in dataclasses.fields(_kind):
        assert _field.name not in _FIELD_OWNER, f"{_field.name} is a field of two of TrainConfig's configs"
        _FIELD_OWNER[_field.name] = _owner


def flat_fields(train: dict) -> dict:
    """A TrainConfig as a dict (``dataclasses.asdict``, or config.json's "train") with the nested
    configs' fields lifted to the top by their own names."""
    flat = {name: value for name, value in train.items() if name not in NESTED_CONFIGS}
    for owner in NESTED_CONFIGS:
        flat.update(train.get(owner) or {})
    return flat


# The ablation flags of a config.json written before TrainConfig nested its configs: they are
# ExpoConfig's switches now (the old file's "network" holds their value).
_OLD_INPUT_FLAGS = ("no_map_input", "no_heuristic_input", "no_navigation_action_input")


def saved_train_fields(saved: dict) -> dict:
    """The flat fields (``flat_fields``) of the TrainConfig that wrote a run's config.json
    (``saved``: the whole file), in either layout:

    - now: {"train": {..., "ppo": {...}, "network": {...}, "agents": {...}}, "network": {...}};
    - before the configs were nested (the committed runs in experiments/results/runs/): a flat
      "train" with the PPO fields, hidden_size, initial_stay_probability and the no_*_input flags,
      and the whole ExpoConfig in the top-level "network". Its network fields are taken from
      "network"; it has no AgentConfig, which such a run always took at its defaults, so the
      defaults of today's AgentConfig fill it.

    A run made before the end-to-end agents has no EndToEndConfig; it never used one, so its defaults fill it.
    """
    train = saved["train"]
    if any(owner in train for owner in NESTED_CONFIGS):
        flat = flat_fields(train)
    else:
        flat = {name: value for name, value in train.items() if name not in _OLD_INPUT_FLAGS}
        flat.update(saved.get("network") or {})
        flat.update(_defaults(AgentConfig(), flat))
    flat.update(_defaults(EndToEndConfig(), flat))
    return flat


def _defaults(config, present: dict) -> dict:
    """The fields of ``config`` (as JSON would store them) that ``present`` lacks."""
    return {name: value for name, value in json.loads(json.dumps(dataclasses.asdict(config))).items()
            if name not in present}


def seed_directory_name(seed: int) -> str:
    return f"seed-{seed}"


def default_final_eval_episodes(total_frames: int) -> int:
    """One test episode per 2,000 frames trained, 2 to 1,000: a paper-length run (2 M frames) is
    scored on the whole set, and a first try of a few thousand frames on the CPU gets its result in
    about a minute (2 episodes x 5 seeds x 2 families, mostly compilation) instead of the hours that
    1,000 episodes take there (about 0.4 s per transfer and 2 s per houseexpo episode on 2 cores)."""
    return min(FULL_TEST_SET, max(MIN_FINAL_EPISODES, total_frames // FRAMES_PER_FINAL_EPISODE))


# -------------------------------------------------------------------------- building
@dataclasses.dataclass
class Setup:
    config: TrainConfig
    env: object  # PlannerCameraEnv or EndToEndEnv, or a buckets.BucketedEnv of one
    env_params: object
    network: object  # ExpoNetwork or EndToEndNetwork (jaxcam.agents.learned.learned_network)
    trainer: object
    updates_per_chunk: int
    run_chunk: object  # (runner_state, count) -> (runner_state, metrics); see chunk_runner
    mesh: object = None  # jax.sharding.Mesh over the devices the envs are spread on


_SETUPS: dict[TrainConfig, Setup] = {}
# Fields that change neither the env, the network nor the compiled chunk (a cached setup serves them).
_UNCOMPILED_FIELDS = SCHEDULE_FIELDS - {"log_every", "devices"}


def build(config: TrainConfig) -> Setup:
    """The env, network, PPO trainer and compiled chunk of a config (cached per process, so a
    resume or a second run of the same config in one process does not rebuild or recompile)."""
    key = dataclasses.replace(config, **{name: getattr(TrainConfig, name) for name in _UNCOMPILED_FIELDS
                                         if hasattr(TrainConfig, name)})
    if key not in _SETUPS:
        _SETUPS[key] = _build(config)
    return _SETUPS[key]


def _build(config: TrainConfig) -> Setup:
    agent = config.parsed_agent
    mesh = distributed.make_mesh(1 if config.num_seeds > 1 else config.devices)
    distributed.check_divisible(config.ppo.num_envs, mesh, "--num-envs")
    ppo = config.ppo
    wrapped, params = buckets.make_bucketed(*training_env(config), config.num_buckets, ppo.num_envs,
                                            mesh.devices.size)
    network = learned_network(agent.navigation, agent.camera, config.network, config.end_to_end, config.num_goals)
    trainer = make_trainer(ppo, wrapped, params, network, info_keys=INFO_KEYS)
    updates_per_chunk = max(1, min(ppo.num_updates, config.log_every // ppo.batch_size))
    if mesh.devices.size > 1:
        params = distributed.replicate(params, mesh)
    setup = Setup(config, wrapped, params, network, trainer, updates_per_chunk, None, mesh)
    setup.run_chunk = chunk_runner(setup)
    return setup


def training_env(config: TrainConfig):
    """(env, params) that PPO trains on: the planner wrapper with the camera reward for a planner agent,
    the end-to-end wrapper with its variant's reward (jaxcam.agents.end_to_end.VARIANTS) otherwise."""
    agent = config.parsed_agent
    common = dict(family=config.family, split=config.split, num_scenes=config.num_scenes,
                  num_goals=config.num_goals, num_episodes=config.num_train_episodes, seed=config.seed,
                  progress=config.progress, **config.reward_scales())
    if agent.end_to_end:
        env, params = make(config=env_config(agent.navigation, agent.camera, config.end_to_end, config.num_goals),
                           **common)
        return EndToEndEnv(env, agent.camera), params
    env, params = make(mapper=MAPPER_OF[agent.navigation], auto_reset=True, reward="camera", **common)
    return PlannerCameraEnv(env, agent.navigation, config.agents), params


def policy_template(config: TrainConfig):
    """The untrained policy of ``config``'s agent (its weights traced: evaluations take trained ones)."""
    agent = config.parsed_agent
    return policy_of(learned_network(agent.navigation, agent.camera, config.network, config.end_to_end,
                                     config.num_goals))


def chunk_runner(setup: Setup):
    """``(runner_state, count) -> (runner_state, metrics[count])``: ``count <= K`` PPO updates.

    On a GPU one jitted ``lax.scan`` of K (``updates_per_chunk``) updates serves every chunk,
    the shorter last one included: updates past ``count`` are skipped by a real branch (the
    predicate is not batched). On the CPU the updates are jitted one by one instead: XLA's CPU
    backend runs the network's convolution gradients 5-25x slower inside a loop or a branch
    than at the top level of a program (measured, docs/design/ppo.md), the same reason PPO unrolls its
    epochs there.
    """
    trainer, size = setup.trainer, setup.updates_per_chunk
    pure_update = trainer.pure_update if setup.config.num_seeds == 1 else trainer.pure_update_seeds
    if trainer.unroll_epochs:
        update = jax.jit(pure_update)

        def run_one_by_one(runner_state, count):
            rows = []
            for _ in range(count):
                runner_state, metrics = update(runner_state, setup.env_params)
                rows.append(metrics)
            return runner_state, jax.tree_util.tree_map(lambda *values: jnp.stack(values), *rows)

        return run_one_by_one

    def run(runner_state, env_params, count):
        def update(state):
            return pure_update(state, env_params)

        metrics_shape = jax.eval_shape(update, runner_state)[1]

        def body(state, index):
            return jax.lax.cond(index < count, update,
                                lambda s: (s, jax.tree_util.tree_map(lambda m: jnp.zeros(m.shape, m.dtype),
                                                                     metrics_shape)), state)

        return jax.lax.scan(body, runner_state, jnp.arange(size))

    # No buffer donation: a Ctrl-C lands while a chunk runs, and the state it started from must
    # still be readable then to be saved (the runner state is small next to the GPU's memory).
    compiled = jax.jit(run)
    return lambda runner_state, count: compiled(runner_state, setup.env_params, jnp.int32(count))


# -------------------------------------------------------------------------- run directory
METRICS_FILE = "metrics.jsonl"
PREVIOUS_PREFIX = "previous-"  # where an overwritten run's files go: DIR/previous-<UTC time>/
# What ``train`` does with a run directory, decided from its files before the slow setup.
FRESH, RESUME, FINISHED = "fresh", "resume", "finished"


def _is_run_file(name: str) -> bool:
    """Whether ``name`` (an entry of a run directory) was written by a training run."""
    return (name in (checkpoint.CONFIG, METRICS_FILE, checkpoint.CHECKPOINT, checkpoint.CHECKPOINT_INFO,
                     checkpoint.POLICY, "learning_curves.png", "tensorboard")
            or name.endswith(".partial") or (name.startswith("final_") and name.endswith((".md", ".json")))
            or name.startswith(seed_directory_name("")))


def _parse_records(text: str) -> list[dict | str]:
    """The lines of metrics.jsonl as dicts; a last line a kill cut short is dropped, and a damaged
    line elsewhere is kept as its text (it is not ours to delete)."""
    lines = [line for line in text.split("\n") if line]
    records: list[dict | str] = []
    for number, line in enumerate(lines):
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            if number < len(lines) - 1:
                records.append(line)
    return records


class RunDirectory:
    """A training run's files (see the module docstring) and the rules that keep them.

    A directory that holds a run is never overwritten unless the config says start over, and then
    the run's files are moved aside first; every metrics record is on disk (fsynced) before a
    checkpoint that includes its update; what a rerun will do is decided from the files alone,
    before the minute of setup, so a mismatch or a damaged file is reported at once.
    """

    def __init__(self, path):
        self.path = Path(path)

    @property
    def has_checkpoint(self) -> bool:
        return (self.path / checkpoint.CHECKPOINT).exists()

    def run_files(self) -> list[str]:
        if not self.path.is_dir():
            return []
        return sorted(entry.name for entry in self.path.iterdir() if _is_run_file(entry.name))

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
        ignorable = {checkpoint.CONFIG, METRICS_FILE, "tensorboard"}
        if checkpoint.CONFIG in files and all(name in ignorable or name.endswith(".partial") for name in files):
            self.check_config(config)
            if self._stopped_before_first_checkpoint(config):
                return RESUME
        raise ValueError(f"{self.path} holds a training run ({', '.join(files)}) but no {checkpoint.CHECKPOINT} to "
                         f"resume from; pass --overwrite to move its files into {self.path / PREVIOUS_PREFIX}<time>/ "
                         "and start over, or choose another --out")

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
        logged = [record.get("update", 0) for record in self.records() if isinstance(record, dict)]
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

    def write_config(self, config: TrainConfig) -> None:
        self.path.mkdir(parents=True, exist_ok=True)
        checkpoint.write_json(self.path / checkpoint.CONFIG, {
            "train": json.loads(json.dumps(dataclasses.asdict(config))),
            "network": json.loads(json.dumps(dataclasses.asdict(config.network))),
        })

    def save(self, runner_state, frames: int) -> None:
        checkpoint.save_tree(self.path / checkpoint.CHECKPOINT, runner_state)
        self.save_policy(runner_state.params, frames, update_index(runner_state))

    def save_policy(self, params, frames: int, update: int) -> None:
        # checkpoint.json last: when it names an update, the checkpoint and the policy hold it.
        checkpoint.save_tree(self.path / checkpoint.POLICY, params)
        checkpoint.write_json(self.path / checkpoint.CHECKPOINT_INFO, {"frames": frames, "update_index": update})

    def load(self, template):
        return checkpoint.load_tree(self.path / checkpoint.CHECKPOINT, template)

    def load_policy(self, config: TrainConfig):
        agent = config.parsed_agent
        network = learned_network(agent.navigation, agent.camera, config.network, config.end_to_end, config.num_goals)
        return checkpoint.load_tree(self.path / checkpoint.POLICY, weights_template(network))

    def log(self, records) -> None:
        """Append ``records`` (dicts) to metrics.jsonl and wait until they are on disk."""
        with open(self.path / METRICS_FILE, "a") as handle:
            handle.write("".join(json.dumps(record) + "\n" for record in records))
            handle.flush()
            os.fsync(handle.fileno())

    def records(self) -> list[dict | str]:
        path = self.path / METRICS_FILE
        return _parse_records(path.read_text()) if path.exists() else []

    def truncate_log(self, update_index: int) -> None:
        """Drop records past the checkpoint (a resume redoes those updates exactly), and a last
        line a kill cut short."""
        path = self.path / METRICS_FILE
        if not path.exists():
            return
        kept = [record for record in self.records()
                if isinstance(record, str) or record.get("update", 0) <= update_index]
        text = "".join((record if isinstance(record, str) else json.dumps(record)) + "\n" for record in kept)
        checkpoint.write_text(path, text)

    def frames_per_second(self) -> float | None:
        """The training speed of the last logged update (None before one)."""
        speeds = [record["frames_per_second"] for record in self.records()
                  if isinstance(record, dict) and "frames_per_second" in record]
        return speeds[-1] if speeds else None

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


class TensorBoard:
    """Scalars to TensorBoard when a writer library is installed; otherwise nothing."""

    def __init__(self, path: Path):
        self.writer = None
        try:
            from tensorboardX import SummaryWriter
        except ImportError:
            try:
                import importlib.util

                if importlib.util.find_spec("tensorboard") is None:
                    return
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:
                return
        self.writer = SummaryWriter(str(path / "tensorboard"))

    def add(self, record: dict, frames: int, prefix: str = "train") -> None:
        if self.writer is None:
            return
        for name, value in record.items():
            if isinstance(value, int | float) and name not in ("frames", "update"):
                self.writer.add_scalar(f"{prefix}/{name}", value, frames)

    def close(self):
        if self.writer is not None:
            self.writer.close()


# -------------------------------------------------------------------------- training
class TrainingFailed(RuntimeError):
    pass


def update_index(runner_state) -> int:
    """Updates done (every seed of a several-seed state has done the same number)."""
    return int(np.asarray(runner_state.update_index).reshape(-1)[0])


def seed_slice(tree, index: int):
    """Seed ``index`` of a several-seed pytree (leading seed axis)."""
    return jax.tree_util.tree_map(lambda leaf: leaf[index], tree)


class SeedDirectories:
    """The per-seed run directories of a several-seed run (OUT/seed-<s>/; none for one seed): each
    gets the seed's metrics records, policy and checkpoint info at the moments OUT gets the mean
    records and the checkpoint of all seeds, so each is a single-seed run directory that
    ``python -m jaxcam.evaluate --checkpoint`` and the tables read."""

    def __init__(self, config: TrainConfig):
        self.configs = [config.for_seed(seed) for seed in config.seeds] if config.num_seeds > 1 else []
        self.directories = [RunDirectory(seed_config.out) for seed_config in self.configs]

    def write_config(self) -> None:
        for directory, seed_config in zip(self.directories, self.configs, strict=True):
            directory.write_config(seed_config)

    def log(self, records_per_seed) -> None:
        for directory, records in zip(self.directories, records_per_seed, strict=True):
            directory.log(records)

    def save(self, runner_state, frames: int) -> None:
        for index, directory in enumerate(self.directories):
            directory.save_policy(seed_slice(runner_state.params, index), frames, update_index(runner_state))

    def truncate_log(self, update: int) -> None:
        for directory in self.directories:
            directory.truncate_log(update)


def initial_runner_state(setup: Setup, config: TrainConfig, shape_only: bool = False):
    """The runner state before the first update: one seed's, or all seeds' stacked (vmapped init)."""
    trainer = setup.trainer
    if config.num_seeds == 1:
        key = jax.random.PRNGKey(config.seed)
        return jax.eval_shape(trainer.init, key) if shape_only else trainer.init(key)
    keys = jnp.stack([jax.random.PRNGKey(seed) for seed in config.seeds])
    if shape_only:
        return jax.eval_shape(trainer.pure_init_seeds, keys, setup.env_params)
    return jax.jit(trainer.pure_init_seeds)(keys, setup.env_params)


def _chunk_records(metrics, config: TrainConfig, first_update: int, count: int, batch_size: int, seconds: float):
    """(records of OUT: one seed's, or the mean over seeds; records of each seed, [] for one seed)."""
    host = jax.tree_util.tree_map(np.asarray, metrics)
    if config.num_seeds == 1:
        return _records(host, first_update, count, batch_size, seconds), []
    mean = {name: value.mean(axis=1) for name, value in host.items()}
    per_seed = [_records({name: value[:, index] for name, value in host.items()}, first_update, count, batch_size,
                         seconds) for index in range(config.num_seeds)]
    return _records(mean, first_update, count, batch_size, seconds), per_seed


def _records(metrics, first_update: int, count: int, batch_size: int, seconds: float) -> list[dict]:
    host = jax.tree_util.tree_map(np.asarray, metrics)
    records = []
    for row in range(count):
        record = {name: float(value[row]) for name, value in host.items()}
        record["update"] = first_update + row + 1
        record["frames"] = record["update"] * batch_size
        record["frames_per_second"] = count * batch_size / seconds
        records.append(record)
    return records


def _first_bad_update(records) -> dict | None:
    for record in records:
        if not all(math.isfinite(record[name]) for name in ("total_loss", "value_loss", "policy_loss")):
            return record
    return None


@contextlib.contextmanager
def _interrupts_held():
    """Hold a Ctrl-C until the block is done, then raise it: the block writes the metrics and the
    checkpoint that must agree. Only in the main thread with Python's own SIGINT handler (a process
    started with SIGINT ignored keeps ignoring it)."""
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield
        return
    received = []
    previous = signal.signal(signal.SIGINT, lambda *_: received.append(True))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if received:
        raise KeyboardInterrupt


def train(config: TrainConfig, interrupt_after_chunks: int | None = None) -> dict:
    """Run, resume or finish training; returns a summary dict (``status``: "trained", "evaluated"
    when only the final evaluation was left, "complete" when nothing was). ``interrupt_after_chunks``
    is for tests: it raises KeyboardInterrupt after that many chunks, as a Ctrl-C would."""
    config.validate()
    run_dir = RunDirectory(config.out)
    start = time.perf_counter()
    plan = run_dir.prepare(config)  # before the slow setup: a mismatch or a damaged file is named at once
    if plan == FINISHED:
        return _finish(config, run_dir, start)
    setup = build(config)
    ppo = setup.trainer.config
    seed_dirs = SeedDirectories(config)
    if plan == RESUME and run_dir.has_checkpoint:
        runner_state = run_dir.load(initial_runner_state(setup, config, shape_only=True))
    else:
        runner_state = initial_runner_state(setup, config)
    if plan == RESUME:
        run_dir.truncate_log(update_index(runner_state))
        seed_dirs.truncate_log(update_index(runner_state))
        fresh = "" if run_dir.has_checkpoint else ": it stopped before its first checkpoint, its updates are redone"
        print(f"resuming {config.out} at update {update_index(runner_state)} "
              f"({update_index(runner_state) * ppo.batch_size:,} frames){fresh}", file=sys.stderr)
    else:
        run_dir.write_config(config)
        seed_dirs.write_config()
    if setup.mesh.devices.size > 1:
        runner_state = distributed.shard_runner_state(runner_state, setup.mesh)
    run = setup.run_chunk
    tensorboard = TensorBoard(run_dir.path)
    evaluator = _periodic_evaluator(config, setup) if config.eval_every else None
    done_updates = update_index(runner_state)
    last_checkpoint = done_updates
    next_eval = (done_updates * ppo.batch_size // config.eval_every + 1) * config.eval_every if evaluator else None
    compile_seconds = None
    bar = episodes.progress_bar(ppo.num_updates * ppo.batch_size, config.progress, "training", unit="frame",
                                initial=done_updates * ppo.batch_size, unit_scale=True)
    chunks = 0
    last_record: dict = {}
    try:
        # ``runner_state`` only ever holds a state whose every update (and due evaluation) is in
        # metrics.jsonl: a chunk's result stays in ``next_state`` until its records are on disk.
        while done_updates < ppo.num_updates:
            count = min(setup.updates_per_chunk, ppo.num_updates - done_updates)
            chunk_start = time.perf_counter()
            next_state, metrics = run(runner_state, count)
            jax.block_until_ready(next_state.update_index)
            seconds = time.perf_counter() - chunk_start
            if compile_seconds is None:
                compile_seconds = seconds  # the first chunk includes compilation
            records, seed_records = _chunk_records(metrics, config, done_updates, count, ppo.batch_size, seconds)
            bad = _first_bad_update(records)
            if bad is not None:
                raise TrainingFailed(f"the loss became NaN at update {bad['update']} (frame {bad['frames']:,}); "
                                     f"training stopped, the last good checkpoint (update {last_checkpoint}) is "
                                     f"kept in {config.out}; try a lower --learning-rate or --max-grad-norm")
            frames = (done_updates + count) * ppo.batch_size
            evaluation, seed_evaluations = None, [[] for _ in seed_records]
            if evaluator is not None and frames >= next_eval:
                stamp = {"update": done_updates + count, "frames": frames}
                if config.num_seeds == 1:
                    evaluation = {**stamp, "eval": _scores(evaluator(next_state.params))}
                else:
                    scores = [_scores(evaluator(seed_slice(next_state.params, index)))
                              for index in range(config.num_seeds)]
                    seed_evaluations = [[{**stamp, "eval": seed_scores}] for seed_scores in scores]
                    evaluation = {**stamp, "eval": {name: float(np.mean([row[name] for row in scores]))
                                                    for name in scores[0]}}
            with _interrupts_held():
                run_dir.log(records + ([evaluation] if evaluation else []))
                seed_dirs.log([rows + extra for rows, extra in zip(seed_records, seed_evaluations, strict=True)])
                runner_state, done_updates = next_state, done_updates + count
                if (done_updates - last_checkpoint) * ppo.batch_size >= config.checkpoint_every:
                    run_dir.save(runner_state, frames)
                    seed_dirs.save(runner_state, frames)
                    last_checkpoint = done_updates
            if evaluation is not None:
                next_eval += config.eval_every
                tensorboard.add(evaluation["eval"], frames, prefix="val")
            for record in records:
                tensorboard.add(record, record["frames"])
            last_record = records[-1]
            bar.update(count * ppo.batch_size)
            bar.set_postfix(fps=f"{last_record['frames_per_second']:,.0f}", ret=f"{last_record['episode_return']:.2f}",
                            success=f"{last_record['success']:.2f}", spl=f"{last_record['spl']:.2f}")
            chunks += 1
            if interrupt_after_chunks is not None and chunks >= interrupt_after_chunks:
                raise KeyboardInterrupt
        with _interrupts_held():
            run_dir.save(runner_state, done_updates * ppo.batch_size)
            seed_dirs.save(runner_state, done_updates * ppo.batch_size)
    except KeyboardInterrupt:
        bar.close()
        tensorboard.close()
        # A chunk cut short is redone on resume; its records were not written.
        with _interrupts_held():
            run_dir.save(runner_state, done_updates * ppo.batch_size)
            seed_dirs.save(runner_state, done_updates * ppo.batch_size)
        print(f"interrupted at update {done_updates}: metrics and checkpoint saved in {config.out}; rerun the "
              "same command to resume", file=sys.stderr)
        raise
    bar.close()
    tensorboard.close()
    summary = {"status": "trained", "frames": done_updates * ppo.batch_size, "updates": done_updates,
               "seconds": time.perf_counter() - start, "compile_seconds": compile_seconds, "last": last_record}
    _learning_curves(run_dir.path, seed_dirs)
    if config.final_eval:
        speed = last_record.get("frames_per_second")
        if config.num_seeds == 1:
            summary["final"] = final_evaluation(config, runner_state.params, setup.mesh, frames_per_second=speed)
        else:
            for index, seed_config in enumerate(seed_dirs.configs):
                final_evaluation(seed_config, seed_slice(runner_state.params, index), setup.mesh,
                                 frames_per_second=speed)
            summary["final"] = write_seed_summary(config)
    return summary


def _finish(config: TrainConfig, run_dir: RunDirectory, start: float) -> dict:
    """A run whose training is done: the final evaluation of the families it lacks, nothing more
    (no env, no trainer, no compilation)."""
    if config.num_seeds > 1:
        summaries = [_finish(seed_config, RunDirectory(seed_config.out), start)
                     for seed_config in SeedDirectories(config).configs]
        summary = {"status": "evaluated" if any(s["status"] == "evaluated" for s in summaries) else "complete",
                   "frames": summaries[0]["frames"], "updates": summaries[0]["updates"]}
        if config.final_eval and summary["status"] == "evaluated":
            summary["final"] = write_seed_summary(config)
        summary["seconds"] = time.perf_counter() - start
        return summary
    info = run_dir.checkpoint_info()
    summary = {"status": "complete", "frames": info["frames"], "updates": info["update_index"]}
    families = run_dir.final_families_to_run(config) if config.final_eval else ()
    if families:
        summary["status"] = "evaluated"
        summary["final"] = final_evaluation(config, run_dir.load_policy(config), distributed.make_mesh(config.devices),
                                            families=families, frames_per_second=run_dir.frames_per_second())
    summary["seconds"] = time.perf_counter() - start
    return summary


def _scores(summary: dict) -> dict:
    return {name: summary[name] for name in (*evaluate.METRICS, "camera_return")}


def _periodic_evaluator(config: TrainConfig, setup: Setup):
    """Val-set evaluation with the current weights, compiled once for the whole run."""
    agent = config.parsed_agent
    episode_set = evaluate.episode_set_for("houseexpo", "val", config.num_goals)
    episode_set = episodes.subset(episode_set, min(config.eval_episodes, episode_set.num_episodes))
    evaluator = evaluate.Evaluator(agent, "houseexpo", "val", episode_set, batch_size=config.eval_batch_size,
                                   agent_config=config.agents, camera=policy_of(setup.network),
                                   progress=False, mesh=setup.mesh, network_config=config.end_to_end,
                                   num_buckets=config.num_buckets)
    return lambda params: evaluator((0,), camera_params=params)


def _count(number: int, noun: str) -> str:
    plural = noun[:-1] + "ies" if noun.endswith("y") else noun + "s"
    return f"{number} {noun if number == 1 else plural}"


def describe_final_evaluation(episode_counts: dict, seeds, frames_per_second: float | None) -> str:
    """One line saying what the final evaluation will run (``episode_counts``: family -> episodes)
    and about how long it takes."""
    steps = WorldConfig().step_budget
    episodes_run = sum(episode_counts.values()) * len(seeds)
    counts = sorted(set(episode_counts.values()))
    if len(counts) == 1:
        size, families = f"{counts[0]:,} episodes", ", ".join(episode_counts)
    else:  # a family whose test set is smaller than --final-eval-episodes
        size = f"up to {counts[-1]:,} episodes"
        families = ", ".join(f"{family} ({count:,})" for family, count in episode_counts.items())
    line = (f"final evaluation: {size} x {_count(len(seeds), 'seed')} x {_count(len(episode_counts), 'family')} "
            f"(test sets of {families}): {episodes_run:,} episodes of up to {steps} steps")
    if frames_per_second:
        minutes = episodes_run * steps / frames_per_second / 60.0
        line += f", about {minutes:,.1f} min at the training's {frames_per_second:,.0f} frames/s, plus compilation"
    return line + "; --final-eval-episodes, --final-eval-seeds, --final-eval-families or --no-final-eval change it"


def final_evaluation(config: TrainConfig, params, mesh=None, families=None, frames_per_second=None) -> dict:
    """The trained camera on the test set of every family of ``families`` (default:
    ``final_eval_families``); tables in the run dir. Says its size and time before it starts."""
    agent = config.parsed_agent
    camera = policy_template(config)
    families = config.final_eval_families if families is None else families
    sets = {}
    for family in families:
        episode_set = evaluate.episode_set_for(family, "test", config.num_goals)
        sets[family] = episodes.subset(episode_set, min(config.final_episodes(), episode_set.num_episodes))
    print(describe_final_evaluation({family: s.num_episodes for family, s in sets.items()}, config.final_eval_seeds,
                                    frames_per_second), file=sys.stderr)
    results = {}
    for family, episode_set in sets.items():
        try:
            results[family] = _final_family(config, agent, camera, params, mesh, family, episode_set)
        except KeyboardInterrupt:
            print(f"interrupted during the final evaluation on {family}: the trained run is saved in {config.out}; "
                  "rerun the same command to finish the evaluation", file=sys.stderr)
            raise
    return results


def _final_family(config: TrainConfig, agent, camera, params, mesh, family: str, episode_set) -> dict:
    """One family's final table: OUT/final_<family>.md and .json."""
    summary = _final_evaluator(config, agent, camera, mesh, family, episode_set)(tuple(config.final_eval_seeds),
                                                                                camera_params=params)
    summary["checkpoint"] = config.out
    command = (f"python -m jaxcam.evaluate --agents {agent.name} --checkpoint {config.out} --family {family} "
               f"--num-goals {config.num_goals} --seeds {' '.join(map(str, config.final_eval_seeds))} "
               f"--num-episodes {episode_set.num_episodes}")
    evaluate.write_results([summary], Path(config.out) / f"final_{family}", command)
    print(f"{family} test: " + evaluate.one_line(summary), file=sys.stderr)
    return _scores(summary)


_FINAL_EVALUATORS: dict = {}


def _final_evaluator(config: TrainConfig, agent, camera, mesh, family: str, episode_set) -> evaluate.Evaluator:
    """The compiled evaluation of one family's test set, built once per process: the seeds of a
    several-seed run are scored one after another by the same program (the weights are traced)."""
    key = (agent.name, family, episode_set.fingerprint(), config.eval_batch_size, config.network, config.end_to_end,
           config.progress, None if mesh is None else mesh.devices.size, config.num_buckets)
    if key not in _FINAL_EVALUATORS:
        _FINAL_EVALUATORS[key] = evaluate.Evaluator(agent, family, "test", episode_set,
                                                    batch_size=config.eval_batch_size,
                                                    agent_config=config.agents, camera=camera,
                                                    progress=config.progress, mesh=mesh,
                                                    network_config=config.end_to_end,
                                                    num_buckets=config.num_buckets)
    return _FINAL_EVALUATORS[key]


def _learning_curves(path: Path, seed_dirs: SeedDirectories) -> None:
    try:
        from jaxcam.viz import learning_curves_figure
    except ImportError:  # matplotlib is an optional extra
        return
    if not seed_dirs.directories:
        learning_curves_figure([path], path / "learning_curves.png")
        return
    for directory in seed_dirs.directories:
        learning_curves_figure([directory.path], directory.path / "learning_curves.png")
    labels = [f"seed {seed_config.seed}" for seed_config in seed_dirs.configs]
    learning_curves_figure([directory.path for directory in seed_dirs.directories], path / "learning_curves.png",
                           labels=labels)


def write_seed_summary(config: TrainConfig) -> dict:
    """OUT/final_<family>.md and .json for a several-seed run: each metric's mean and standard deviation
    over the training seeds (of each seed's mean over its evaluation seeds), read from the seeds' own
    final tables. Returns {family: {metric: mean, metric_std: std}}."""
    results = {}
    seed_configs = SeedDirectories(config).configs
    for family in config.final_eval_families:
        rows = []
        for seed_config in seed_configs:
            path = Path(seed_config.out) / f"final_{family}.json"
            if path.exists():
                rows.append(json.loads(path.read_text())["results"][0])
        if len(rows) < len(seed_configs):
            continue  # a seed's evaluation is missing: rerunning the command evaluates it
        summary = dict(rows[0], agent=f"{rows[0]['agent'].split(' (')[0]} ({len(rows)} training seeds)",
                       checkpoint=config.out, training_seeds=list(config.seeds))
        for name in (*evaluate.METRICS, "camera_return"):
            values = np.array([row[name] for row in rows], np.float64)
            summary[name], summary[f"{name}_std"] = float(values.mean()), float(values.std())
            summary[f"{name}_per_training_seed"] = values.tolist()
        summary["curves"] = {name: np.mean([row["curves"][name] for row in rows], axis=0).tolist()
                             for name in rows[0]["curves"]}
        # Rerunning the finished run (its options are in OUT/config.json) rewrites this table from the
        # seeds' own final tables.
        command = f"python -m jaxcam.train --out {config.out} --num-seeds {config.num_seeds}"
        evaluate.write_results([summary], Path(config.out) / f"final_{family}", command)
        (Path(config.out) / f"final_{family}.md").write_text(
            (Path(config.out) / f"final_{family}.md").read_text()
            + f"\nMean ± standard deviation over {len(rows)} training seeds {list(config.seeds)}, each the mean over "
              f"{len(rows[0]['seeds'])} evaluation seeds {rows[0]['seeds']}.\n")
        print(f"{family} test, {len(rows)} training seeds: " + evaluate.one_line(summary), file=sys.stderr)
        results[family] = _scores(summary)
    return results


# -------------------------------------------------------------------------- CLI
def parse_arguments(argv=None) -> TrainConfig:
    return tyro.cli(TrainConfig, args=argv, prog="python -m jaxcam.train",
                    description=__doc__.split("\n\n")[0].replace("``", ""))


def main(argv=None) -> int:
    config = parse_arguments(argv)  # tyro prints the usage line and exits 2 on unknown options
    try:
        config.validate()
        summary = train(config)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_USER_ERROR
    except TrainingFailed as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    print(summary_line(summary, config.out))
    return 0


def summary_line(summary: dict, out: str) -> str:
    if summary["status"] != "trained":
        done = "; final evaluation written" if summary["status"] == "evaluated" else ""
        return f"run complete: {summary['frames']:,} frames{done}, see {out}"
    last = summary["last"]
    if summary["compile_seconds"] is None:  # the checkpoint was already the last update
        return f"run complete: {summary['frames']:,} frames ({summary['seconds']:.0f} s), see {out}"
    return (f"trained {summary['frames']:,} frames in {summary['seconds']:.0f} s (first chunk with compilation "
            f"{summary['compile_seconds']:.0f} s); last update: return {last.get('episode_return', 0):.2f}, "
            f"success {last.get('success', 0):.2f}; run directory {out}")


if __name__ == "__main__":
    sys.exit(main())
