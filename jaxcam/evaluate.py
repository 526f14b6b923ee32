"""``python -m jaxcam.evaluate``: jit-compiled evaluation sweeps of agents on a fixed episode set.

Every agent meets the same episodes (a saved set, ``jaxcam/data/episodes/``) once per seed; all episodes of all
seeds run side by side in one vmapped, jitted ``lax.scan`` over the step budget (in chunks of
``--batch-size`` envs to bound memory). Reported per agent: Success, Progress, SPL and PPL
(mean and standard deviation over the seeds, in %), camera-motor use, and exploration curves:
explored m^2 and the share of episodes with every goal seen, against the step (paper Sec. 4.4).

Example::

    python -m jaxcam.evaluate --agents occant+fixed occant+heuristic --split test --num-goals 3 \\
        --out experiments/results/table3

In code: ``Evaluator(agent, scenario, episode_set)(seeds)`` or ``evaluate_agent(...)``, ``agent`` a rule agent's
name or a learned one (``jaxcam.agents.load_agent(run_dir)``), ``scenario`` a ``jaxcam.scenario.ScenarioConfig``
(the options ``--family`` ... ``--pose-noise``, shared with ``python -m jaxcam.train``). Each chunk of envs
compiles once per shape; meanwhile the bar says "compiling (first chunk, N s so far)", and its rate and time
left count only the episodes run.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Annotated

import jax
import jax.numpy as jnp
import numpy as np
import tyro

from jaxcam import buckets, checkpoint, compilation_cache, distributed, progress
from jaxcam import episodes as episode_module
from jaxcam.agents import (
    Agent,
    AgentPolicy,
    CameraPolicy,
    PlannerCameraEnv,
    create,
    load_agent,
    rule_camera,  # noqa: F401  (its home is jaxcam.agents.cameras; some callers import it here)
)
from jaxcam.agents.planners import FOUND_TRIGGERS
from jaxcam.config import PLANNERS, AgentConfig, WorldConfig, _require, require_seeds
from jaxcam.scenario import ScenarioConfig

METRICS = ("success", "progress", "spl", "ppl", "motor_use")
DEFAULT_SEEDS = (0, 1, 2, 3, 4)


def episode_set_for(family: str, split: str, num_goals: int):
    """The shipped evaluation set of a family, split and N (a clear error if there is none)."""
    path = episode_module.shipped_set_path(family, split, num_goals)
    if not path.exists():
        raise ValueError(f"no shipped episode set for {family}/{split} with N={num_goals}; make one with "
                         "`python -m experiments.make_episode_sets` or pass --episodes PATH")
    return episode_module.EpisodeSet.load(path)


def start_episode(wrapped: PlannerCameraEnv, camera: CameraPolicy, params, episode_index, key):
    """(observation, state, camera state, key of the steps) at the start of episode
    ``episode_index``. The sweep and ``jaxcam.viz.record_episode`` start alike, so a recorded
    episode is the one the sweep scored for the same key."""
    reset_key, run_key = jax.random.split(key)
    observation, state = wrapped.reset_to_episode(reset_key, params, episode_index)
    return observation, state, camera.init(), run_key


def agent_step(wrapped: PlannerCameraEnv, camera: CameraPolicy, params, camera_params, observation, state,
               camera_state, key):
    """One step of an agent: the camera acts on the observation, then the wrapped env steps
    (its planner moves the body). Returns (observation, state, camera_state, reward,
    terminated, truncated, info). The sweep and ``jaxcam.viz.record_episode`` both step with it."""
    camera_key, env_key = jax.random.split(key)
    action, camera_state = camera.act(camera_params, observation, camera_state, camera_key)
    observation, state, reward, terminated, truncated, info = wrapped.step(env_key, state, action, params)
    return observation, state, camera_state, reward, terminated, truncated, info


FALSE_FOUND_METRICS = tuple("false_found_" + name.replace(" ", "_") for name in FOUND_TRIGGERS[1:])
FALSE_FOUND_LABELS = ("path", "plan failed", "collisions")


def found_call_metrics(wrapped) -> tuple[str, ...]:
    """Under the agent's own FOUND (``EpisodeConfig.found_rule = "agent"``), the per-episode
    metrics "an episode ended by a false FOUND of this trigger" (``planners.FOUND_TRIGGERS``), so
    that a table says why the agent rule fails episodes; none under the oracle rule."""
    if not isinstance(wrapped, PlannerCameraEnv) or wrapped.config.episode.found_rule != "agent":
        return ()
    return FALSE_FOUND_METRICS


def make_sweep(wrapped: PlannerCameraEnv, camera: CameraPolicy, num_steps: int, mesh=None):
    """A jitted function (params, episode_index int32[B], keys [B], camera_params) -> (final metrics, curves);
    with a ``mesh`` of several devices each device plays its share of the episodes alone
    (``distributed.per_device``), the results in the same order.

    ``camera`` is a ``CameraPolicy`` (rule-based or learned). Each env plays one episode
    for ``num_steps`` steps; metrics are taken on the step its episode ended, and the curves
    hold each env's values frozen after that step. ``camera_return`` is the episode's sum of
    the camera reward (paper Eq. 1): what a learned camera maximises, so rule-based and
    learned cameras can be compared on the objective as well as on SPL.
    """

    def one_episode(params, episode_index, key, camera_params):
        observation, state, camera_state, run_key = start_episode(wrapped, camera, params, episode_index, key)
        zero = jnp.zeros((), jnp.float32)
        extra_metrics = wrapped.env.embodiment.metrics  # e.g. the MJX camera motor's energy
        record = {name: zero for name in METRICS + extra_metrics + found_call_metrics(wrapped)}
        record = record | {"episode_length": jnp.zeros((), jnp.int32)}
        camera_return = zero
        carry = (observation, state, camera_state, jnp.bool_(False), record, camera_return, state.env.explored_area,
                 jnp.all(state.env.goals_seen))

        def body(carry, step_key):
            observation, state, camera_state, done, record, camera_return, area, all_seen = carry
            observation, state, camera_state, reward, terminated, truncated, info = agent_step(
                wrapped, camera, params, camera_params, observation, state, camera_state, step_key)
            for trigger, name in enumerate(found_call_metrics(wrapped), start=1):
                info[name] = info["false_found"] & (info["found_trigger"] == trigger)
            camera_return = camera_return + jnp.where(done, 0.0, reward)
            ends_now = (terminated | truncated) & ~done
            record = {name: jnp.where(ends_now, info[name].astype(value.dtype), value)
                      for name, value in record.items()}
            area = jnp.where(done, area, info["explored_area"])
            all_seen = jnp.where(done, all_seen, info["all_goals_seen"] | info["all_goals_seen_at_end"])
            done = done | terminated | truncated
            return (observation, state, camera_state, done, record, camera_return, area, all_seen), (area, all_seen)

        carry, (area_curve, seen_curve) = jax.lax.scan(body, carry, jax.random.split(run_key, num_steps))
        record = carry[4] | {"camera_return": carry[5]}
        return record, {"explored_area": area_curve, "all_goals_seen": seen_curve}

    sweep = jax.vmap(one_episode, in_axes=(None, 0, 0, None))
    if mesh is not None and mesh.devices.size > 1:
        sweep = distributed.per_device(sweep, mesh, (False, True, True, False))
    return jax.jit(sweep)


class Evaluator:
    """One agent on one episode set, compiled once: ``evaluator(seeds, camera_params)`` -> summary.

    ``agent``: a rule agent's name (``"occant+heuristic"``), an ``Agent``, or an ``AgentPolicy`` (a learned
    agent: ``jaxcam.agents.load_agent(run_dir)``; a rule agent with other planner settings); ``scenario``: the
    family, split, goal count (the episode set's), goal rule, body and noise (``ScenarioConfig``);
    ``episode_set``: the episodes (``episode_set_for``). ``num_steps`` None: the world's step budget;
    ``batch_size``: envs per compiled chunk; ``mesh`` (``jaxcam.distributed.make_mesh``): devices each chunk's
    episodes are spread over; ``num_buckets``: sweep scenes of similar size on grids their size
    (``jaxcam.buckets``; the results come back in the set's episode order). Training calls it again and
    again with new camera weights; they are traced, so nothing recompiles.
    """

    def __init__(self, agent, scenario: ScenarioConfig, episode_set, *, num_steps: int | None = None,
                 batch_size: int = 1024, progress: bool = True, mesh=None, num_buckets: int = 1):
        self.played = AgentPolicy.of(agent)
        # The goal rule decided (found_rule None: the agent's default), so the summary names the one played.
        scenario = scenario.validate().for_agent(self.played)
        self.agent, self.scenario, self.episode_set = self.played.agent, scenario, episode_set
        self.played.check_scenario(scenario)
        self.mesh = mesh if mesh is not None and mesh.devices.size > 1 else None
        self.wrapped, params = create(self.played, scenario, episode_set=episode_set)
        # Each bucket of scenes of similar size is swept on its own grid (one compilation per
        # bucket); its episodes keep their indices in the set for the keys and the results.
        if num_buckets == 1:
            self.bucket_params, self.bucket_episodes = (params,), (np.arange(episode_set.num_episodes),)
        else:
            self.bucket_params, self.bucket_episodes = buckets.split_params(params, num_buckets)
        world = self.wrapped.config.core.world
        # None: the episode's own budget (WorldConfig.step_budget), after which the env truncates.
        self.num_steps = world.step_budget if num_steps is None else num_steps
        self.progress, self.name = progress, self.played.name
        self.camera = self.played.camera(world.heading_step_degrees)
        self.sweep = make_sweep(self.wrapped, self.camera, self.num_steps, self.mesh)
        self.batch_size = batch_size
        self._compiled: dict = {}  # (bucket, chunk size, camera weights' shapes) -> the compiled sweep
        if self.mesh is not None:
            self.bucket_params = distributed.replicate(self.bucket_params, self.mesh)

    def compiled_sweep(self, bucket: int, arguments, bar):
        """The sweep compiled for ``arguments`` (params, episode indices, keys, camera weights) of ``bucket``,
        once per shape: the bar says "compiling" meanwhile, and its rate counts only the episodes run."""
        weights = jax.tree_util.tree_map(lambda leaf: (jnp.shape(leaf), jnp.result_type(leaf)), arguments[3])
        key = (bucket, arguments[1].shape[0], jax.tree_util.tree_structure(arguments[3]), str(weights))
        if key not in self._compiled:
            count = len(self.bucket_params)
            what = "first chunk" if count == 1 else f"bucket {bucket + 1} of {count}"
            with progress.compiling(bar, what):
                self._compiled[key] = self.sweep.lower(*arguments).compile()
        return self._compiled[key]

    def __call__(self, seeds=DEFAULT_SEEDS, camera_params=None) -> dict:
        camera_params = self.camera.params if camera_params is None else camera_params
        episode_set, num_steps = self.episode_set, self.num_steps
        num_episodes = episode_set.num_episodes
        if self.mesh is not None:
            camera_params = distributed.replicate(camera_params, self.mesh)
        # results[job] for job = seed position * E + episode index: the order summarise expects.
        parts: list[tuple[np.ndarray, dict, dict]] = []
        start = time.perf_counter()
        bar = progress.progress_bar(len(seeds) * num_episodes, self.progress, self.name, unit="episode")
        compile_seconds = 0.0
        chunks = [(bucket, first) for bucket, batch_size, jobs in self._bucket_jobs(seeds)
                  for first in range(0, len(jobs), batch_size)]
        for bucket, batch_size, jobs in self._bucket_jobs(seeds):
            params = self.bucket_params[bucket]
            for first in range(0, len(jobs), batch_size):
                chunk = jobs[first: first + batch_size]
                padded = chunk + [chunk[-1]] * (batch_size - len(chunk))
                episode_index = jnp.asarray([local for _, local, _ in padded], jnp.int32)
                keys = jnp.stack([jax.random.fold_in(jax.random.PRNGKey(seeds[position]), index)
                                  for position, _, index in padded])
                if self.mesh is not None:
                    episode_index, keys = distributed.shard_batch((episode_index, keys), self.mesh)
                arguments = (params, episode_index, keys, camera_params)
                compile_start = time.perf_counter()
                sweep = self.compiled_sweep(bucket, arguments, bar)
                compile_seconds += time.perf_counter() - compile_start
                # The bar counts whole chunks; meanwhile it says which chunk runs and for how long.
                number = chunks.index((bucket, first)) + 1
                with progress.waiting(bar, f"running chunk {number} of {len(chunks)}", restart_clock=False):
                    record, curve = jax.tree_util.tree_map(lambda x, n=len(chunk): np.asarray(x)[:n],
                                                           sweep(*arguments))
                positions = np.asarray([position * num_episodes + index for position, _, index in chunk])
                parts.append((positions, record, curve))
                bar.update(len(chunk))
        bar.close()
        seconds = time.perf_counter() - start
        order = np.argsort(np.concatenate([positions for positions, _, _ in parts]), kind="stable")
        records = [jax.tree_util.tree_map(lambda *leaves: np.concatenate(leaves)[order], *[r for _, r, _ in parts])]
        curves = [jax.tree_util.tree_map(lambda *leaves: np.concatenate(leaves)[order], *[c for _, _, c in parts])]
        summary = summarise(self.name, self.scenario.family, self.scenario.split, episode_set, list(seeds), num_steps,
                            records, curves, seconds)
        summary["compile_seconds"] = compile_seconds  # of ``seconds``; 0 once compiled
        summary["device"] = jax.devices()[0].device_kind  # seconds mean little without it
        summary["found_rule"] = self.scenario.found_rule
        noise = self.scenario.noise
        if self.scenario.embodiment != "grid" or noise:  # grid rows without noise stay as they were
            summary["embodiment"], summary["noise"] = self.scenario.embodiment, noise
        return summary

    def _bucket_jobs(self, seeds):
        """(bucket, chunk size, jobs) per bucket, a job (seed position, index in the bucket, index in the set)."""
        for bucket, set_indices in enumerate(self.bucket_episodes):
            jobs = [(position, local, int(index)) for position in range(len(seeds))
                    for local, index in enumerate(set_indices)]
            batch_size = min(self.batch_size, len(jobs))
            if self.mesh is not None:  # every device gets the same share of each chunk
                devices = self.mesh.devices.size
                batch_size = -(-batch_size // devices) * devices
            yield bucket, batch_size, jobs


def summarise(name, family, split, episode_set, seeds, num_steps, records, curves, seconds) -> dict:
    """Mean and std over seeds of every metric, and the mean curves (paper Sec. 4.1: five runs, fixed seeds)."""
    num_episodes = episode_set.num_episodes
    record = {key: np.concatenate([r[key] for r in records]).reshape(len(seeds), num_episodes) for key in records[0]}
    curve = {key: np.concatenate([c[key] for c in curves]).reshape(len(seeds), num_episodes, num_steps)
             for key in curves[0]}
    summary = {"agent": name, "family": family, "split": split, "num_goals": episode_set.num_goals,
               "num_episodes": num_episodes, "seeds": seeds, "num_steps": num_steps,
               "episode_set": episode_set.fingerprint(), "seconds": seconds}
    for metric in METRICS:
        per_seed = record[metric].mean(axis=1) * 100.0
        summary[metric] = float(per_seed.mean())
        summary[f"{metric}_std"] = float(per_seed.std())
    for metric in set(record) - set(METRICS) - {"camera_return", "episode_length"}:  # an embodiment's own
        per_seed = record[metric].mean(axis=1)
        summary[metric], summary[f"{metric}_std"] = float(per_seed.mean()), float(per_seed.std())
    per_seed_return = record["camera_return"].mean(axis=1)
    summary["camera_return"], summary["camera_return_std"] = float(per_seed_return.mean()), float(per_seed_return.std())
    # Success within a budget of b steps = success by step b (episodes end on success).
    steps = np.arange(1, num_steps + 1)
    finished_by = (record["success"][..., None] > 0) & (record["episode_length"][..., None] <= steps)
    # Per episode (mean over the seeds), for analyses by episode or scene (experiments.headroom).
    summary["per_episode"] = {metric: np.round(record[metric].mean(axis=0), 4).tolist()
                              for metric in ("success", "spl", "progress")}
    summary["curves"] = {
        "explored_area": curve["explored_area"].mean(axis=(0, 1)).tolist(),
        "all_goals_seen": curve["all_goals_seen"].astype(np.float32).mean(axis=(0, 1)).tolist(),
        "success_by_step": (finished_by.mean(axis=(0, 1)) * 100.0).tolist(),
    }
    return summary


def evaluate_agent(agent, scenario: ScenarioConfig, episode_set, seeds=DEFAULT_SEEDS, **options) -> dict:
    """Score ``agent`` (a name, an ``Agent`` or an ``AgentPolicy``) over ``seeds`` on every episode of
    ``episode_set`` in ``scenario``; a summary dict. ``options``: those of ``Evaluator`` (``num_steps``,
    ``batch_size``, ``progress``, ``mesh``, ``num_buckets``)."""
    return Evaluator(agent, scenario, episode_set, **options)(seeds)


def one_line(summary: dict) -> str:
    energy = f" camera energy {summary['camera_energy']:.2f} J" if "camera_energy" in summary else ""
    return (f"SPL {summary['spl']:.1f} PPL {summary['ppl']:.1f} success {summary['success']:.1f} "
            f"progress {summary['progress']:.1f} motor {summary['motor_use']:.1f}%{energy} "
            f"({summary['seconds']:.1f} s)")


def condition(summary: dict) -> str:
    """'grid' or 'mjx', with the noise options that were on (a table's setting column)."""
    noise = ", ".join(f"{name} {value:g}" for name, value in summary.get("noise", {}).items())
    return summary.get("embodiment", "grid") + (f" ({noise})" if noise else "")


def markdown_table(summaries, device_column: bool = False) -> str:
    lines = ["| agent | SPL | PPL | Success | Progress | motor use | camera return |", "|---|---|---|---|---|---|---|"]
    settings = any("embodiment" in s for s in summaries)  # rows of another embodiment or with noise
    if settings:
        lines = [lines[0] + " setting | camera energy (J) |", lines[1] + "---|---|"]
    # Under the agent's own FOUND: the share of episodes a false FOUND ended, by its trigger.
    false_found = [name for name in FALSE_FOUND_METRICS if any(name in s for s in summaries)]
    if false_found:
        lines = [lines[0] + " false FOUND: " + " / ".join(FALSE_FOUND_LABELS) + " (%) |", lines[1] + "---|"]
    if device_column:
        lines = [lines[0] + " device |", lines[1] + "---|"]
    for s in summaries:
        cells = [f"{s[name]:.1f} ± {s[name + '_std']:.1f}" for name in ("spl", "ppl", "success", "progress",
                                                                          "motor_use")]
        # Rows made before the camera return was recorded have none.
        cells.append(f"{s['camera_return']:.1f} ± {s['camera_return_std']:.1f}" if "camera_return" in s else "-")
        if settings:
            cells.append(condition(s))
            cells.append(f"{s['camera_energy']:.2f} ± {s['camera_energy_std']:.2f}" if "camera_energy" in s else "-")
        if false_found:
            cells.append(" / ".join(f"{100 * s[name]:.1f}" if name in s else "-" for name in FALSE_FOUND_METRICS))
        if device_column:
            cells.append(s.get("device", "-"))
        lines.append(f"| {s['agent']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def found_rule_note(summary: dict) -> str:
    """Which rule called FOUND in a table (every table says it; ``EpisodeConfig.found_rule``)."""
    if summary.get("found_rule", "oracle") == "oracle":
        return "; FOUND by the oracle rule (fires within 1.5 m of the goal, the paper's text)"
    return ("; FOUND by the agent rule (the planner calls it: path under 0.4 m, planning failed or 5 collisions in "
            "a row; a call beyond 1.5 m fails the episode; the reference code)")


def write_results(summaries, out: Path, command: str) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    first = summaries[0]
    devices = {s.get("device", jax.devices()[0].device_kind) for s in summaries}
    where = f"device {devices.pop()}" if len(devices) == 1 else "devices in the last column"
    header = (f"{first['family']}/{first['split']}, {first['num_goals']}-ON, {first['num_episodes']} episodes "
              f"(set {first['episode_set']}) x seeds {first['seeds']}, {first['num_steps']} steps; "
              f"{where}{found_rule_note(first)}.\n\nCommand: `{command}`\n\n")
    table = header + markdown_table(summaries, device_column=where.startswith("devices")) + "\n"
    # Each file whole or not at all (a full disk or a kill mid-write leaves the old one), as in a run directory.
    checkpoint.write_text(out.with_suffix(".md"), table)
    checkpoint.write_text(out.with_suffix(".json"), json.dumps({"command": command, "results": summaries}, indent=1))


@dataclasses.dataclass(frozen=True)
class EvaluateConfig:
    """Score agents (navigation+camera) on a fixed MultiON episode set over several seeds."""

    agents: tuple[str, ...] = ("occant+fixed", "occant+heuristic")
    """Agents as NAVIGATION+CAMERA; navigation: oracle, fbe, occant; camera: fixed, random, swing, heuristic, spin,
    four (four fixed cameras), or expo (learned; needs --checkpoint); or an end-to-end agent (learned; needs
    --checkpoint): ddppo/multion + fixed/naive/expo/separated/four/enhanced."""
    checkpoint: str | None = None
    """Run directory of `python -m jaxcam.train` whose policy the learned agents use (the expo camera of a planner
    agent, or the end-to-end agent it trained)."""
    greedy: bool = False
    """The learned policy takes its most likely action instead of sampling."""
    scenario: Annotated[ScenarioConfig, tyro.conf.OmitArgPrefixes] = dataclasses.field(
        default_factory=ScenarioConfig)
    """Where the agents play (jaxcam.scenario.ScenarioConfig; its options are flat: --family, --num-goals, ...)."""
    episodes: str | None = None
    """Path of an episode set (.npz); default: the shipped set of family/split/N."""
    num_episodes: int | None = None
    """Use only the first K episodes of the set (default: all; the shipped test sets hold 1,000)."""
    seeds: tuple[int, ...] = DEFAULT_SEEDS
    """Seeds: each agent plays every episode once per seed."""
    steps: int = WorldConfig().step_budget
    """Step budget per episode."""
    batch_size: int = 1024
    """Envs per compiled chunk."""
    devices: int | None = None
    """Local devices to spread each chunk's episodes over (default: all)."""
    planning_stride: int = AgentConfig.planning_stride
    """Map cells per planning cell of the fbe / occant wavefront: 2 plans on a 2x coarser grid (4x fewer cells),
    about 2x faster on a CPU at the same SPL within noise; 1 plans on the map's cells."""
    planner: str = AgentConfig.planner
    """The fbe / occant planner's masks: exact (the reference: recomputed over the grid every step) or incremental
    (derived where the map changed; the same paths at the same stride, faster)."""
    num_buckets: int = 1
    """Sweep the scenes in this many buckets of similar size, each on a grid its size: the same episodes and
    results with less padding; 1: one padded bank."""
    out: str | None = None
    """Write OUT.md and OUT.json (default: print only)."""
    progress: bool = True
    """Show progress bars (--no-progress: none)."""

    def validate(self) -> EvaluateConfig:
        """ValueError naming the option for a value no evaluation can use (before anything is built)."""
        self.scenario.validate()
        for option, value in (("--steps", self.steps), ("--batch-size", self.batch_size),
                              ("--num-episodes", self.num_episodes), ("--num-buckets", self.num_buckets)):
            _require(value is None or value >= 1, f"{option} must be >= 1, got {value}")
        _require(len(self.agents) >= 1, "--agents needs at least one agent")
        _require(len(self.seeds) >= 1, "--seeds needs at least one seed")
        require_seeds(self.seeds, "--seeds")
        _require(self.planning_stride in (1, 2), f"--planning-stride must be 1 or 2, got {self.planning_stride}")
        _require(self.planner in PLANNERS, f"--planner must be one of {', '.join(PLANNERS)}, got {self.planner!r}")
        return self


def parse_arguments(argv=None) -> EvaluateConfig:
    _, rest = compilation_cache.split_arguments(argv)
    return tyro.cli(EvaluateConfig, args=rest, prog="python -m jaxcam.evaluate",
                    description=EvaluateConfig.__doc__ + compilation_cache.HELP)


def check_trained_for(checkpoint_dir, trained: Agent, trained_goals: int, agents, num_goals: int) -> None:
    """ValueError unless the learned ``agents`` are what the checkpoint trained: the same end-to-end agent,
    or an EXPO camera on the planner it was trained with, at the goal count it was trained for."""
    for agent in agents:
        if (agent.end_to_end or trained.end_to_end) and agent != trained:
            raise ValueError(f"the checkpoint {checkpoint_dir} trained {trained.name}, not {agent.name}; "
                             f"pass --agents {trained.name} or that agent's run directory")
        if agent.navigation != trained.navigation:
            raise ValueError(f"the checkpoint {checkpoint_dir} trained its camera on the {trained.navigation} "
                             f"planner, not {agent.navigation}; pass --agents {trained.name}, or the run directory "
                             f"of a {agent.name} training")
    if num_goals != trained_goals:
        raise ValueError(f"the checkpoint {checkpoint_dir} was trained on {trained_goals}-ON, not --num-goals "
                         f"{num_goals}; pass --num-goals {trained_goals}, or the run directory of a {num_goals}-ON "
                         "training")


def episode_set_of_arguments(config: EvaluateConfig):
    """The episode set the options name, checked against --num-goals, --family, --split and --num-episodes
    (the scenario's goal count is the set's: ``jaxcam.make`` refuses a set of another N)."""
    scenario = config.scenario
    if config.episodes:
        episode_set = episode_module.EpisodeSet.load(config.episodes)
        if episode_set.num_goals != scenario.num_goals:
            raise ValueError(f"the episode set {config.episodes} has N={episode_set.num_goals}, not "
                             f"--num-goals {scenario.num_goals}; pass the matching set")
        origin, wanted = episode_set.origin, f"{scenario.family}/{scenario.split}"
        if origin is not None and origin != wanted:
            family, split = origin.split("/")
            raise ValueError(f"the episode set {config.episodes} was made on {origin} scenes, not {wanted}; "
                             f"pass --family {family} --split {split}, or a set of {wanted}")
    else:
        episode_set = episode_set_for(scenario.family, scenario.split, scenario.num_goals)
    if config.num_episodes is not None and config.num_episodes > episode_set.num_episodes:
        raise ValueError(f"--num-episodes {config.num_episodes} is more than the {episode_set.num_episodes} "
                         f"episodes of the set; pass at most {episode_set.num_episodes}")
    if config.num_episodes is not None:
        episode_set = episode_module.subset(episode_set, config.num_episodes)
    return episode_set


def agent_policies(config: EvaluateConfig) -> list[AgentPolicy]:
    """Each agent of ``--agents`` ready to act: a rule agent with the planner's options, a learned one with the
    checkpoint's policy (checked to be the agent and the goal count it trained). ValueError naming the fix."""
    agents = [Agent.parse(text) for text in config.agents]
    planner = AgentConfig(planning_stride=config.planning_stride, planner=config.planner)
    learned = [agent for agent in agents if agent.learned]
    trained = None
    if learned:
        if config.checkpoint is None:
            raise ValueError(f"{learned[0].name} is learned: pass --checkpoint RUN_DIR (made by python -m "
                             "jaxcam.train)")
        trained = load_agent(config.checkpoint, greedy=config.greedy)
        check_trained_for(config.checkpoint, trained.agent, trained.num_goals, learned, config.scenario.num_goals)
        # The planner it trained with, at the stride asked for.
        trained = dataclasses.replace(trained, planner=dataclasses.replace(
            trained.planner, planning_stride=config.planning_stride, planner=config.planner))
    return [dataclasses.replace(trained, agent=agent) if agent.learned else AgentPolicy(agent, planner=planner)
            for agent in agents]


def main(argv=None) -> int:
    config = parse_arguments(argv)  # tyro prints the usage line and exits 2 on unknown options
    compilation_cache.enable_from_arguments(compilation_cache.split_arguments(argv)[0])
    command = "python -m jaxcam.evaluate " + " ".join(sys.argv[1:] if argv is None else argv)
    try:
        config.validate()
        if config.scenario.embodiment == "mjx":
            from jaxcam.mjx import require

            require()  # before anything is built: without the extra, one line naming it
        episode_set = episode_set_of_arguments(config)
        players = agent_policies(config)
        mesh = distributed.make_mesh(config.devices)
        summaries = []
        for played in players:
            summary = evaluate_agent(played, config.scenario, episode_set, tuple(config.seeds), num_steps=config.steps,
                                     batch_size=config.batch_size, progress=config.progress, mesh=mesh,
                                     num_buckets=config.num_buckets)
            if played.agent.learned:
                summary["checkpoint"] = config.checkpoint
            summaries.append(summary)
            print(f"{summary['agent']}: {one_line(summary)}", flush=True)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(markdown_table(summaries))
    if config.out:
        write_results(summaries, Path(config.out), command)
        print(f"written to {config.out}.md and .json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
