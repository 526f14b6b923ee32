"""Robustness rows: planner agents under actuation, depth and pose noise, and on the MJX embodiment.

For each agent (default: occant with the fixed and heuristic cameras, and EXPO where
``--checkpoint`` names a trained run) and each setting, one evaluation on the shipped episode set:

- ``grid``: the noiseless grid world (the rows of Table 3),
- ``actuation``: ``--forward-noise`` m and ``--turn-noise-degrees`` per step (the paper's future work),
- ``depth``: ``--depth-noise`` m on every depth reading,
- ``pose``: ``--pose-noise`` m per axis in the mapper's registration,
- ``mjx``: the MuJoCo-MJX base with a panning camera (needs the mjx extra), noiseless; its rows
  report the camera motor's energy beside the motor use.

Writes OUT.md / OUT.json after every row (``--resume`` keeps rows already there for the same
episode set and seeds). Command (GPU; the defaults are the whole houseexpo test set over 5 seeds)::

    python -m experiments.robustness --checkpoint runs/expo-occant --out experiments/results/robustness_houseexpo

On 2 CPU cores, a reduced run: ``--num-episodes 4 --seeds 0 --steps 100 --settings grid actuation``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from jaxcam import episodes as episode_module
from jaxcam.agents import Agent, AgentPolicy, load_agent
from jaxcam.config import FOUND_RULES, PLANNER_FOUND_RULE
from jaxcam.evaluate import DEFAULT_SEEDS, condition, episode_set_for, evaluate_agent, write_results
from jaxcam.scenario import ScenarioConfig

SETTINGS = ("grid", "actuation", "depth", "pose", "mjx")
AGENTS = ("occant+fixed", "occant+heuristic")


def setting_options(setting: str, arguments) -> tuple[str, dict]:
    """(embodiment, noise keywords of registry.make) of a setting."""
    noise = {
        "grid": {},
        "actuation": {"forward_noise": arguments.forward_noise, "turn_noise_degrees": arguments.turn_noise_degrees},
        "depth": {"depth_noise": arguments.depth_noise},
        "pose": {"pose_noise": arguments.pose_noise},
        "mjx": {},
    }[setting]
    return ("mjx" if setting == "mjx" else "grid"), noise


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--family", default="houseexpo")
    parser.add_argument("--split", default="test")
    parser.add_argument("--num-goals", type=int, default=3)
    parser.add_argument("--agents", nargs="+", default=list(AGENTS),
                        help="rule-camera agents; occant+expo is added when --checkpoint is given")
    parser.add_argument("--checkpoint", default=None, help="run directory of a trained EXPO camera (occant+expo)")
    parser.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=SETTINGS)
    parser.add_argument("--forward-noise", type=float, default=0.05, help="metres (default 0.05, 20 %% of a step)")
    parser.add_argument("--turn-noise-degrees", type=float, default=5.0, help="degrees (default 5)")
    parser.add_argument("--depth-noise", type=float, default=0.05, help="metres (default 0.05)")
    parser.add_argument("--pose-noise", type=float, default=0.08, help="metres per axis (default 0.08, one cell)")
    parser.add_argument("--seeds", type=int, nargs="+", default=list(DEFAULT_SEEDS))
    parser.add_argument("--num-episodes", type=int, default=None)
    parser.add_argument("--steps", type=int, default=None, help="step budget (default: the world's, 500)")
    parser.add_argument("--batch-size", type=int, default=5000)
    parser.add_argument("--found-rule", default=PLANNER_FOUND_RULE, choices=FOUND_RULES,
                        help=f"who calls FOUND: oracle (the paper's text) or agent (the reference code's planners) "
                             f"(default {PLANNER_FOUND_RULE})")
    parser.add_argument("--out", required=True)
    parser.add_argument("--resume", action="store_true", help="keep the rows OUT.json already holds")
    arguments = parser.parse_args(argv)
    command = "python -m experiments.robustness " + " ".join(sys.argv[1:] if argv is None else argv)
    try:
        episode_set = episode_set_for(arguments.family, arguments.split, arguments.num_goals)
        if arguments.num_episodes:
            episode_set = episode_module.subset(episode_set, arguments.num_episodes)
        agents = [AgentPolicy.of(name) for name in arguments.agents]
        if arguments.checkpoint:
            trained = load_agent(arguments.checkpoint)
            if trained.agent != Agent.parse("occant+expo"):
                raise ValueError(f"{arguments.checkpoint} trained {trained.agent.name}, not occant+expo; pass the "
                                 "run directory of an occant+expo training")
            agents.append(trained)
        if "mjx" in arguments.settings:
            from jaxcam.mjx import require

            require()
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    out = Path(arguments.out)
    summaries = []
    if arguments.resume and out.with_suffix(".json").exists():
        summaries = [s for s in json.loads(out.with_suffix(".json").read_text())["results"]
                     if s["episode_set"] == episode_set.fingerprint() and s["seeds"] == list(arguments.seeds)
                     and s.get("found_rule", "oracle") == arguments.found_rule]
    done = {(s["agent"], condition(s)) for s in summaries}
    for setting in arguments.settings:
        embodiment, noise = setting_options(setting, arguments)
        for agent in agents:
            label = condition({"embodiment": embodiment, "noise": {k: v for k, v in noise.items() if v}})
            if (agent.name, label) in done:
                continue
            scenario = ScenarioConfig(family=arguments.family, split=arguments.split, num_goals=arguments.num_goals,
                                      embodiment=embodiment, found_rule=arguments.found_rule, **noise)
            summary = evaluate_agent(agent, scenario, episode_set, tuple(arguments.seeds), num_steps=arguments.steps,
                                     batch_size=arguments.batch_size, progress=False)
            # Every row names its setting, the noiseless grid ones too.
            summary.setdefault("embodiment", embodiment)
            summary.setdefault("noise", {})
            summaries.append(summary)
            print(json.dumps({k: v for k, v in summary.items() if k not in ("curves", "per_episode")}), flush=True)
            write_results(summaries, out, command)
    return 0


if __name__ == "__main__":
    sys.exit(main())
