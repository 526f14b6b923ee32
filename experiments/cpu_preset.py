"""The CPU preset's learned camera beside the rule cameras (issue 24): does EXPO beat the fixed camera?

Command (the runs, then this table; on two CPU cores each run takes about 30 minutes)::

    python -m jaxcam.train --preset cpu --out runs/expo-cpu
    python -m jaxcam.train --preset cpu --normalize-advantages --out runs/expo-cpu-normalized
    python -m experiments.cpu_preset --runs runs/expo-cpu runs/expo-cpu-normalized --out experiments/results/expo_cpu

Plays every training seed of each run (``RUN/seed-<s>``, a several-seed run of ``python -m jaxcam.train``)
and the rule cameras (``--cameras``, default fixed, heuristic, spin) on top of the planner the runs trained
with (its masks and stride, read from the first run's config) on the first ``--num-episodes`` houseexpo test
episodes. Each learned seed is played under every ``--seeds`` (its camera samples); the rule cameras under
``--rule-seeds`` (default 0: these planners and cameras use no randomness, so another seed repeats the same
episodes; the test suite checks that a rule row's std over seeds is 0). A run's row is the mean and std over
its training seeds of each seed's mean over the evaluation seeds. Writes:

- ``OUT.md`` / ``OUT.json``: camera return (paper Eq. 1, the reward EXPO maximises), SPL, success and motor
  use per row, each learned seed's own row, and whether the learned camera beat the fixed one;
- ``OUT.png``: the learning curves, camera return and motor use against frames, one line per seed;
- ``OUT_runs/NAME/``: each run's config and metrics (the evidence the picture is drawn from).

``--resume`` keeps the rows already in ``OUT.json`` (the evaluation of one run is about 20 minutes here), and
``--rows-from`` those of other tables, so that two processes can each score one run on one core and a last
call puts the table together.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np

from jaxcam import checkpoint
from jaxcam.agents import AgentPolicy, load_agent
from jaxcam.episodes import subset
from jaxcam.evaluate import Evaluator, episode_set_for, found_rule_note
from jaxcam.scenario import ScenarioConfig
from jaxcam.training import TrainConfig, saved_train_fields
from jaxcam.training.presets import shortest_command

METRICS = ("camera_return", "spl", "success", "motor_use")
LABELS = {"camera_return": "camera return", "spl": "SPL", "success": "success", "motor_use": "motor use"}


def seed_directories(run: Path) -> list[Path]:
    """The per-seed run directories of a several-seed run (a single-seed run is its own)."""
    directories = sorted(run.glob("seed-*"), key=lambda path: int(path.name.split("-")[1]))
    return directories or [run]


def evaluate_run(run: Path, scenario: ScenarioConfig, episode_set, seeds, num_buckets: int, progress: bool) -> list:
    """One summary per training seed of ``run``, its camera played on ``episode_set`` under ``seeds``; the
    seeds share one compiled sweep (their weights are its arguments)."""
    directories = seed_directories(run)
    players = [load_agent(directory) for directory in directories]
    evaluator = Evaluator(players[0], scenario, episode_set, batch_size=len(seeds) * episode_set.num_episodes,
                          progress=progress, num_buckets=num_buckets)
    summaries = []
    for directory, player in zip(directories, players, strict=True):
        summary = evaluator(seeds, camera_params=player.policy.params)
        summary.update(agent=f"{player.agent.name} ({run.name}/{directory.name})", run=run.name,
                       training_seed=directory.name, checkpoint=str(directory))
        summaries.append(summary)
        print(f"{summary['agent']}: " + ", ".join(f"{LABELS[m]} {summary[m]:.1f}" for m in METRICS), flush=True)
    return summaries


def run_command(run: Path) -> str:
    """The command that trained ``run`` (from its config.json; ``--preset cpu`` and what differs from it)."""
    fields = saved_train_fields(json.loads((run / "config.json").read_text()))
    values = {name: tuple(value) if isinstance(value, list) else value for name, value in fields.items()}
    try:
        return shortest_command(TrainConfig.flat(**values))
    except TypeError:  # a field this version does not know
        return f"see {run}/config.json"


def run_row(run: str, seed_rows: list[dict]) -> dict:
    """Mean and std over the training seeds of each seed's mean over its evaluation seeds."""
    row = {"agent": f"EXPO ({run}, {len(seed_rows)} training seeds)", "run": run, "training_seeds": len(seed_rows)}
    for metric in METRICS:
        values = np.asarray([summary[metric] for summary in seed_rows])
        row[metric], row[f"{metric}_std"] = float(values.mean()), float(values.std())
    return row


