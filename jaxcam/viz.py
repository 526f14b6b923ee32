"""Pictures: top-down trajectories (the paper's Fig. 5), episode GIFs, exploration and learning curves.

- ``record_episode(agent, scenario, episode_set, episode_index)`` plays one episode (as the evaluation
  does) and keeps per-step poses, maps and images; ``agent`` a rule agent's name or a trained one,
  ``jaxcam.agents.load_agent(RUN_DIR)`` (an EXPO camera or an end-to-end agent);
- ``trajectory_figure(episode, path)``, ``episode_gif(episode, path)`` draw what it recorded;
- ``curves_figure(summaries, path)``: exploration curves of evaluation summaries (what ``Evaluator`` returns,
  or the ``"results"`` list of a table's ``OUT.json``);
- ``learning_curves_figure(run_dirs, path)``: the training curves of ``python -m jaxcam.train`` runs.

Everything here only reads simulator output; the figures need matplotlib (``pip install jaxcam[viz]``).
"""

from __future__ import annotations

import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxcam import sensors
from jaxcam.agents import AgentPolicy, create
from jaxcam.evaluate import agent_step, start_episode
from jaxcam.kinematics import cell_centres
from jaxcam.scenario import ScenarioConfig


def record_episode(agent, scenario: ScenarioConfig, episode_set, episode_index: int = 0, seed: int = 0,
                   num_steps: int | None = None, images: bool = True) -> dict:
    """Play one episode and return per-step NumPy arrays (positions, headings, maps, images).

    ``agent``: a rule agent's name (``"occant+heuristic"``) or an ``AgentPolicy``: a trained camera or
    end-to-end agent from its run directory, ``jaxcam.agents.load_agent("runs/expo-occant")``; ``scenario``:
    the ``ScenarioConfig`` of ``episode_set`` (its family, split and goal count). The env, the start and
    the steps are ``jaxcam.evaluate``'s (``agents.create``, ``start_episode``, ``agent_step``) with the same
    key, ``fold_in(PRNGKey(seed), episode_index)``: the recorded episode is the one the evaluation scores
    for that seed. ``num_steps`` None: the episode's step budget (``WorldConfig.step_budget``); ``images``:
    keep the RGB-D views and the map of every step (for ``episode_gif``)."""
    played = AgentPolicy.of(agent)
    played.check_scenario(scenario)
    wrapped, params = create(played, scenario, episode_set=episode_set, observe_rgbd=images)
    world = wrapped.config.core.world
    num_steps = world.step_budget if num_steps is None else num_steps
    camera = played.camera(world.heading_step_degrees)
    key = jax.random.fold_in(jax.random.PRNGKey(seed), episode_index)

    def play(params, episode_index, key):
        observation, state, camera_state, run_key = start_episode(wrapped, camera, params, episode_index, key)

        def body(carry, step_key):
            observation, state, camera_state, done = carry
            observation, state, camera_state, _, terminated, truncated, info = agent_step(
                wrapped, camera, params, camera.params, observation, state, camera_state, step_key)
            frame = {"position": state.env.pose.position, "body_heading": state.env.pose.body_heading,
                     "camera_heading": state.env.pose.camera_heading, "done": done | terminated | truncated,
                     "goal_index": state.env.goal_index, "found": info["found"],
                     "explored_area": info["explored_area"]}
            if images:
                frame |= {"rgb": observation["rgb"], "depth": observation["depth"], "map": state.env.global_map}
            return (observation, state, camera_state, done | terminated | truncated), frame

        first = {"position": state.env.pose.position, "body_heading": state.env.pose.body_heading,
                 "camera_heading": state.env.pose.camera_heading}
        (_, final, _, _), frames = jax.lax.scan(body, (observation, state, camera_state, jnp.bool_(False)),
                                                jax.random.split(run_key, num_steps))
        return first, final.env.global_map, frames

    # The start and the steps in one program, the params an argument (not constants folded into it): run
    # op by op, the reset alone compiled some 800 small programs (37 of a recording's 54 s on the CPU).
    first, final_map, frames = jax.jit(play)(params, jnp.int32(episode_index), key)
    frames = jax.tree_util.tree_map(np.asarray, frames)
    done = frames["done"]
    length = int(np.argmax(done)) + 1 if done.any() else num_steps
    episode = {name: np.concatenate([np.asarray(first[name])[None], value[:length]])
               if name in first else value[:length] for name, value in frames.items()}
    scene = int(params.episodes.scene_index[episode_index])
    rows, cols = (int(n) for n in np.asarray(params.scenes.extent[scene]))  # the scene without its padding
    if images:
        episode["map"] = episode["map"][:, :rows, :cols]
    episode |= {
        "occupancy": np.asarray(params.scenes.occupancy[scene])[:rows, :cols],
        "final_map": np.asarray(final_map)[:rows, :cols],
        "goals": np.asarray(cell_centres(params.episodes.goal_cells[episode_index], params.scenes.cell_size)),
        "goal_colors": np.asarray(params.episodes.goal_colors[episode_index]),
        "cell_size": params.scenes.cell_size,
        "heading_step_degrees": world.heading_step_degrees,
        "agent": played.name,
        "length": length,
        "goals_found": int(episode["goal_index"][-1] + episode["found"][-1]),
    }
    return episode


