"""The evaluations of a training run: the periodic one on houseexpo val, the final ones on the test sets.

The final evaluation scores each training seed's policy on every family of ``--final-eval-families``
and writes ``final_<family>.md`` / ``.json`` into the seed's directory (a single-seed run's own, or
``OUT/seed-<s>/``); a several-seed run then gets ``OUT/final_<family>.*`` with the mean and spread over
its seeds (``write_seed_summary``). Each family's evaluation compiles once per process and scores the
seeds one after another (the weights are traced).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from jaxcam import checkpoint, episodes, evaluate
from jaxcam.agents import AgentPolicy
from jaxcam.agents.learned import policy_of
from jaxcam.config import WorldConfig
from jaxcam.training.config import TrainConfig
from jaxcam.training.presets import shortest_command
from jaxcam.training.setup import policy_template


def scores(summary: dict) -> dict:
    """The numbers of an evaluation summary that a run records (the metrics and the camera return)."""
    return {name: summary[name] for name in (*evaluate.METRICS, "camera_return")}


def periodic_evaluator(config: TrainConfig, setup):
    """``params -> scores`` of one seed's weights on the first ``--eval-episodes`` of houseexpo val (one
    evaluation seed), compiled once for the whole run."""
    episode_set = evaluate.episode_set_for("houseexpo", "val", config.num_goals)
    episode_set = episodes.subset(episode_set, min(config.eval_episodes, episode_set.num_episodes))
    evaluator = evaluate.Evaluator(trained_agent(config, policy_of(setup.network)),
                                   config.evaluation_scenario("houseexpo", "val"), episode_set,
                                   batch_size=config.eval_batch_size, progress=False, mesh=setup.mesh,
                                   num_buckets=config.num_buckets)
    return lambda params: scores(evaluator((0,), camera_params=params))


def trained_agent(config: TrainConfig, policy) -> AgentPolicy:
    """The run's agent acting by ``policy`` (its weights are passed per evaluation), with the run's planner and
    network settings, for the run's goal count."""
    return AgentPolicy(config.parsed_agent, policy, planner=config.agents, network=config.end_to_end,
                       num_goals=config.num_goals)


def _count(number: int, noun: str) -> str:
    plural = noun[:-1] + "ies" if noun.endswith("y") else noun + "s"
    return f"{number} {noun if number == 1 else plural}"


def describe_final_evaluation(episode_counts: dict, seeds) -> str:
    """One line saying what the final evaluation will run (``episode_counts``: family -> episodes). Its time
    is not guessed from the training's speed (an evaluation steps many more envs at once, and a CPU spends
    most of a small one compiling): each family's bar shows its compilation, then its time left at the rate
    it measures."""
    steps = WorldConfig().step_budget
    episodes_run = sum(episode_counts.values()) * len(seeds)
    counts = sorted(set(episode_counts.values()))
    if len(counts) == 1:
        size, families = f"{counts[0]:,} episodes", ", ".join(episode_counts)
    else:  # a family whose test set is smaller than --final-eval-episodes
        size = f"up to {counts[-1]:,} episodes"
        families = ", ".join(f"{family} ({count:,})" for family, count in episode_counts.items())
    return (f"final evaluation: {size} x {_count(len(seeds), 'seed')} x {_count(len(episode_counts), 'family')} "
            f"(test sets of {families}): {episodes_run:,} episodes of up to {steps} steps, one compilation per "
            "family; --final-eval-episodes, --final-eval-seeds, --final-eval-families or --no-final-eval change it")


def final_evaluation(config: TrainConfig, params, mesh=None, families=None) -> dict:
    """One seed's trained policy (``config``: a single-seed config, ``params``: its weights) on the test
    set of every family of ``families`` (default: ``final_eval_families``); tables in ``config.out``.
    Says its size before it starts. Returns {family: scores}."""
    agent = config.parsed_agent
    camera = policy_template(config)
    families = config.final_eval_families if families is None else families
    sets = {}
    for family in families:
        episode_set = evaluate.episode_set_for(family, "test", config.num_goals)
        sets[family] = episodes.subset(episode_set, min(config.final_episodes(), episode_set.num_episodes))
    print(describe_final_evaluation({family: s.num_episodes for family, s in sets.items()}, config.final_eval_seeds),
          file=sys.stderr)
    results = {}
    for family, episode_set in sets.items():
        try:
            results[family] = final_family(config, agent, camera, params, mesh, family, episode_set)
        except KeyboardInterrupt:
            print(f"interrupted during the final evaluation on {family}: the trained run is saved in {config.out}; "
                  "rerun the same command to finish the evaluation", file=sys.stderr)
            raise
    return results


