"""``python -m jaxcam.evaluate``: jit-compiled evaluation sweeps of agents on a fixed episode set.

Every agent meets the same episodes (a saved set, ``jaxcam/data/episodes/``) once per seed; all episodes of all
seeds run side by side in one vmapped, jitted ``lax.scan`` over the step budget (in chunks of
``--batch-size`` envs to bound memory). Reported per agent: Success, Progress, SPL and PPL
(mean and standard deviation over the seeds, in %), camera-motor use, and exploration curves:
explored m^2 and the share of episodes with every goal seen, against the step (paper Sec. 4.4).

Example::

    python -m jaxcam.evaluate --agents occant+fixed occant+heuristic --split test --num-goals 3 \\
        --out experiments/results/table3
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxcam import buckets, checkpoint, compilation_cache, distributed
from jaxcam import episodes as episode_module
from jaxcam.agents import (
    CAMERA_POLICIES,
    END_TO_END_CAMERAS,
    END_TO_END_NAVIGATION,
    MAPPER_OF,
    NAVIGATION_POLICIES,
    Agent,
    CameraInput,
    CameraPolicy,
    PlannerCameraEnv,
    camera_action,
    initial_camera_state,
)
from jaxcam.agents.end_to_end import EndToEndConfig, EndToEndEnv, env_config
from jaxcam.agents.planners import FOUND_TRIGGERS
from jaxcam.config import (
    EMBODIMENTS,
    FOUND_RULES,
    PLANNER_FOUND_RULE,
    PLANNERS,
    AgentConfig,
    WorldConfig,
    require_seeds,
)
from jaxcam.registry import FAMILIES, make

METRICS = ("success", "progress", "spl", "ppl", "motor_use")
# CLI options of the noise fields (registry.NOISE_FIELDS), shared with experiments.planner_table.
NOISE_OPTIONS = (
    ("--forward-noise", "actuation: std in metres of each FORWARD's length error (WorldConfig.forward_noise)"),
    ("--turn-noise-degrees", "actuation: std in degrees of each step's heading error (WorldConfig.turn_noise_degrees)"),
    ("--depth-noise", "std in metres of the noise on each depth reading (SensorConfig.depth_noise)"),
    ("--pose-noise", "std in metres per axis of the mapper's position error (MapConfig.pose_noise)"),
)


def noise_of_arguments(arguments) -> dict:
    """The noise options of parsed arguments that are on, as ``registry.make`` keywords."""
    noise = {option[2:].replace("-", "_"): getattr(arguments, option[2:].replace("-", "_"))
             for option, _ in NOISE_OPTIONS}
    for name, value in noise.items():
        if not value >= 0:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 0, got {value}; 0 turns it off")
    return {name: value for name, value in noise.items() if value > 0}
DEFAULT_SEEDS = (0, 1, 2, 3, 4)


def episode_set_for(family: str, split: str, num_goals: int):
    """The shipped evaluation set of a family, split and N (a clear error if there is none)."""
    path = episode_module.shipped_set_path(family, split, num_goals)
    if not path.exists():
        raise ValueError(f"no shipped episode set for {family}/{split} with N={num_goals}; make one with "
                         "`python -m experiments.make_episode_sets` or pass --episodes PATH")
    return episode_module.EpisodeSet.load(path)


def build(agent: Agent, family: str, split: str, episode_set, agent_config: AgentConfig, progress: bool = False,
          observe_rgbd: bool = False, found_rule: str | None = None, embodiment: str = "grid",
          noise: dict | None = None, network_config: EndToEndConfig | None = None):
    """The env of an agent on an episode set, and its params: one episode per env, no auto-reset,
    the camera reward (so ``camera_return`` means the same for every agent). A planner agent gets
    ``PlannerCameraEnv`` (``agent_config`` is the planner's: a trained camera is scored with the one it
    was trained with; ``four``: the four-camera rig), an end-to-end agent ``EndToEndEnv`` at its network's
    image size (``network_config``, default ``EndToEndConfig()``). ``observe_rgbd`` renders the RGB-D
    image too (pictures: ``jaxcam.viz``); ``found_rule`` who calls FOUND (``EpisodeConfig.found_rule``; None: the
    agent's own default, ``Agent.found_rule``);
    ``embodiment`` the move step ("grid" or "mjx", ``EnvConfig.embodiment``); ``noise`` the noise
    options of ``registry.make`` (``registry.NOISE_FIELDS``; None: none)."""
    found_rule = found_rule or agent.found_rule
    if agent.end_to_end:
        config = env_config(agent.navigation, agent.camera, network_config or EndToEndConfig(),
                            episode_set.num_goals, found_rule=found_rule, reward="camera", auto_reset=False)
        env, params = make(family=family, split=split, episode_set=episode_set, config=config, progress=progress,
                           embodiment=embodiment, **(noise or {}))
        return EndToEndEnv(env, agent.camera), params
    env, params = make(family=family, split=split, num_goals=episode_set.num_goals, mapper=MAPPER_OF[agent.navigation],
                       episode_set=episode_set, auto_reset=False, reward="camera", progress=progress,
                       observe_rgbd=observe_rgbd, found_rule=found_rule, four_cameras=agent.four_cameras,
                       embodiment=embodiment, **(noise or {}))
    return PlannerCameraEnv(env, agent.navigation, agent_config), params


def rule_camera(name: str, agent_config: AgentConfig, heading_step_degrees: float) -> CameraPolicy:
    """A rule-based camera (paper Sec. 4.4) as a ``CameraPolicy``."""

    def act(_params, observation, state, key):
        camera_input = CameraInput(
            relative_heading=observation["camera_relative_heading"],
            upcoming_navigation_action=observation["upcoming_navigation_action"],
            heuristic_relative_angle=observation["heuristic_relative_angle"],
            key=key,
        )
        return camera_action(name, camera_input, state, heading_step_degrees, agent_config)

    return CameraPolicy(initial_camera_state, act)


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


def make_sweep(wrapped: PlannerCameraEnv, camera: CameraPolicy, num_steps: int):
    """A jitted function (params, episode_index int32[B], keys [B], camera_params) -> (final metrics, curves).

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

    return jax.jit(jax.vmap(one_episode, in_axes=(None, 0, 0, None)))


class Evaluator:
    """One agent on one episode set, compiled once: ``evaluator(seeds, camera_params)`` -> summary.

    Training calls it again and again with new camera weights; they are traced, so nothing
    recompiles.
    """

    def __init__(self, agent: Agent, family: str, split: str, episode_set, num_steps: int | None = None,
                 batch_size: int = 1024, *, agent_config: AgentConfig, camera: CameraPolicy | None = None,
                 progress: bool = True, name: str | None = None, mesh=None, found_rule: str | None = None,
                 embodiment: str = "grid", noise: dict | None = None, network_config: EndToEndConfig | None = None,
                 num_buckets: int = 1):
        self.agent, self.family, self.split, self.episode_set = agent, family, split, episode_set
        self.mesh = mesh if mesh is not None and mesh.devices.size > 1 else None
        self.found_rule, self.embodiment = found_rule or agent.found_rule, embodiment
        self.noise = {name: value for name, value in (noise or {}).items() if value}
        if agent.learned and camera is None:
            raise ValueError(f"{agent.name} is learned: pass its trained policy (python -m jaxcam.evaluate "
                             "--checkpoint RUN_DIR)")
        self.wrapped, params = build(agent, family, split, episode_set, agent_config, found_rule=self.found_rule,
                                          embodiment=embodiment, noise=self.noise, network_config=network_config)
        # Each bucket of scenes of similar size is swept on its own grid (one compilation per
        # bucket); its episodes keep their indices in the set for the keys and the results.
        if num_buckets == 1:
            self.bucket_params, self.bucket_episodes = (params,), (np.arange(episode_set.num_episodes),)
        else:
            self.bucket_params, self.bucket_episodes = buckets.split_params(params, num_buckets)
        world = self.wrapped.config.core.world
        # None: the episode's own budget (WorldConfig.step_budget), after which the env truncates.
        self.num_steps = world.step_budget if num_steps is None else num_steps
        self.progress, self.name = progress, name or agent.name
        self.camera = camera or rule_camera(agent.rule_camera, agent_config, world.heading_step_degrees)
        self.sweep = make_sweep(self.wrapped, self.camera, self.num_steps)
        self.batch_size = batch_size
        if self.mesh is not None:
            self.bucket_params = distributed.replicate(self.bucket_params, self.mesh)

    def __call__(self, seeds=DEFAULT_SEEDS, camera_params=None) -> dict:
        camera_params = self.camera.params if camera_params is None else camera_params
        episode_set, num_steps = self.episode_set, self.num_steps
        num_episodes = episode_set.num_episodes
        if self.mesh is not None:
            camera_params = distributed.replicate(camera_params, self.mesh)
        # results[job] for job = seed position * E + episode index: the order summarise expects.
        parts: list[tuple[np.ndarray, dict, dict]] = []
        start = time.perf_counter()
        bar = episode_module.progress_bar(len(seeds) * num_episodes, self.progress, self.name, unit="episode")
        for params, set_indices in zip(self.bucket_params, self.bucket_episodes, strict=True):
            # (seed position, index in the bucket, index in the set) of every job of the bucket
            jobs = [(position, local, int(index)) for position in range(len(seeds))
                    for local, index in enumerate(set_indices)]
            batch_size = min(self.batch_size, len(jobs))
            if self.mesh is not None:  # every device gets the same share of each chunk
                devices = self.mesh.devices.size
                batch_size = -(-batch_size // devices) * devices
            for first in range(0, len(jobs), batch_size):
                chunk = jobs[first: first + batch_size]
                padded = chunk + [chunk[-1]] * (batch_size - len(chunk))
                episode_index = jnp.asarray([local for _, local, _ in padded], jnp.int32)
                keys = jnp.stack([jax.random.fold_in(jax.random.PRNGKey(seeds[position]), index)
                                  for position, _, index in padded])
                if self.mesh is not None:
                    episode_index, keys = distributed.shard_batch((episode_index, keys), self.mesh)
                record, curve = self.sweep(params, episode_index, keys, camera_params)
                positions = np.asarray([position * num_episodes + index for position, _, index in chunk])
                parts.append((positions, *(jax.tree_util.tree_map(lambda x, n=len(chunk): np.asarray(x)[:n], tree)
                                           for tree in (record, curve))))
                bar.update(len(chunk))
        bar.close()
        seconds = time.perf_counter() - start
        order = np.argsort(np.concatenate([positions for positions, _, _ in parts]), kind="stable")
        records = [jax.tree_util.tree_map(lambda *leaves: np.concatenate(leaves)[order], *[r for _, r, _ in parts])]
        curves = [jax.tree_util.tree_map(lambda *leaves: np.concatenate(leaves)[order], *[c for _, _, c in parts])]
        summary = summarise(self.name, self.family, self.split, episode_set, list(seeds), num_steps, records, curves,
                            seconds)
        summary["device"] = jax.devices()[0].device_kind  # seconds mean little without it
        summary["found_rule"] = self.found_rule
        if self.embodiment != "grid" or self.noise:  # grid rows without noise stay as they were
            summary["embodiment"], summary["noise"] = self.embodiment, self.noise
        return summary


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


def evaluate_agent(agent: Agent, family: str, split: str, episode_set, seeds=DEFAULT_SEEDS,
                   num_steps: int | None = None, batch_size: int = 1024, *, agent_config: AgentConfig,
                   camera: CameraPolicy | None = None, progress: bool = True, name: str | None = None,
                   mesh=None, found_rule: str | None = None, embodiment: str = "grid", noise: dict | None = None,
                   network_config: EndToEndConfig | None = None, num_buckets: int = 1) -> dict:
    """Score one agent over ``seeds`` on every episode of ``episode_set``; a summary dict.
    ``num_steps`` None: the step budget of the env's world config. ``mesh``
    (``jaxcam.distributed.make_mesh``) spreads each chunk's episodes over its devices. ``found_rule``:
    who calls FOUND (``EpisodeConfig.found_rule``); ``embodiment``, ``noise``: see ``build``.
    ``num_buckets``: sweep scenes of similar size on grids their size (``jaxcam.buckets``); the
    results come back in the set's episode order."""
    return Evaluator(agent, family, split, episode_set, num_steps, batch_size, agent_config=agent_config,
                     camera=camera, progress=progress, name=name, mesh=mesh, found_rule=found_rule,
                     embodiment=embodiment, noise=noise, network_config=network_config,
                     num_buckets=num_buckets)(seeds)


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


def parse_arguments(argv=None):
    parser = argparse.ArgumentParser(
        prog="python -m jaxcam.evaluate",
        description="Score agents (navigation+camera) on a fixed MultiON episode set over several seeds.",
    )
    parser.add_argument("--agents", nargs="+", default=["occant+fixed", "occant+heuristic"],
                        help=f"agents as NAVIGATION+CAMERA; navigation: {', '.join(NAVIGATION_POLICIES)}; camera: "
                             f"{', '.join(CAMERA_POLICIES)}, four (four fixed cameras), or expo (learned; needs "
                             f"--checkpoint); or an end-to-end agent (learned; needs --checkpoint): "
                             f"{'/'.join(END_TO_END_NAVIGATION)} + {'/'.join(END_TO_END_CAMERAS)} "
                             "(default: occant+fixed occant+heuristic)")
    parser.add_argument("--checkpoint", default=None,
                        help="run directory of `python -m jaxcam.train` whose policy the learned agents use (the "
                             "expo camera of a planner agent, or the end-to-end agent it trained)")
    parser.add_argument("--greedy", action="store_true",
                        help="the learned camera takes its most likely action instead of sampling")
    parser.add_argument("--family", default="houseexpo", choices=FAMILIES, help="scene family (default houseexpo)")
    parser.add_argument("--split", default="test", help="split of the family (default test)")
    parser.add_argument("--num-goals", type=int, default=3, help="N of N-ON: 1, 2 or 3 (default 3)")
    parser.add_argument("--episodes", default=None,
                        help="path of an episode set (.npz); default: the shipped set of family/split/N")
    parser.add_argument("--num-episodes", type=int, default=None, help="use only the first K episodes of the set")
    parser.add_argument("--seeds", type=int, nargs="+", default=list(DEFAULT_SEEDS), help="seeds (default 0 1 2 3 4)")
    parser.add_argument("--steps", type=int, default=WorldConfig().step_budget,
                        help=f"step budget per episode (default {WorldConfig().step_budget})")
    parser.add_argument("--batch-size", type=int, default=1024, help="envs per compiled chunk (default 1024)")
    parser.add_argument("--devices", type=int, default=None,
                        help="local devices to spread each chunk's episodes over (default: all)")
    parser.add_argument("--found-rule", default=None, choices=FOUND_RULES,
                        help="who calls FOUND: oracle (automatic within 1.5 m, the paper's text) or agent (the "
                             "planner calls it: path to the seen goal under 0.4 m, planning failed or 5 collisions "
                             "in a row; a call farther than 1.5 m fails the episode; the reference code) (default: "
                             f"{PLANNER_FOUND_RULE} for planner agents, oracle for end-to-end ones)")
    parser.add_argument("--embodiment", default="grid", choices=EMBODIMENTS,
                        help="the move step: grid (exact grid kinematics, the default) or mjx (a MuJoCo-MJX base "
                             "with a panning camera; needs pip install jaxcam[mjx]; reports the camera motor's energy)")
    for option, help_text in NOISE_OPTIONS:
        parser.add_argument(option, type=float, default=0.0, help=help_text + " (default 0: off)")
    parser.add_argument("--planning-stride", type=int, default=AgentConfig.planning_stride, choices=[1, 2],
                        help="map cells per planning cell of the fbe / occant wavefront (2: a 2x coarser planning "
                             "grid, 4x fewer cells; 1: plan on the map's cells; default "
                             f"{AgentConfig.planning_stride})")
    parser.add_argument("--planner", default=AgentConfig.planner, choices=PLANNERS,
                        help="the fbe / occant planner's masks: incremental (derived where the map changed) or exact "
                             f"(the reference: recomputed over the grid every step; same paths) (default "
                             f"{AgentConfig.planner})")
    compilation_cache.add_argument(parser)
    parser.add_argument("--num-buckets", type=int, default=1,
                        help="sweep the scenes in this many buckets of similar size, each on a grid its size "
                             "(same episodes and results, less padding; default 1: one padded bank)")
    parser.add_argument("--out", default=None, help="write OUT.md and OUT.json (default: print only)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser.parse_args(argv)


def validate_arguments(arguments) -> None:
    """ValueError naming the option for a value no evaluation can use (before anything is built)."""
    if arguments.num_goals not in (1, 2, 3):
        raise ValueError(f"--num-goals must be 1, 2 or 3, got {arguments.num_goals}")
    for option, value in (("--steps", arguments.steps), ("--batch-size", arguments.batch_size),
                          ("--num-episodes", arguments.num_episodes), ("--num-buckets", arguments.num_buckets)):
        if value is not None and value < 1:
            raise ValueError(f"{option} must be >= 1, got {value}")
    require_seeds(arguments.seeds, "--seeds")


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


def episode_set_of_arguments(arguments):
    """The episode set the arguments name, checked against --num-goals, --family, --split and
    --num-episodes."""
    if arguments.episodes:
        episode_set = episode_module.EpisodeSet.load(arguments.episodes)
        if episode_set.num_goals != arguments.num_goals:
            raise ValueError(f"the episode set {arguments.episodes} has N={episode_set.num_goals}, not "
                             f"--num-goals {arguments.num_goals}; pass the matching set")
        origin, wanted = episode_set.origin, f"{arguments.family}/{arguments.split}"
        if origin is not None and origin != wanted:
            family, split = origin.split("/")
            raise ValueError(f"the episode set {arguments.episodes} was made on {origin} scenes, not {wanted}; "
                             f"pass --family {family} --split {split}, or a set of {wanted}")
    else:
        episode_set = episode_set_for(arguments.family, arguments.split, arguments.num_goals)
    if arguments.num_episodes is not None and arguments.num_episodes > episode_set.num_episodes:
        raise ValueError(f"--num-episodes {arguments.num_episodes} is more than the {episode_set.num_episodes} "
                         f"episodes of the set; pass at most {episode_set.num_episodes}")
    if arguments.num_episodes is not None:
        episode_set = episode_module.subset(episode_set, arguments.num_episodes)
    return episode_set


def main(argv=None) -> int:
    arguments = parse_arguments(argv)
    command = "python -m jaxcam.evaluate " + " ".join(sys.argv[1:] if argv is None else argv)
    compilation_cache.enable_from_arguments(arguments)
    try:
        validate_arguments(arguments)
        noise = noise_of_arguments(arguments)
        if arguments.embodiment == "mjx":
            from jaxcam.mjx import require

            require()  # before anything is built: without the extra, one line naming it
        agents = [Agent.parse(text) for text in arguments.agents]
        episode_set = episode_set_of_arguments(arguments)
        mesh = distributed.make_mesh(arguments.devices)
        camera, name, network_config = None, None, None
        learned = [agent for agent in agents if agent.learned]
        if learned:
            if arguments.checkpoint is None:
                raise ValueError(f"{learned[0].name} is learned: pass --checkpoint RUN_DIR (made by python -m "
                                 "jaxcam.train)")
            from jaxcam.agents.learned import load_policy, saved_agent, saved_end_to_end_config

            camera, saved = load_policy(arguments.checkpoint, greedy=arguments.greedy)
            check_trained_for(arguments.checkpoint, Agent.parse(saved_agent(saved)),
                              saved.get("train", {}).get("num_goals", 3), learned, arguments.num_goals)
            network_config = saved_end_to_end_config(saved)
        summaries = []
        for agent in agents:
            if agent.learned:
                name = f"{agent.name} ({Path(arguments.checkpoint).name})"
            summary = evaluate_agent(agent, arguments.family, arguments.split, episode_set, tuple(arguments.seeds),
                                     arguments.steps, arguments.batch_size,
                                     agent_config=AgentConfig(planning_stride=arguments.planning_stride,
                                                              planner=arguments.planner),
                                     progress=not arguments.no_progress,
                                     camera=camera if agent.learned else None, name=name if agent.learned else None,
                                     mesh=mesh, found_rule=arguments.found_rule, embodiment=arguments.embodiment,
                                     noise=noise, network_config=network_config, num_buckets=arguments.num_buckets)
            if agent.learned:
                summary["checkpoint"] = arguments.checkpoint
            summaries.append(summary)
            print(f"{summary['agent']}: {one_line(summary)}", flush=True)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(markdown_table(summaries))
    if arguments.out:
        write_results(summaries, Path(arguments.out), command)
        print(f"written to {arguments.out}.md and .json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
