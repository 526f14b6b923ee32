"""The planner agents with the incremental planner against the exact one, on the same episodes (issue 27).

``AgentConfig.planner = "incremental"`` derives the planner's masks only where the map changed and
plans on the 2x coarser planning grid (``planning_stride = 2``); the reference is today's exact planner
on the map's cells (``planner = "exact"``, ``planning_stride = 1``). This scores both on the same test
episodes (the first ``--num-episodes`` of the shipped set, one evaluation seed: the rule cameras and
the planners are deterministic) and writes SPL, success, progress and the evaluation's wall time per
agent and planner, with the difference to the reference and its paired standard error over episodes.

Command (2 CPU cores, 3 buckets: 5-20 minutes an agent and planner at 200 houseexpo episodes; ``exact:2``
shows that the incremental planner's plans are the exact planner's at the same stride)::

    python -m experiments.step_cost --planners exact:1 incremental:2 exact:2 --resume \
        --out experiments/results/step_cost_houseexpo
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
from jaxcam.config import PLANNERS, AgentConfig
from jaxcam.episodes import subset
from jaxcam.evaluate import Evaluator, episode_set_for
from jaxcam.scenario import ScenarioConfig

METRICS = ("spl", "success", "progress")
REFERENCE = "exact:1"


def parse_planner(text: str) -> AgentConfig:
    """``"incremental:2"`` -> AgentConfig(planner="incremental", planning_stride=2)."""
    planner, _, stride = text.partition(":")
    if planner not in PLANNERS or stride not in ("1", "2"):
        raise ValueError(f"a planner is PLANNER:STRIDE with PLANNER in {PLANNERS} and STRIDE 1 or 2, got {text!r}")
    return AgentConfig(planner=planner, planning_stride=int(stride))


def score(agent_name: str, planner: str, family: str, num_episodes: int, num_goals: int, num_buckets: int,
          batch_size: int) -> dict:
    """Per-episode metrics (x 100) of one agent with one planner, and the wall time."""
    episode_set = episode_set_for(family, "test", num_goals)
    episode_set = subset(episode_set, min(num_episodes, episode_set.num_episodes))
    evaluator = Evaluator(AgentPolicy.of(agent_name, parse_planner(planner)),
                          ScenarioConfig(family=family, split="test", num_goals=num_goals), episode_set,
                          batch_size=batch_size, progress=False, num_buckets=num_buckets)
    start = time.perf_counter()
    summary = evaluator((0,))
    seconds = time.perf_counter() - start
    per_episode = {metric: (np.asarray(summary["per_episode"][metric]) * 100.0).tolist() for metric in METRICS}
    return {"agent": agent_name, "planner": planner, "found_rule": summary["found_rule"], "seconds": seconds,
            "per_episode": per_episode,
            **{metric: float(np.mean(values)) for metric, values in per_episode.items()}}


def paired(rows: list[dict]) -> list[dict]:
    """Each row with its difference to the same agent's reference planner and the paired standard error."""
    base = {row["agent"]: row for row in rows if row["planner"] == REFERENCE}
    for row in rows:
        reference = base.get(row["agent"])
        for metric in METRICS:
            if reference is None or row["planner"] == REFERENCE:
                row[f"{metric}_change"] = row[f"{metric}_error"] = None
                continue
            difference = np.asarray(row["per_episode"][metric]) - np.asarray(reference["per_episode"][metric])
            row[f"{metric}_change"] = float(difference.mean())
            row[f"{metric}_error"] = float(difference.std(ddof=1) / math.sqrt(difference.size))
            row["identical_episodes"] = identical(row, reference)
    # The incremental planner against the exact one at the same stride: same masks, same plans.
    by_key = {(row["agent"], row["planner"]): row for row in rows}
    for row in rows:
        planner, _, stride = row["planner"].partition(":")
        twin = by_key.get((row["agent"], f"exact:{stride}"))
        row["identical_to_exact"] = identical(row, twin) if planner == "incremental" and twin else None
    return rows