def verdict(row: dict, fixed: dict) -> str:
    """'held' when the mean over training seeds is above the fixed camera's, in camera return and in SPL."""
    above = [metric for metric in ("camera_return", "spl") if row[metric] > fixed[metric]]
    if len(above) == 2:
        return "held"
    return "not held" if not above else f"held in {LABELS[above[0]]} only"


def markdown(rules: list[dict], runs: dict[str, list[dict]], rule_seeds, seeds, command: str,
             commands: dict[str, str] | None = None) -> str:
    first = rules[0]
    lines = [f"houseexpo/test, {first['num_goals']}-ON, the first {first['num_episodes']} episodes (set "
             f"{first['episode_set']}), {first['num_steps']} steps, occant planner as the runs trained it; learned "
             f"cameras x evaluation seeds {list(seeds)}, rule cameras x seeds {list(rule_seeds)} (deterministic); "
             f"{first.get('device', '?')}{found_rule_note(first)}.", "", f"Command: `{command}`", "",
             "| camera | camera return | SPL | success | motor use | beats fixed (return and SPL) |",
             "|---|---|---|---|---|---|"]
    fixed = next((rule for rule in rules if rule["agent"].endswith("+fixed")), None)

    def cells(row):
        return " | ".join(f"{row[m]:.1f} ± {row[m + '_std']:.1f}" for m in METRICS)

    for rule in rules:
        lines.append(f"| {rule['agent']} | {cells(rule)} | - |")
    for run, seed_rows in runs.items():
        row = run_row(run, seed_rows)
        lines.append(f"| **{row['agent']}** | {cells(row)} | {verdict(row, fixed) if fixed else '-'} |")
    if commands:
        lines += ["", "Each run's command:", ""] + [f"- {run}: `{command}`" for run, command in commands.items()]
    lines += ["", "Each training seed (± over its evaluation seeds):", "",
              "| run / seed | camera return | SPL | success | motor use |", "|---|---|---|---|---|"]
    for seed_rows in runs.values():
        for summary in seed_rows:
            lines.append(f"| {summary['run']}/{summary['training_seed']} | {cells(summary)} |")
    return "\n".join(lines) + "\n"


def read_metrics(directory: Path) -> list[dict]:
    path = directory / "metrics.jsonl"
    return [record for record in map(json.loads, path.read_text().splitlines()) if "eval" not in record]


