"""The training config (``TrainConfig``), its command-line shape, and the reading of old config files.

``TrainConfig`` nests the configs of the scenario (``jaxcam.scenario.ScenarioConfig``, shared with
``python -m jaxcam.evaluate``), PPO, the camera network, the planner agents and the end-to-end
networks; their fields are options of ``python -m jaxcam.train`` without a prefix (``--num-envs``, not
``--ppo.num-envs``), so every field name is unique over all of them and ``TrainConfig.replace`` takes
them flat. ``identity`` is what a resume must match (``SCHEDULE_FIELDS`` may change between a run and
its resume); ``saved_train_fields`` reads a run's ``config.json`` in either layout it was ever written
in (flat before the configs were nested, nested since), so old run directories still resume.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Annotated

import tyro

from jaxcam import evaluate
from jaxcam.agents import Agent
from jaxcam.agents.end_to_end import EndToEndConfig
from jaxcam.agents.networks import ExpoConfig
from jaxcam.config import AgentConfig, _require, require_seeds
from jaxcam.ppo import PPOConfig
from jaxcam.scenario import ScenarioConfig
from jaxcam.scenes.families import check_family

TRAINING_SCENARIO = ScenarioConfig(split="train")  # the scenario's defaults, on the family's training split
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
    scenario: Annotated[ScenarioConfig, tyro.conf.OmitArgPrefixes] = dataclasses.field(
        default_factory=lambda: TRAINING_SCENARIO)
    """Where the agent trains (jaxcam.scenario.ScenarioConfig, shared with python -m jaxcam.evaluate; its options
    are flat: --family, --split, --num-goals, --found-rule, --embodiment, the noise). The periodic and final
    evaluations play the same goal count, goal rule, body and noise on their own families and splits."""
    num_scenes: int | None = None
    """Use only the first K scenes of the split (default: all)."""
    num_train_episodes: int = 512
    """Training episodes sampled on the split from --seed (an episode bank; resets draw from it)."""
    training_step_budget: int = 2500
    """Steps of a training episode before it is truncated (ref multinav_mp3d.yaml MAX_EPISODE_STEPS; only the
    reference's evaluation command sets 500). Evaluations, periodic and final, keep WorldConfig.step_budget (500)."""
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

    # The scenario's fields, read as they were before the config nested them.
    family = property(lambda self: self.scenario.family)
    split = property(lambda self: self.scenario.split)
    num_goals = property(lambda self: self.scenario.num_goals)
    found_rule = property(lambda self: self.scenario.found_rule)

    def evaluation_scenario(self, family: str, split: str) -> ScenarioConfig:
        """The scenario of an evaluation of this run on ``family``'s ``split``: the training's goal count, goal
        rule (decided: ``episode_found_rule``), body and noise."""
        return self.scenario.for_agent(self.parsed_agent).replace(family=family, split=split)

    @classmethod
    def flat(cls, **values) -> TrainConfig:
        """The default config with ``values`` changed, by flat field names (``num_envs``,
        ``hidden_size``, ``replan_interval``, ``family``, ``use_map`` for --no-map-input: a field of a nested
        config, or of the config itself); see ``replace``."""
        return cls().replace(**values)

    def replace(self, **values) -> TrainConfig:
        """This config with ``values`` changed, each named by its field's own name: a field of the
        config itself, or of one of its nested configs (``NESTED_CONFIGS``; the names are unique)."""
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
        _require(isinstance(self.scenario, ScenarioConfig),
                 f"TrainConfig.scenario must be a ScenarioConfig, got {self.scenario!r}")
        self.scenario.validate()
        _require(self.num_train_episodes >= 1, f"--num-train-episodes must be >= 1, got {self.num_train_episodes}")
        _require(self.training_step_budget >= 1,
                 f"--training-step-budget must be >= 1 steps, got {self.training_step_budget}")
        _require(self.num_seeds >= 1, f"--num-seeds must be >= 1, got {self.num_seeds}")
        require_seeds((self.seed, self.seed + self.num_seeds - 1), "--seed (and --seed + --num-seeds - 1)")
        require_seeds(self.final_eval_seeds, "--final-eval-seeds")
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
            check_family(family, "test", family_option="family in --final-eval-families")
        for owner, kind in NESTED_CONFIGS.items():
            _require(isinstance(getattr(self, owner), kind),
                     f"TrainConfig.{owner} must be a {kind.__name__}, got {getattr(self, owner)!r}")
        self.ppo.validate()
        self.network.validate()
        self.agents.validate()
        self.end_to_end.validate()
        return self

    @property
    def episode_found_rule(self) -> str:
        """The FOUND rule the run's episodes use: --found-rule, or the agent's default (``Agent.found_rule``)."""
        return self.found_rule or self.parsed_agent.found_rule

    @property
    def seeds(self) -> tuple[int, ...]:
        """The training seeds of the run."""
        return tuple(range(self.seed, self.seed + self.num_seeds))

    def for_seed(self, seed: int) -> TrainConfig:
        """The config of one seed of a several-seed run: a single-seed run in OUT/seed-<seed>/."""
        return dataclasses.replace(self, seed=seed, num_seeds=1, out=str(Path(self.out) / seed_directory_name(seed)))

    def seed_configs(self) -> list[TrainConfig]:
        """The single-seed config of each training seed, whose ``out`` holds that seed's own files: the
        run itself for one seed (its files lie in OUT, as they always did), OUT/seed-<s>/ for several."""
        return [self] if self.num_seeds == 1 else [self.for_seed(seed) for seed in self.seeds]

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
# without a prefix (--num-envs, not --ppo.num-envs), so every field name is unique over all of them.
NESTED_CONFIGS = {"scenario": ScenarioConfig, "ppo": PPOConfig, "network": ExpoConfig, "agents": AgentConfig,
                  "end_to_end": EndToEndConfig}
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

    - now: {"train": {..., "scenario": {...}, "ppo": {...}, "network": {...}, "agents": {...}}, "network": {...}}
      (before the scenario was nested, its family, split, num_goals and found_rule lay at the top of "train",
      which ``flat_fields`` reads alike);
    - before the configs were nested (the committed runs in experiments/results/runs/): a flat
      "train" with the PPO fields, hidden_size, initial_stay_probability and the no_*_input flags,
      and the whole ExpoConfig in the top-level "network". Its network fields are taken from
      "network"; it has no AgentConfig, which such a run always took at its defaults of then, so
      ``LEGACY_VALUES`` (the exact planner at stride 1) and today's other AgentConfig defaults fill it.

    A run made before the end-to-end agents has no EndToEndConfig; it never used one, so its defaults fill it.
    A run made before a field of ``LEGACY_VALUES`` existed trained with that field's value there.
    """
    train = saved["train"]
    if any(owner in train for owner in NESTED_CONFIGS):
        flat = flat_fields(train)
    else:
        flat = {name: value for name, value in train.items() if name not in _OLD_INPUT_FLAGS}
        flat.update(saved.get("network") or {})
        flat.update({name: value for name, value in LEGACY_VALUES.items() if name not in flat})  # before today's
        flat.update(_defaults(AgentConfig(), flat))
    flat.update(_defaults(EndToEndConfig(), flat))
    flat.update({name: value for name, value in LEGACY_VALUES.items() if name not in flat})
    return flat


# What a run trained with before these fields existed (it never had the choice): 500-step training
# episodes, the oracle's FOUND, a constant clip range, GAE bootstrapped on truncation, the grid body without
# noise, the exact planner (AgentConfig.planner) and, for the flat layout that stored no AgentConfig, its planning
# stride of then (1).
LEGACY_VALUES = {"training_step_budget": 500, "found_rule": "oracle", "clip_decay": False,
                 "bootstrap_truncated": True, "embodiment": "grid", "forward_noise": 0.0, "turn_noise_degrees": 0.0,
                 "depth_noise": 0.0, "pose_noise": 0.0, "planner": "exact", "planning_stride": 1}


# Fields whose option is not their name (jaxcam.agents.networks.ExpoConfig's input switches).
_OPTION_NAMES = {"use_map": "map_input", "use_heuristic": "heuristic_input",
                 "use_navigation_action": "navigation_action_input"}


def command_line(config: TrainConfig, base: TrainConfig | None = None, prefix: str = "python -m jaxcam.train") -> str:
    """The command that trains ``config``: ``prefix`` and an option for every flat field that differs from
    ``base`` (default: TrainConfig's defaults; a preset's config after ``--preset NAME`` in ``prefix``).
    ``parse_arguments`` of its options gives ``config`` back."""
    fields = flat_fields(dataclasses.asdict(config))
    defaults = flat_fields(dataclasses.asdict(base or TrainConfig()))
    options = []
    for name, value in fields.items():
        if value == defaults[name]:
            continue
        option = "--" + _OPTION_NAMES.get(name, name).replace("_", "-")
        if isinstance(value, bool):
            options.append(option if value else option.replace("--", "--no-", 1))
        elif isinstance(value, list | tuple):
            options.append(" ".join([option, *map(str, value)]))
        else:
            options.append(f"{option} {value}")
    return " ".join([prefix, *options])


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