def final_family(config: TrainConfig, agent, camera, params, mesh, family: str, episode_set) -> dict:
    """One family's final table: OUT/final_<family>.md and .json."""
    summary = final_evaluator(config, agent, camera, mesh, family, episode_set)(tuple(config.final_eval_seeds),
                                                                               camera_params=params)
    summary["checkpoint"] = config.out
    command = (f"python -m jaxcam.evaluate --agents {agent.name} --checkpoint {config.out} --family {family} "
               f"--num-goals {config.num_goals} --seeds {' '.join(map(str, config.final_eval_seeds))} "
               f"--num-episodes {episode_set.num_episodes}{config.scenario.options(('found_rule',))}")
    evaluate.write_results([summary], Path(config.out) / f"final_{family}", command)
    print(f"{family} test: " + evaluate.one_line(summary), file=sys.stderr)
    return scores(summary)


_FINAL_EVALUATORS: dict = {}


def final_evaluator(config: TrainConfig, agent, camera, mesh, family: str, episode_set) -> evaluate.Evaluator:
    """The compiled evaluation of one family's test set, built once per process: the seeds of a
    several-seed run are scored one after another by the same program (the weights are traced)."""
    scenario = config.evaluation_scenario(family, "test")
    key = (agent.name, scenario, episode_set.fingerprint(), config.eval_batch_size, config.network, config.end_to_end,
           config.agents, config.progress, None if mesh is None else mesh.devices.size, config.num_buckets)
    if key not in _FINAL_EVALUATORS:
        _FINAL_EVALUATORS[key] = evaluate.Evaluator(trained_agent(config, camera), scenario, episode_set,
                                                    batch_size=config.eval_batch_size, progress=config.progress,
                                                    mesh=mesh, num_buckets=config.num_buckets)
    return _FINAL_EVALUATORS[key]


def write_seed_summary(config: TrainConfig) -> dict:
    """OUT/final_<family>.md and .json for a several-seed run: each metric's mean and standard deviation
    over the training seeds (of each seed's mean over its evaluation seeds), read from the seeds' own
    final tables. Returns {family: {metric: mean, metric_std: std}}."""
    results = {}
    seed_configs = config.seed_configs()
    for family in config.final_eval_families:
        rows = []
        for seed_config in seed_configs:
            path = Path(seed_config.out) / f"final_{family}.json"
            if path.exists():
                rows.append(json.loads(path.read_text())["results"][0])
        if len(rows) < len(seed_configs):
            continue  # a seed's evaluation is missing: rerunning the command evaluates it
        summary = dict(rows[0], agent=f"{rows[0]['agent'].split(' (')[0]} ({len(rows)} training seeds)",
                       checkpoint=config.out, training_seeds=list(config.seeds))
        for name in (*evaluate.METRICS, "camera_return"):
            values = np.array([row[name] for row in rows], np.float64)
            summary[name], summary[f"{name}_std"] = float(values.mean()), float(values.std())
            summary[f"{name}_per_training_seed"] = values.tolist()
        summary["curves"] = {name: np.mean([row["curves"][name] for row in rows], axis=0).tolist()
                             for name in rows[0]["curves"]}
        if all("per_episode" in row for row in rows):  # the training seeds' mean, as each seed's is its seeds'
            summary["per_episode"] = {name: np.round(np.mean([row["per_episode"][name] for row in rows], axis=0),
                                                     4).tolist() for name in rows[0]["per_episode"]}
        # Rerunning the finished run's command rewrites this table from the seeds' own final tables.
        command = shortest_command(config)
        table = Path(config.out) / f"final_{family}"
        evaluate.write_results([summary], table, command)
        checkpoint.write_text(table.with_suffix(".md"), table.with_suffix(".md").read_text()
                              + f"\nMean ± standard deviation over {len(rows)} training seeds {list(config.seeds)}, "
                                f"each the mean over {len(rows[0]['seeds'])} evaluation seeds {rows[0]['seeds']}.\n")
        print(f"{family} test, {len(rows)} training seeds: " + evaluate.one_line(summary), file=sys.stderr)
        results[family] = scores(summary)
    return results
