"""Headroom: what a camera adds over the fixed one, against the size of the scene.

Usage (after ``experiments.planner_table`` has written a table with per-episode results)::

    python -m experiments.headroom --table experiments/results/table3_houseexpo_per_episode.json \\
        --out experiments/results/headroom_houseexpo

Reads an evaluation JSON (``jaxcam.evaluate`` / ``experiments.planner_table``; summaries made since
they keep ``per_episode``), finds each episode's scene in the shipped episode set and its
navigable area in the scene bank, cuts the episodes into ``--bins`` bins of equal count by that
area, and tabulates per bin each agent's SPL and success and its gain over the ``--baseline``
agent (default: the same planner with the fixed camera). Writes OUT.md and OUT.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from jaxcam.config import WorldConfig
from jaxcam.evaluate import episode_set_for, found_rule_note
from jaxcam.registry import load_scenes


def episode_areas(family: str, split: str, num_goals: int, num_episodes: int) -> np.ndarray:
    """float[E]: navigable m^2 of each episode's scene (the first ``num_episodes`` of the shipped set)."""
    episode_set = episode_set_for(family, split, num_goals)
    world = WorldConfig()
    scenes = load_scenes(family, split, len(episode_set.scene_names), world=world)
    scene_area = np.asarray(scenes.navigable).reshape(len(scenes.names), -1).sum(axis=1) * scenes.cell_size**2
    return scene_area[np.asarray(episode_set.scene_index)[:num_episodes]]


def headroom_table(summaries: list[dict], areas: np.ndarray, bins: int, baseline_of) -> dict:
    """{"edges": [...], "rows": [{agent, bin, episodes, spl, success, spl_gain, success_gain}]}; per bin
    means over the bin's episodes of each agent's per-episode results (means over evaluation seeds)."""
    edges = np.quantile(areas, np.linspace(0.0, 1.0, bins + 1))
    which = np.clip(np.searchsorted(edges, areas, side="right") - 1, 0, bins - 1)
    by_name = {summary["agent"]: summary for summary in summaries}
    rows = []
    for summary in summaries:
        baseline = by_name.get(baseline_of(summary["agent"]))
        for index in range(bins):
            mask = which == index
            row = {"agent": summary["agent"], "bin": index, "area_low": float(edges[index]),
                   "area_high": float(edges[index + 1]), "episodes": int(mask.sum())}
            for metric in ("spl", "success"):
                values = np.asarray(summary["per_episode"][metric])[mask] * 100.0
                row[metric] = float(values.mean())
                if baseline is not None:
                    row[f"{metric}_gain"] = row[metric] - float(np.asarray(baseline["per_episode"][metric])[mask].mean()
                                                                * 100.0)
            rows.append(row)
    return {"edges": edges.tolist(), "rows": rows}


def markdown(table: dict, baseline_text: str) -> str:
    lines = [f"| agent | navigable m^2 | episodes | SPL | success | SPL gain over {baseline_text} | success gain |",
             "|---|---|---|---|---|---|---|"]
    for row in table["rows"]:
        gain = f"{row['spl_gain']:+.1f}" if "spl_gain" in row else "-"
        success_gain = f"{row['success_gain']:+.1f}" if "success_gain" in row else "-"
        lines.append(f"| {row['agent']} | {row['area_low']:.0f}-{row['area_high']:.0f} | {row['episodes']} | "
                     f"{row['spl']:.1f} | {row['success']:.1f} | {gain} | {success_gain} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--table", required=True, help="an evaluation JSON with per-episode results")
    parser.add_argument("--bins", type=int, default=4, help="area bins of equal episode count (default 4)")
    parser.add_argument("--baseline", default="fixed", help="camera whose rows the gains are measured against")
    parser.add_argument("--out", required=True)
    arguments = parser.parse_args(argv)
    command = "python -m experiments.headroom " + " ".join(sys.argv[1:] if argv is None else argv)
    summaries = [s for s in json.loads(Path(arguments.table).read_text())["results"] if "per_episode" in s]
    if not summaries:
        print(f"error: {arguments.table} has no per-episode results; remake it with python -m "
              "experiments.planner_table (summaries keep per_episode since 2026-12)", file=sys.stderr)
        return 2
    first = summaries[0]
    areas = episode_areas(first["family"], first["split"], first["num_goals"], first["num_episodes"])

    def baseline_of(agent: str) -> str:
        return agent.split("+")[0] + "+" + arguments.baseline

    names = {summary["agent"] for summary in summaries}
    if not any(baseline_of(name) in names for name in names):
        print(f"error: {arguments.table} has no {arguments.baseline}-camera row to measure the gains against (agents: "
              f"{', '.join(sorted(names))}); add it with python -m experiments.planner_table --resume --agents ... or "
              "choose another --baseline", file=sys.stderr)
        return 2
    table = headroom_table(summaries, areas, arguments.bins, baseline_of)
    out = Path(arguments.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    header = (f"Camera gain against scene size: {first['family']}/{first['split']}, {first['num_episodes']} episodes "
              f"x seeds {first['seeds']}, bins of equal episode count by the navigable area of the episode's "
              f"scene{found_rule_note(first)}.\n\nCommand: `{command}`\n\n")
    out.with_suffix(".md").write_text(header + markdown(table, f"the {arguments.baseline} camera") + "\n")
    out.with_suffix(".json").write_text(json.dumps({"command": command, **table}, indent=1))
    print(markdown(table, f"the {arguments.baseline} camera"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
