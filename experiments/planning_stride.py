"""What a coarser planning grid does to the planner agents (``AgentConfig.planning_stride``, issue 15).

The planner's wavefront is most of its step; at stride 2 it runs on 4x fewer cells. This scores
the same agents on the same test episodes (the first ``--num-episodes`` of the shipped set, one
evaluation seed) at each stride and writes SPL, success, progress and the evaluation's wall time per
agent and stride, with the difference to stride 1 and its paired standard error over episodes.

Command (2 CPU cores, 3 buckets: about 5 minutes an agent and stride at 48 houseexpo episodes)::

    python -m experiments.planning_stride --out experiments/results/planning_stride_houseexpo
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from jaxcam.agents import AgentPolicy
from jaxcam.config import AgentConfig
from jaxcam.episodes import subset
from jaxcam.evaluate import Evaluator, episode_set_for
from jaxcam.scenario import ScenarioConfig

METRICS = ("spl", "success", "progress")


def score(agent_name: str, stride: int, family: str, num_episodes: int, num_goals: int, num_buckets: int,
          batch_size: int) -> dict:
    """Per-episode metrics (x 100) of one agent at one planning stride, and the wall time."""
    episode_set = episode_set_for(family, "test", num_goals)
    episode_set = subset(episode_set, min(num_episodes, episode_set.num_episodes))
    agent = AgentPolicy.of(agent_name, planner=AgentConfig(planning_stride=stride))
    evaluator = Evaluator(agent, ScenarioConfig(family=family, split="test", num_goals=num_goals), episode_set,
                          batch_size=batch_size, progress=False, num_buckets=num_buckets)
    start = time.perf_counter()
    summary = evaluator((0,))
    seconds = time.perf_counter() - start
    per_episode = {metric: (np.asarray(summary["per_episode"][metric]) * 100.0).tolist() for metric in METRICS}
    return {"agent": agent_name, "stride": stride, "seconds": seconds, "per_episode": per_episode,
            **{metric: float(np.mean(values)) for metric, values in per_episode.items()}}


def paired(rows: list[dict]) -> list[dict]:
    """Each row with its difference to the same agent at stride 1 and the paired standard error."""
    base = {row["agent"]: row for row in rows if row["stride"] == 1}
    for row in rows:
        reference = base.get(row["agent"])
        for metric in METRICS:
            if reference is None or row["stride"] == 1:
                row[f"{metric}_change"] = row[f"{metric}_error"] = None
                continue
            difference = np.asarray(row["per_episode"][metric]) - np.asarray(reference["per_episode"][metric])
            row[f"{metric}_change"] = float(difference.mean())
            row[f"{metric}_error"] = float(difference.std(ddof=1) / math.sqrt(difference.size))
    return rows


def markdown(rows: list[dict], command: str, num_episodes: int, family: str) -> str:
    lines = [f"Command: `{command}`", "",
             f"{family} test, first {num_episodes} episodes, evaluation seed 0; change: against stride 1 on the same "
             "episodes, +- its paired standard error. Seconds: the evaluation's wall time with compilation.", "",
             "| agent | planning stride | SPL | success | progress | SPL change | success change | seconds |",
             "|---|---|---|---|---|---|---|---|"]

    def change(row, metric):
        value = row[f"{metric}_change"]
        return "-" if value is None else f"{value:+.1f} +- {row[f'{metric}_error']:.1f}"

    for row in rows:
        lines.append(f"| {row['agent']} | {row['stride']} | {row['spl']:.1f} | {row['success']:.1f} | "
                     f"{row['progress']:.1f} | {change(row, 'spl')} | {change(row, 'success')} | "
                     f"{row['seconds']:.0f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--agents", nargs="+", default=["occant+fixed", "occant+heuristic"])
    parser.add_argument("--strides", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--family", default="houseexpo")
    parser.add_argument("--num-episodes", type=int, default=48)
    parser.add_argument("--num-goals", type=int, default=3)
    parser.add_argument("--num-buckets", type=int, default=3)
    parser.add_argument("--batch-size", type=int, default=48)
    parser.add_argument("--out", required=True, help="writes OUT.md and OUT.json")
    arguments = parser.parse_args(argv)
    if any(stride not in (1, 2) for stride in arguments.strides):
        print("error: --strides takes 1 and 2 (AgentConfig.planning_stride)", file=sys.stderr)
        return 2
    command = "python -m experiments.planning_stride " + " ".join(sys.argv[1:] if argv is None else argv)
    rows = []
    out = Path(arguments.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for agent in arguments.agents:
        for stride in sorted(arguments.strides):
            rows.append(score(agent, stride, arguments.family, arguments.num_episodes, arguments.num_goals,
                              arguments.num_buckets, arguments.batch_size))
            print(f"{agent} stride {stride}: SPL {rows[-1]['spl']:.1f} success {rows[-1]['success']:.1f} "
                  f"({rows[-1]['seconds']:.0f} s)", flush=True)
            paired(rows)  # written as it goes
            out.with_suffix(".md").write_text(markdown(rows, command, arguments.num_episodes, arguments.family))
            out.with_suffix(".json").write_text(json.dumps(rows, indent=1))
    print(f"written to {out.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
