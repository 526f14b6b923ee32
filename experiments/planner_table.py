"""The planner rows of the paper's Table 3 (and the oracle's budget curve) on our scenes.

Command (GPU recommended; on 2 CPU cores use --num-episodes 50 --seeds 0)::

    python -m experiments.planner_table --family houseexpo --out experiments/results/table3_houseexpo
    python -m experiments.planner_table --family transfer --out experiments/results/table3_transfer

``--resume`` keeps the agents already in OUT.json (same episode set and seeds) and runs the rest,
so the table can be made over several device sessions.

Scores ``oracle+fixed`` and ``occant``/``fbe`` with the fixed, random, swing and heuristic
cameras (and our ``spin``, the check on what EXPO learns without the turn penalty) on the
shipped 3-ON test set over 5 seeds, writing OUT.md / OUT.json after every
agent (so a cut-off run keeps what it finished) and OUT.png with the exploration curves.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from jaxcam import episodes as episode_module
from jaxcam.agents import CAMERA_POLICIES
from jaxcam.config import FOUND_RULES, PLANNER_FOUND_RULE
from jaxcam.evaluate import DEFAULT_SEEDS, episode_set_for, evaluate_agent, write_results
from jaxcam.scenario import ScenarioConfig
from jaxcam.viz import curves_figure

AGENTS = ["oracle+fixed"] + [f"{navigation}+{camera}" for navigation in ("occant", "fbe") for camera in CAMERA_POLICIES]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--family", default="houseexpo")
    parser.add_argument("--split", default="test")
    parser.add_argument("--num-goals", type=int, default=3)
    parser.add_argument("--agents", nargs="+", default=AGENTS)
    parser.add_argument("--seeds", type=int, nargs="+", default=list(DEFAULT_SEEDS))
    parser.add_argument("--num-episodes", type=int, default=None)
    parser.add_argument("--batch-size", type=int, default=5000)
    parser.add_argument("--found-rule", default=PLANNER_FOUND_RULE, choices=FOUND_RULES,
                        help="who calls FOUND: oracle (the paper's text) or agent (the reference code's planners) "
                             f"(default {PLANNER_FOUND_RULE})")
    parser.add_argument("--out", required=True)
    parser.add_argument("--resume", action="store_true",
                        help="keep the agents OUT.json already holds for the same episode set and seeds; run the rest")
    arguments = parser.parse_args(argv)
    command = "python -m experiments.planner_table " + " ".join(sys.argv[1:] if argv is None else argv)
    scenario = ScenarioConfig(family=arguments.family, split=arguments.split, num_goals=arguments.num_goals,
                              found_rule=arguments.found_rule).validate()
    episode_set = episode_set_for(arguments.family, arguments.split, arguments.num_goals)
    if arguments.num_episodes:
        episode_set = episode_module.subset(episode_set, arguments.num_episodes)
    out = Path(arguments.out)
    summaries = []
    if arguments.resume and out.with_suffix(".json").exists():
        earlier = json.loads(out.with_suffix(".json").read_text())["results"]
        summaries = [s for s in earlier if s["agent"] in arguments.agents and s["episode_set"] ==
                     episode_set.fingerprint() and s["seeds"] == list(arguments.seeds)
                     and s.get("found_rule", "oracle") == arguments.found_rule]
        # Rows written before summaries named their device: the table's header named it.
        header_device = re.search(r"; device (.+?)\.\n", out.with_suffix(".md").read_text()) if out.with_suffix(
            ".md").exists() else None
        for summary in summaries:
            if "device" not in summary and header_device:
                summary["device"] = header_device.group(1)
        print(f"kept {len(summaries)} agents of {out.with_suffix('.json')}", flush=True)
    done = {s["agent"] for s in summaries}
    for name in arguments.agents:
        if name in done:
            continue
        summary = evaluate_agent(name, scenario, episode_set, tuple(arguments.seeds), batch_size=arguments.batch_size,
                                 progress=False)
        summaries.append(summary)
        print(json.dumps({k: v for k, v in summary.items() if k != "curves"}), flush=True)
        summaries.sort(key=lambda s: arguments.agents.index(s["agent"]))
        write_results(summaries, out, command)
        curves_figure(summaries, out.with_suffix(".png"))


if __name__ == "__main__":
    main()