def identical(row: dict, other: dict) -> int:
    """Episodes whose SPL, success and progress are equal in two rows."""
    return int(np.sum(np.all([np.asarray(row["per_episode"][name]) == np.asarray(other["per_episode"][name])
                              for name in METRICS], axis=0)))


def markdown(rows: list[dict], command: str, num_episodes: int, family: str) -> str:
    rules = sorted({row.get("found_rule", "oracle") for row in rows})
    lines = [f"Command: `{command}`", "",
             f"{family} test, first {num_episodes} episodes, evaluation seed 0, FOUND called by the "
             f"{' / '.join(rules)} rule; planner PLANNER:STRIDE "
             f"(AgentConfig.planner, planning_stride); change: against {REFERENCE} (today's exact planner) on the "
             "same episodes, +- its paired standard error; same: episodes whose SPL, success and progress are "
             "equal. Seconds: the evaluation's wall time with compilation (a loaded 2-core CPU: compare only "
             "within one run).", "",
             "| agent | planner | SPL | success | progress | SPL change | success change | same | same as exact at "
             "its stride | seconds |",
             "|---|---|---|---|---|---|---|---|---|---|"]

    def change(row, metric):
        value = row[f"{metric}_change"]
        return "-" if value is None else f"{value:+.1f} +- {row[f'{metric}_error']:.1f}"

    for row in rows:
        same, twin = row.get("identical_episodes"), row.get("identical_to_exact")
        lines.append(f"| {row['agent']} | {row['planner']} | {row['spl']:.1f} | {row['success']:.1f} | "
                     f"{row['progress']:.1f} | {change(row, 'spl')} | {change(row, 'success')} | "
                     f"{'-' if same is None else same} | {'-' if twin is None else twin} | {row['seconds']:.0f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--agents", nargs="+",
                        default=["occant+fixed", "occant+heuristic", "fbe+fixed", "fbe+heuristic"])
    parser.add_argument("--planners", nargs="+", default=[REFERENCE, "incremental:2"],
                        help=f"PLANNER:STRIDE values; {REFERENCE} (the reference) is scored first when listed")
    parser.add_argument("--family", default="houseexpo")
    parser.add_argument("--num-episodes", type=int, default=200)
    parser.add_argument("--num-goals", type=int, default=3)
    parser.add_argument("--num-buckets", type=int, default=3)
    parser.add_argument("--batch-size", type=int, default=200)
    parser.add_argument("--out", required=True, help="writes OUT.md and OUT.json")
    parser.add_argument("--resume", action="store_true", help="keep the rows already in OUT.json, score the rest")
    arguments = parser.parse_args(argv)
    try:
        for planner in arguments.planners:
            parse_planner(planner)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    command = "python -m experiments.step_cost " + " ".join(sys.argv[1:] if argv is None else argv)
    planners = sorted(arguments.planners, key=lambda planner: planner != REFERENCE)
    out = Path(arguments.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    rows = json.loads(out.with_suffix(".json").read_text()) if arguments.resume and out.with_suffix(
        ".json").exists() else []
    done = {(row["agent"], row["planner"]) for row in rows}
    for agent in arguments.agents:
        for planner in planners:
            if (agent, planner) in done:
                continue
            rows.append(score(agent, planner, arguments.family, arguments.num_episodes, arguments.num_goals,
                              arguments.num_buckets, arguments.batch_size))
            print(f"{agent} {planner}: SPL {rows[-1]['spl']:.1f} success {rows[-1]['success']:.1f} "
                  f"({rows[-1]['seconds']:.0f} s)", flush=True)
            paired(rows)  # written as it goes
            out.with_suffix(".md").write_text(markdown(rows, command, arguments.num_episodes, arguments.family))
            out.with_suffix(".json").write_text(json.dumps(rows, indent=1))
    print(f"written to {out.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
