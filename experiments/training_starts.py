"""How each training start of a CPU-preset run went: the policy's entropy, its motor use and its training camera
return by fifths of the run, beside the seed's held-out camera return (issue 24's open question: why one start
in three fails).

Command (the run directories of ``python -m jaxcam.train --preset cpu ...``, or their committed copies)::

    python -m experiments.training_starts --runs experiments/results/expo_cpu_4x_runs/expo-cpu-4x \
        experiments/results/expo_cpu_4x_seeds_3_5_runs/expo-cpu-4x-seeds-3-5 \
        --tables experiments/results/expo_cpu_4x.json experiments/results/expo_cpu_4x_seeds_3_5.json \
        --out experiments/results/cpu_preset_starts

Per training seed (``RUN/seed-<s>``), from its ``metrics.jsonl``: the mean over each fifth of its updates of the
policy's entropy (PPO's, in nats, of the camera action), and over the updates in which episodes ended of the
motor use and the camera return of those training episodes; and its held-out camera return from ``--tables``
(``python -m experiments.cpu_preset``'s JSON: 200 houseexpo test episodes x 2 evaluation seeds, with the fixed
camera's row on the same episodes).

With ``--heading-episodes N`` each seed that holds its policy (``policy.npz``: the run directories of ``runs/``,
not their committed copies) is also played on the first N houseexpo test episodes (evaluation seed 0, its actions
sampled, as the tables play it), and a second table gives where its camera pointed relative to the body on the
live steps: the share at each heading (+0 straight ahead).

Writes ``OUT.md`` and ``OUT.png`` (entropy and motor use against frames, one line per seed, a colour per run,
solid where the held-out camera return reaches the fixed camera's, dashed below).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from experiments.cpu_preset import read_metrics, seed_directories

PARTS = 5
HEADING_STEPS = 500  # the evaluation's step budget (WorldConfig.step_budget)
COLUMNS = (("entropy", "entropy"), ("motor_use", "motor use"), ("episode_return", "training camera return"))


def by_fifths(records: list[dict], name: str) -> list[float]:
    """The mean of ``name`` over each fifth of ``records`` (the episode metrics only where episodes ended)."""
    values = []
    for part in np.array_split(np.arange(len(records)), PARTS):
        chosen = [records[index] for index in part
                  if name == "entropy" or records[index].get("episodes_done", 1) > 0]
        values.append(float(np.mean([record[name] for record in chosen])) if chosen else float("nan"))
    return values


def held_out_returns(tables: list[Path]) -> tuple[dict, float | None]:
    """({(run name, seed directory name): camera return}, the fixed camera's camera return) of
    ``experiments.cpu_preset`` tables; tables with another fixed-camera return (other episodes) are refused."""
    returns, fixed = {}, set()
    for table in tables:
        for row in json.loads(table.read_text())["results"]:
            if "training_seed" in row:
                returns[(row["run"], row["training_seed"])] = float(row["camera_return"])
            elif row["agent"].endswith("+fixed"):
                fixed.add(round(float(row["camera_return"]), 3))
    if len(fixed) > 1:
        raise ValueError(f"the tables' fixed cameras differ ({sorted(fixed)}): they were played on other episodes")
    return returns, (fixed.pop() if fixed else None)


_PLAYERS: dict = {}  # (the seed's agent and network settings, episodes) -> _player's result


def _player(directory: Path, num_episodes: int):
    """(play(camera weights) -> (relative headings, live) per episode and step, heading count, heading step in
    degrees), compiled once for every seed that shares the agent and network settings (the weights are its
    argument)."""
    import jax
    import jax.numpy as jnp

    from jaxcam.agents import load_agent
    from jaxcam.episodes import subset
    from jaxcam.evaluate import Evaluator, agent_step, episode_set_for, start_episode
    from jaxcam.kinematics import relative_camera_heading
    from jaxcam.scenario import ScenarioConfig

    saved = json.loads((directory / "config.json").read_text())
    key = (json.dumps(saved.get("network")), json.dumps(saved.get("train", {}).get("agents")),
           saved.get("train", {}).get("agent"), num_episodes)
    if key in _PLAYERS:
        return _PLAYERS[key]
    episode_set = subset(episode_set_for("houseexpo", "test", 3), num_episodes)
    evaluator = Evaluator(load_agent(directory), ScenarioConfig(family="houseexpo", split="test"), episode_set,
                          progress=False)
    wrapped, camera, params = evaluator.wrapped, evaluator.camera, evaluator.bucket_params[0]
    world = wrapped.config.core.world
    count = world.heading_count

    def episode(index, key, camera_params):
        observation, state, camera_state, run_key = start_episode(wrapped, camera, params, index, key)

        def body(carry, step_key):
            observation, state, camera_state, done = carry
            observation, state, camera_state, _, terminated, truncated, _ = agent_step(
                wrapped, camera, params, camera_params, observation, state, camera_state, step_key)
            return ((observation, state, camera_state, done | terminated | truncated),
                    (relative_camera_heading(state.env.pose, world), ~done))

        carry = (observation, state, camera_state, jnp.bool_(False))
        return jax.lax.scan(body, carry, jax.random.split(run_key, HEADING_STEPS))[1]

    indices = jnp.arange(num_episodes)
    keys = jax.vmap(lambda index: jax.random.fold_in(jax.random.PRNGKey(0), index))(indices)
    play = jax.jit(lambda camera_params: jax.vmap(episode, in_axes=(0, 0, None))(indices, keys, camera_params))
    _PLAYERS[key] = (play, count, world.heading_step_degrees)
    return _PLAYERS[key]


def relative_headings(directory: Path, num_episodes: int) -> np.ndarray:
    """float[heading_count]: the share of the live steps of the first ``num_episodes`` houseexpo test episodes
    (evaluation seed 0) on which the seed's camera pointed k headings left of the body (k = 0 straight ahead)."""
    from jaxcam.agents import load_agent

    play, count, heading_step_degrees = _player(directory, num_episodes)
    relative, live = play(load_agent(directory).camera(heading_step_degrees).params)
    values = np.asarray(relative)[np.asarray(live)]
    return np.bincount(values, minlength=count) / max(1, values.size)


def seed_rows(run: Path, returns: dict, heading_episodes: int = 0) -> list[dict]:
    """One row per training seed of ``run`` (``returns``: ``held_out_returns``)."""
    rows = []
    for directory in seed_directories(run):
        records = read_metrics(directory)
        if not records:
            raise ValueError(f"{directory} has no training metrics (metrics.jsonl); pass a run directory of "
                             "python -m jaxcam.train")
        row = {"run": run.name, "seed": directory.name, "updates": len(records),
               "held_out_return": returns.get((run.name, directory.name))}
        for name, _ in COLUMNS:
            row[name] = by_fifths(records, name)
        if heading_episodes and (directory / "policy.npz").exists():
            row["relative_headings"] = relative_headings(directory, heading_episodes).tolist()
        rows.append(row)
    return rows


def heading_lines(rows: list[dict], heading_episodes: int) -> list[str]:
    """The table of where each played seed's camera pointed relative to the body."""
    played = [row for row in rows if "relative_headings" in row]
    if not played:
        return []
    count = len(played[0]["relative_headings"])
    degrees = 360 // count
    # Signed headings, right of the body negative, from right round to the back.
    signed = sorted(range(count), key=lambda k: k - count if k > count // 2 else k)
    names = [f"{(k - count if k > count // 2 else k) * degrees:+d}" for k in signed]
    lines = ["", f"Where the camera pointed relative to the body (degrees, left positive), % of the live steps of the "
             f"first {heading_episodes} houseexpo test episodes (evaluation seed 0, actions sampled):", "",
             "| run | seed | " + " | ".join(names) + " |", "|---|---|" + "---|" * count]
    for row in played:
        shares = row["relative_headings"]
        lines.append(f"| {row['run']} | {row['seed']} | " + " | ".join(f"{shares[k] * 100:.0f}" for k in signed) + " |")
    return lines


def markdown(rows: list[dict], command: str, fixed_return: float | None, heading_episodes: int = 0) -> str:
    def cells(values, scale=1.0, digits=2):
        return " / ".join("-" if np.isnan(value) else f"{value * scale:.{digits}f}" for value in values)

    lines = ["# Each training start, by fifths of its run", "", f"Command: `{command}`", "",
             "| run | seed | updates | entropy | motor use (%) | training camera return | held-out camera return |",
             "|---|---|---|---|---|---|---|"]
    for row in rows:
        held_out = "-" if row["held_out_return"] is None else f"{row['held_out_return']:.1f}"
        lines.append(f"| {row['run']} | {row['seed']} | {row['updates']} | {cells(row['entropy'])} | "
                     f"{cells(row['motor_use'], 100.0, 1)} | {cells(row['episode_return'], digits=0)} | {held_out} |")
    lines += ["", "Each cell of the three middle columns is five means, one per fifth of the seed's updates (the "
              "entropy over every update, the motor use and the camera return over the training episodes that "
              "ended). The held-out camera return is the seed's row of the `--tables`, 200 houseexpo test episodes x 2 "
              f"evaluation seeds; the fixed camera's on the same episodes: "
              f"{'-' if fixed_return is None else f'{fixed_return:.1f}'}."]
    lines += heading_lines(rows, heading_episodes)
    return "\n".join(lines) + "\n"


def figure(runs: list[Path], rows: list[dict], path: Path, fixed_return: float | None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    played = {(row["run"], row["seed"]): row["relative_headings"] for row in rows if "relative_headings" in row}
    figure, axes = plt.subplots(1, 3 if played else 2, figsize=(16 if played else 11, 3.8))
    held_out = {(row["run"], row["seed"]): row["held_out_return"] for row in rows}
    for run_index, run in enumerate(runs):
        colour = f"C{run_index}"
        for directory in seed_directories(run):
            records = read_metrics(directory)
            frames = np.asarray([record["frames"] for record in records], np.float64) / 1e3
            value = held_out[(run.name, directory.name)]
            style = "-" if value is not None and fixed_return is not None and value >= fixed_return else "--"
            label = f"{run.name} {directory.name} (held out {'-' if value is None else f'{value:.0f}'})"
            entropy = np.asarray([record["entropy"] for record in records])
            axes[0].plot(frames, entropy, color=colour, linestyle=style, label=label)
            ended = [record for record in records if record.get("episodes_done", 1) > 0]
            motor = np.asarray([record["motor_use"] for record in ended]) * 100.0
            window = min(5, len(motor))
            smoothed = np.convolve(motor, np.ones(window) / window, mode="valid") if window else motor
            ended_frames = np.asarray([record["frames"] for record in ended], np.float64)[window - 1:] / 1e3
            axes[1].plot(ended_frames, smoothed, color=colour, linestyle=style)
            shares = played.get((run.name, directory.name))
            if shares is not None:
                count = len(shares)
                signed = sorted(range(count), key=lambda k: k - count if k > count // 2 else k)
                degrees = [(k - count if k > count // 2 else k) * 360 // count for k in signed]
                axes[2].plot(degrees, [shares[k] * 100.0 for k in signed], color=colour, linestyle=style, marker=".")
    axes[0].set_title("policy entropy (nats) per update")
    axes[1].set_title("motor use of the training episodes (%, mean of 5)")
    for axis in axes[:2]:
        axis.set_xlabel("frames per seed (thousands)")
    if played:
        axes[2].set_title("camera heading relative to the body (% of live test steps)")
        axes[2].set_xlabel("degrees, left positive")
    for axis in axes:
        axis.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fixed = "-" if fixed_return is None else f"{fixed_return:.0f}"
    figure.suptitle(f"each training start: solid where the held-out camera return reaches the fixed camera's "
                    f"({fixed}), dashed below")
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", nargs="+", required=True, help="run directories (RUN/seed-<s> for each seed)")
    parser.add_argument("--out", required=True, help="OUT.md and OUT.png are written")
    parser.add_argument("--heading-episodes", type=int, default=0,
                        help="play each seed that holds its policy on this many houseexpo test episodes and tabulate "
                             "its camera's heading relative to the body (default 0: off)")
    parser.add_argument("--tables", nargs="*", default=[],
                        help="experiments.cpu_preset JSON tables holding the seeds' held-out rows and the fixed camera")
    arguments = parser.parse_args(argv)
    runs = [Path(run) for run in arguments.runs]
    tables = [Path(table) for table in arguments.tables]
    missing = [str(run) for run in runs if not run.is_dir()] + [str(table) for table in tables if not table.is_file()]
    if missing:
        print(f"error: no such run directory or table: {', '.join(missing)}; pass directories of python -m "
              "jaxcam.train and JSON files of python -m experiments.cpu_preset", file=sys.stderr)
        return 2
    try:
        returns, fixed_return = held_out_returns(tables)
        rows = [row for run in runs for row in seed_rows(run, returns, arguments.heading_episodes)]
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    out = Path(arguments.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    command = "python -m experiments.training_starts " + " ".join(argv if argv is not None else sys.argv[1:])
    out.with_suffix(".md").write_text(markdown(rows, command, fixed_return, arguments.heading_episodes))
    figure(runs, rows, out.with_suffix(".png"), fixed_return)
    print(f"written to {out.with_suffix('.md')} and .png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