def _saved(figure, path, dpi: int):
    """Write ``figure`` to ``path`` (when given) and close it; the figure either way."""
    if path is not None:
        import matplotlib.pyplot as plt

        Path(path).parent.mkdir(parents=True, exist_ok=True)
        figure.savefig(path, dpi=dpi)
        plt.close(figure)
    return figure


def _map_image(occupancy, global_map=None):
    """RGB float image: walls dark, known free light, unexplored grey (global map if given)."""
    image = np.where(occupancy[..., None], 0.15, 0.97) * np.ones(3)
    if global_map is not None:
        image = np.where((global_map == 0)[..., None], 0.75 * image + 0.1, image)
        image = np.where((global_map == 2)[..., None], np.array([0.35, 0.1, 0.1]), image)
    return image


def trajectory_figure(episode: dict, path=None, arrow_every: int = 8):
    """Top-down map with start, goals in order, path, body (black) and camera (orange) arrows."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cell = episode["cell_size"]
    occupancy = episode["occupancy"]
    height, width = occupancy.shape
    figure, axis = plt.subplots(figsize=(6, 6 * height / max(width, 1) + 0.6))
    axis.imshow(_map_image(occupancy, episode.get("final_map")), origin="upper",
                extent=(0, width * cell, height * cell, 0))
    positions = episode["position"]
    axis.plot(positions[:, 0], positions[:, 1], "-", color="tab:blue", lw=1.5, label="path")
    axis.plot(*positions[0], "o", color="tab:green", ms=9, label="start")
    colors = sensors.GOAL_COLORS[episode["goal_colors"]] / 255.0
    for order, (goal, color) in enumerate(zip(episode["goals"], colors, strict=True), start=1):
        axis.plot(*goal, "o", color=color, ms=12, mec="k")
        axis.annotate(str(order), goal, ha="center", va="center", fontsize=8, color="k", weight="bold")
    step = math.radians(episode["heading_step_degrees"])
    for index in range(0, len(positions), arrow_every):
        x, y = positions[index]
        for heading, color in ((episode["body_heading"][index], "k"), (episode["camera_heading"][index], "tab:orange")):
            angle = heading * step
            axis.arrow(x, y, 0.35 * math.cos(angle), 0.35 * math.sin(angle), color=color, width=0.02,
                       head_width=0.1, length_includes_head=True)
    axis.set_title(f"{episode['agent']}: {episode['goals_found']}/{len(episode['goals'])} goals in "
                   f"{episode['length']} steps\narrows: body (black), camera (orange)", fontsize=10)
    axis.set_xlabel("x (m)")
    axis.set_ylabel("y (m)")
    axis.legend(loc="lower right", fontsize=8)
    figure.tight_layout()
    return _saved(figure, path, dpi=120)


def episode_gif(episode: dict, path, every: int = 2, scale: int = 4) -> Path:
    """GIF: the RGB view, the depth view and the built map with the agent, side by side."""
    from PIL import Image, ImageDraw

    frames = []
    cell = episode["cell_size"]
    for index in range(0, len(episode["rgb"]), every):
        rgb, depth = episode["rgb"][index], episode["depth"][index]
        if rgb.ndim == 4:  # several cameras (the four-camera rig): their views side by side, front first
            rgb, depth = np.concatenate(list(rgb), axis=1), np.concatenate(list(depth), axis=1)
        rgb = Image.fromarray(rgb).resize((64 * scale, 64 * scale), Image.NEAREST)
        depth = np.uint8(255 * (1 - (depth - depth.min()) / max(float(np.ptp(depth)), 1e-6)))
        depth = Image.fromarray(depth).resize((64 * scale, 64 * scale), Image.NEAREST).convert("RGB")
        top = _map_image(episode["occupancy"], episode["map"][index])
        top_image = Image.fromarray(np.uint8(255 * top))
        side = 64 * scale
        ratio = side / max(top_image.size)
        top_image = top_image.resize((max(1, int(top_image.size[0] * ratio)), max(1, int(top_image.size[1] * ratio))),
                                     Image.NEAREST)
        canvas = Image.new("RGB", (3 * side, side), "white")
        canvas.paste(rgb, (0, 0))
        canvas.paste(depth, (side, 0))
        canvas.paste(top_image, (2 * side, 0))
        draw = ImageDraw.Draw(canvas)
        x, y = episode["position"][index + 1] / cell * ratio
        angle = episode["camera_heading"][index + 1] * math.radians(episode["heading_step_degrees"])
        draw.ellipse((2 * side + x - 4, y - 4, 2 * side + x + 4, y + 4), fill=(0, 90, 255))
        draw.line((2 * side + x, y, 2 * side + x + 14 * math.cos(angle), y + 14 * math.sin(angle)),
                  fill=(255, 140, 0), width=3)
        frames.append(canvas)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=80, loop=0)
    return path


def curves_figure(summaries, path=None):
    """Exploration curves of evaluation summaries: explored m^2, share with all goals seen, success."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 3, figsize=(15, 4))
    for summary in summaries:
        curves = summary["curves"]
        steps = np.arange(1, len(curves["explored_area"]) + 1)
        axes[0].plot(steps, curves["explored_area"], label=summary["agent"])
        axes[1].plot(steps, 100 * np.asarray(curves["all_goals_seen"]), label=summary["agent"])
        axes[2].plot(steps, curves["success_by_step"], label=summary["agent"])
    for axis, label in zip(axes, ("explored area (m$^2$)", "episodes with every goal seen (%)",
                                  "success within budget (%)"), strict=True):
        axis.set_xlabel("step")
        axis.set_ylabel(label)
        axis.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    first = summaries[0]
    figure.suptitle(f"{first['family']}/{first['split']}, {first['num_goals']}-ON, {first['num_episodes']} "
                    f"episodes x {len(first['seeds'])} seeds")
    figure.tight_layout()
    return _saved(figure, path, dpi=110)