def curves_figure(runs: list[Path], path: Path, smoothing: int = 3) -> Path:
    """Camera return per episode and motor use against frames, one line per training seed, a colour per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for run_index, run in enumerate(runs):
        colour = f"C{run_index}"
        for seed_index, directory in enumerate(seed_directories(run)):
            records = [r for r in read_metrics(directory) if r.get("episodes_done", 1) > 0]
            frames = np.asarray([r["frames"] for r in records], np.float64) / 1e3
            for axis, (name, scale) in zip(axes, (("episode_return", 1.0), ("motor_use", 100.0)), strict=True):
                values = np.asarray([r[name] for r in records], np.float64) * scale
                x = frames
                if len(values) >= smoothing:
                    values = np.convolve(values, np.ones(smoothing) / smoothing, mode="valid")
                    x = frames[smoothing - 1:]
                axis.plot(x, values, color=colour, alpha=0.85, linestyle=("-", "--", ":", "-.")[seed_index % 4],
                          label=f"{run.name} {directory.name}")
    axes[0].set_title("camera return per training episode")
    axes[1].set_title("camera-motor use (%)")
    for axis in axes:
        axis.set_xlabel("frames per seed (thousands)")
        axis.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    figure.suptitle(f"learning curves (episodes ending in training rollouts, mean of {smoothing} records)")
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def copy_run_files(run: Path, destination: Path) -> None:
    """The run's small files (config, metrics, final tables; no weights) into ``destination``."""
    for source in [run, *seed_directories(run)]:
        target = destination / source.relative_to(run)
        target.mkdir(parents=True, exist_ok=True)
        for name in ("config.json", "metrics.jsonl"):
            if (source / name).exists():
                shutil.copy2(source / name, target / name)
        for final in source.glob("final_*"):
            shutil.copy2(final, target / final.name)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m experiments.cpu_preset", description=__doc__.split("\n")[0])
    parser.add_argument("--runs", nargs="+", required=True, help="run directories of python -m jaxcam.train")
    parser.add_argument("--cameras", nargs="*", default=["fixed", "heuristic", "spin"],
                        help="rule cameras beside the learned ones (none: the runs' rows only)")
    parser.add_argument("--num-episodes", type=int, default=200)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1], help="evaluation seeds of the learned cameras")
    parser.add_argument("--rule-seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--out", default="experiments/results/expo_cpu")
    parser.add_argument("--resume", action="store_true", help="keep the rows already in OUT.json")
    parser.add_argument("--rows-from", nargs="*", default=[], metavar="JSON",
                        help="keep the rows of these tables too (another process's --out, e.g. one run each)")
    parser.add_argument("--no-progress", action="store_true")
    arguments = parser.parse_args(argv)
    command = "python -m experiments.cpu_preset " + " ".join(sys.argv[1:] if argv is None else argv)
    runs = [Path(run) for run in arguments.runs]
    for run in runs:
        if not (seed_directories(run)[0] / "policy.npz").exists():
            print(f"error: {run} holds no trained policy; train it first (python -m jaxcam.train --preset cpu --out "
                  f"{run})", file=sys.stderr)
            return 2
    out = Path(arguments.out)
    kept = [Path(path) for path in arguments.rows_from]
    if arguments.resume and out.with_suffix(".json").exists():
        kept.append(out.with_suffix(".json"))
    done = {row["agent"]: row for path in kept for row in json.loads(path.read_text())["results"]}
    trained = load_agent(seed_directories(runs[0])[0])
    saved = json.loads((runs[0] / "config.json").read_text())["train"]
    scenario = ScenarioConfig(family="houseexpo", split="test", num_goals=trained.num_goals or 3,
                              found_rule=saved.get("scenario", {}).get("found_rule"))
    num_buckets = saved.get("num_buckets", 1)
    episode_set = subset(episode_set_for("houseexpo", "test", scenario.num_goals), arguments.num_episodes)
    progress = not arguments.no_progress
    results: list[dict] = []

    def save(rules, by_run):
        checkpoint.write_text(out.with_suffix(".json"), json.dumps({"command": command, "results": results}, indent=1))
        if rules:
            checkpoint.write_text(out.with_suffix(".md"), markdown(rules, by_run, arguments.rule_seeds, arguments.seeds,
                                                                   command, commands))

    commands = {run.name: run_command(run) for run in runs}
    rules = []
    for camera in arguments.cameras:
        name = f"{trained.agent.navigation}+{camera}"
        if name not in done:
            player = AgentPolicy.of(name, planner=trained.planner)
            done[name] = Evaluator(player, scenario, episode_set, batch_size=len(arguments.rule_seeds)
                                   * episode_set.num_episodes, progress=progress, num_buckets=num_buckets)(
                                       tuple(arguments.rule_seeds))
            print(f"{name}: " + ", ".join(f"{LABELS[m]} {done[name][m]:.1f}" for m in METRICS), flush=True)
        rules.append(done[name])
        results.append(done[name])
        save(rules, {})
    by_run = {}
    for run in runs:
        names = [f"{trained.agent.name} ({run.name}/{directory.name})" for directory in seed_directories(run)]
        if all(name in done for name in names):
            seed_rows = [done[name] for name in names]
        else:
            seed_rows = evaluate_run(run, scenario, episode_set, tuple(arguments.seeds), num_buckets, progress)
        by_run[run.name] = seed_rows
        results.extend(seed_rows)
        save(rules, by_run)
        copy_run_files(run, Path(f"{out}_runs") / run.name)
    curves_figure(runs, out.with_suffix(".png"))
    if rules:
        print(markdown(rules, by_run, arguments.rule_seeds, arguments.seeds, command, commands))
    print(f"written to {out}.json, .png{' and .md' if rules else ''}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