def _read_metrics(run_dir: Path) -> tuple[list[dict], list[dict]]:
    import json

    path = Path(run_dir) / "metrics.jsonl"
    updates, evaluations = [], []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        try:
            record = json.loads(line)
        except json.JSONDecodeError as error:
            raise ValueError(f"line {number} of {path} is damaged ({error})") from None
        (evaluations if "eval" in record else updates).append(record)
    return updates, evaluations


def learning_curves_figure(run_dirs, path=None, labels=None, smoothing: int = 5):
    """Training curves of ``python -m jaxcam.train`` runs (their ``metrics.jsonl``): camera
    return per episode, success and SPL of the episodes that ended, camera-motor use, and the
    periodic val evaluations as dots."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = (("episode_return", "camera return per episode"), ("success", "success (%)"), ("spl", "SPL (%)"),
              ("motor_use", "camera-motor use (%)"))
    figure, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 3.8))
    for index, run_dir in enumerate(run_dirs):
        updates, evaluations = _read_metrics(run_dir)
        label = labels[index] if labels else Path(run_dir).name
        frames = np.asarray([r["frames"] for r in updates], np.float64) / 1e6
        for axis, (name, title) in zip(axes, panels, strict=True):
            scale = 1.0 if name == "episode_return" else 100.0
            values = np.asarray([r.get(name, np.nan) for r in updates], np.float64) * scale
            # Rollouts where no episode ended report 0; leave them out of the curve.
            ended = np.asarray([r.get("episodes_done", 1) > 0 for r in updates])
            x, y = frames[ended], values[ended]
            if len(y) >= smoothing:
                y = np.convolve(y, np.ones(smoothing) / smoothing, mode="valid")
                x = x[smoothing - 1:]
            line, = axis.plot(x, y, label=label)
            if evaluations and name != "episode_return":
                scores = [e["eval"][name] for e in evaluations]  # evaluation summaries are in % already
                axis.plot([e["frames"] / 1e6 for e in evaluations], scores, "o", color=line.get_color(), markersize=4)
            axis.set_title(title)
    for axis in axes:
        axis.set_xlabel("frames (M)")
        axis.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    figure.suptitle("training curves (lines: episodes ending in training rollouts; dots: val evaluations)")
    figure.tight_layout()
    return _saved(figure, path, dpi=110)
