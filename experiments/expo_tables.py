"""The learned camera's tables (paper Tables 1, 2, 3, motor use) and learning curves, from training runs.

Command (after the runs of experiments/expo_runs.txt were trained into runs/, e.g. by
``bash experiments/gpu_session.sh train`` on the device machine)::

    python -m experiments.expo_tables

or, from the runs' small files already committed here, ``python -m experiments.expo_tables --runs
experiments/results/runs``.

Reads each run's final evaluation (``runs/NAME/final_<family>.json``, 3-ON, 5 seeds, written by
``python -m jaxcam.train``) and the rule-based rows of experiments/results/table3_<family>.json
(``python -m experiments.planner_table``), and writes into experiments/results/:

- ``table1_planners.md``: occant and fbe with the fixed camera, the naive camera (random) and
  EXPO, houseexpo test and transfer (paper Table 1, planner rows);
- ``table3_with_expo.md``: Table 3's rule-based rows with the learned row beside them;
- ``table2_ablations.md``: EXPO + occant and its six ablations on houseexpo test;
- ``motor_use.md``: camera-motor use with and without the turn penalty (paper 5.70 % / 12.41 %): the authors'
  reward's 3-seed runs (``expo-occant-3seeds``, ``expo-occant-no-turn-penalty-3seeds``) on the same episodes,
  then the old reward's one-seed runs; ``motor_use.png`` draws the 3-seed runs;
- ``all_runs.md``: every run found, with its options, beside the rule-based cameras (the
  investigation runs, such as the stay prior, appear only here);
- ``expo_3seeds.md``: EXPO + occant and EXPO + fbe with the authors' reward and settings (``SEEDED_RUNS``:
  ``expo-occant-3seeds``, ``expo-fbe-3seeds``), each training seed and their mean, beside the same planner's
  fixed and heuristic camera on the same episodes and evaluation seeds (``expo_3seeds_baseline_<family>.json``,
  ``python -m experiments.planner_table``; the command is in ``BASELINE_COMMAND``), with the paired differences
  per episode, and ``expo_3seeds.png`` / ``expo_fbe_3seeds.png`` (SPL and camera return per family, each
  training seed a dot);
- ``expo_learning_curves.png``: the training curves of every run found;
- ``runs/NAME/``: each run's small files (config, metrics, final tables; each training seed's in
  ``seed-<s>/``), kept as evidence.

A run that is missing is listed as not run, never filled in.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np

DEFAULT_RESULTS = Path("experiments/results")
RUNS_FILE = Path("experiments/expo_runs.txt")
FAMILIES = ("houseexpo", "transfer")
ABLATIONS = (("expo-occant", "EXPO + occant (full)"), ("expo-occant-no-map-input", "w/o map input"),
             ("expo-occant-no-heuristic-input", "w/o heuristic input"),
             ("expo-occant-no-navigation-action-input", "w/o navigation-action input"),
             ("expo-occant-no-heuristic-reward", "w/o heuristic reward"),
             ("expo-occant-no-area-reward", "w/o area reward"), ("expo-occant-no-turn-penalty", "w/o turn penalty"))
METRICS = ("spl", "ppl", "success", "progress", "motor_use")
SMALL_FILES = ("config.json", "metrics.jsonl", "checkpoint.json", "final_houseexpo.md", "final_houseexpo.json",
               "final_transfer.md", "final_transfer.json", "final_large.md", "final_large.json", "learning_curves.png")
SEEDED_RUN = "expo-occant-3seeds"  # the authors' reward and PPO settings, 3 training seeds in one process
SEEDED_RUNS = {"occant": SEEDED_RUN, "fbe": "expo-fbe-3seeds"}  # planner -> its run with those settings
SEEDED_FIGURES = {"occant": "expo_3seeds.png", "fbe": "expo_fbe_3seeds.png"}
UNPENALISED_RUN = "expo-occant-no-turn-penalty-3seeds"  # the same without the turn penalty
PAPER_MOTOR_USE = (5.70, 12.41)  # % of steps, with and without the turn penalty (paper Sec. 4.3)
SEEDED_FAMILIES = ("houseexpo", "transfer", "large")
SEEDED_METRICS = (*METRICS, "camera_return")
BASELINE_COMMAND = ("python -m experiments.planner_table --family {family} --num-episodes 500 --seeds 0 1 "
                    "--batch-size 250 --found-rule agent --agents occant+fixed occant+heuristic fbe+fixed "
                    "fbe+heuristic --resume "
                    "--out experiments/results/expo_3seeds_baseline_{family}")


def run_options() -> dict[str, str]:
    """NAME -> its ``python -m jaxcam.train`` options, in the order of the runs file."""
    lines = [line.split(maxsplit=1) for line in RUNS_FILE.read_text().splitlines() if line.strip() and line[0] != "#"]
    return {parts[0]: parts[1] if len(parts) > 1 else "" for parts in lines}


def run_names() -> list[str]:
    return list(run_options())


def final(runs: Path, name: str, family: str) -> dict | None:
    path = runs / name / f"final_{family}.json"
    if not path.exists():
        return None
    return json.loads(path.read_text())["results"][0]


def rule_rows(results: Path, family: str) -> dict:
    path = results / f"table3_{family}.json"
    if not path.exists():
        return {}
    return {row["agent"]: row for row in json.loads(path.read_text())["results"]}


def column_label(metric: str) -> str:
    """A metric's column header: SPL and PPL in capitals, the others in words."""
    return metric.upper() if metric in ("spl", "ppl") else metric.replace("_", " ")


def seed_rows(runs: Path, name: str, family: str) -> list[dict]:
    """Each training seed's final evaluation of a several-seed run (``runs/NAME/seed-<s>/``), in seed order."""
    paths = sorted((runs / name).glob(f"seed-*/final_{family}.json"), key=lambda path: int(path.parent.name[5:]))
    return [json.loads(path.read_text())["results"][0] for path in paths]


def paired_difference(rows: list[dict], references: list[dict], metric: str) -> str:
    """``rows``' mean per-episode ``metric`` less ``references``', in points, ± its standard error over episodes
    (the same episodes: the per-episode values are each run's means over its evaluation seeds)."""
    values = (np.mean([row["per_episode"][metric] for row in rows], axis=0)
              - np.mean([reference["per_episode"][metric] for reference in references], axis=0))
    return f"{100 * values.mean():+.1f} ± {100 * values.std(ddof=1) / np.sqrt(values.size):.1f}"


def matched_rules(results: Path, family: str, row: dict, planner: str) -> list[dict]:
    """``planner``'s rule cameras of ``expo_3seeds_baseline_<family>.json`` evaluated on ``row``'s episodes and
    seeds."""
    path = results / f"expo_3seeds_baseline_{family}.json"
    rules = json.loads(path.read_text())["results"] if path.exists() else []
    return [rule for rule in rules if (rule["episode_set"], rule["seeds"]) == (row["episode_set"], row["seeds"])
            and rule["agent"].startswith(f"{planner}+")]


def seeded_section(runs: Path, results: Path, family: str, planner: str = "occant") -> str:
    """One family's table of ``planner``'s run of ``SEEDED_RUNS`` beside that planner's rule cameras evaluated on
    its episodes and seeds."""
    name = SEEDED_RUNS[planner]
    title = f"## EXPO + {planner}: {family} test"
    row, seeds = final(runs, name, family), seed_rows(runs, name, family)
    if row is None or not seeds:
        return f"{title}\n\nnot run (`{name}` in {RUNS_FILE})"
    rules = matched_rules(results, family, row, planner)
    references = {camera: next((rule for rule in rules if rule["agent"] == f"{planner}+{camera}"), None)
                  for camera in ("fixed", "heuristic")}
    compared = (("spl", "fixed"), ("success", "fixed"), ("spl", "heuristic"))
    header = ("| agent | " + " | ".join(column_label(m) for m in SEEDED_METRICS) + " | "
              + " | ".join(f"{column_label(metric)} - {camera}" for metric, camera in compared) + " |")
    lines = [header, "|---" * (len(SEEDED_METRICS) + len(compared) + 1) + "|"]
    labelled = [(rule["agent"], [rule]) for rule in rules]
    labelled += [(f"{planner}+expo, training seed {seed}", [seed_row])
                 for seed, seed_row in zip(row["training_seeds"], seeds, strict=True)]
    labelled.append((f"**{planner}+expo, {len(seeds)} training seeds**", seeds))
    for label, members in labelled:
        summary = row if len(members) > 1 else members[0]
        values = " | ".join(f"{summary[m]:.1f} ± {summary[m + '_std']:.1f}" for m in SEEDED_METRICS)
        differences = " | ".join(
            "-" if references[camera] is None or members == [references[camera]]
            else paired_difference(members, [references[camera]], metric) for metric, camera in compared)
        lines.append(f"| {label} | {values} | {differences} |")
    note = (f"{row['num_episodes']} test episodes (set {row['episode_set']}) x evaluation seeds {row['seeds']}. "
            "The rule cameras' ± is over the evaluation seeds (they are deterministic: 0.0); a training seed's is "
            f"over its evaluation seeds; the {len(seeds)} seeds' row is the mean ± std over the training seeds. "
            "Differences: per episode, mean ± its standard error over the episodes.")
    if not rules:
        note += f" No rule cameras on these episodes yet: `{BASELINE_COMMAND.format(family=family)}` makes them."
    return f"{title}\n\n" + "\n".join(lines) + "\n\n" + note


def turn_penalty_problem(penalised: dict | None, unpenalised: dict | None) -> str | None:
    """Why the houseexpo rows of ``SEEDED_RUN`` and ``UNPENALISED_RUN`` cannot be set side by side (None: they can)."""
    if penalised is None or unpenalised is None:
        return "not run"
    if (penalised["episode_set"], penalised["seeds"]) != (unpenalised["episode_set"], unpenalised["seeds"]):
        return "not compared: the two runs were evaluated on different episodes or seeds"
    return None


def heuristic_rule(results: Path, row: dict) -> list[dict]:
    """The heuristic camera's row on ``row``'s houseexpo episodes and seeds, for scale (empty when not made)."""
    return [rule for rule in matched_rules(results, "houseexpo", row, "occant") if rule["agent"] == "occant+heuristic"]


def motor_use_section(runs: Path, results: Path) -> str:
    """Motor use with and without the turn penalty: ``SEEDED_RUN`` against ``UNPENALISED_RUN`` (3 training seeds
    each) on the same houseexpo test episodes and evaluation seeds, the heuristic camera beside them for scale.
    The per-episode values hold no motor use, so its spread is over the training seeds; SPL and success are
    also paired per episode."""
    title = "## The authors' reward and settings, 3 training seeds each (houseexpo test)"
    penalised, unpenalised = final(runs, SEEDED_RUN, "houseexpo"), final(runs, UNPENALISED_RUN, "houseexpo")
    problem = turn_penalty_problem(penalised, unpenalised)
    if problem:
        return f"{title}\n\n{problem}"
    seeds = {name: seed_rows(runs, name, "houseexpo") for name in (SEEDED_RUN, UNPENALISED_RUN)}
    metrics = ("motor_use", "spl", "success")
    lines = ["| agent | " + " | ".join(column_label(m) for m in metrics) + " | motor use per training seed |",
             "|---" * (len(metrics) + 2) + "|"]
    for rule in heuristic_rule(results, penalised):
        lines.append(f"| occant+heuristic (rule, for scale) | {cells(rule, metrics)} | - |")
    for name, label in ((SEEDED_RUN, "with the turn penalty"), (UNPENALISED_RUN, "without the turn penalty")):
        row = final(runs, name, "houseexpo")
        per_seed = ", ".join(f"{seed['motor_use']:.1f}" for seed in seeds[name])
        lines.append(f"| occant+expo, {label} ({len(seeds[name])} seeds) | {cells(row, metrics)} | {per_seed} |")
    with_penalty = [seed["motor_use"] for seed in seeds[SEEDED_RUN]]
    without_penalty = [seed["motor_use"] for seed in seeds[UNPENALISED_RUN]]
    separated = "above" if min(without_penalty) > max(with_penalty) else "not all above"
    note = (f"{penalised['num_episodes']} test episodes (set {penalised['episode_set']}) x evaluation seeds "
            f"{penalised['seeds']}; ± is the std over the training seeds (the rule camera's: over the evaluation "
            f"seeds). Motor use without the penalty is x{unpenalised['motor_use'] / penalised['motor_use']:.2f} "
            f"of that with it (the paper's {PAPER_MOTOR_USE[1]:.2f} % against {PAPER_MOTOR_USE[0]:.2f} %: "
            f"x{PAPER_MOTOR_USE[1] / PAPER_MOTOR_USE[0]:.2f}); every seed without it is "
            f"{separated} every seed with it ({min(without_penalty):.1f} against {max(with_penalty):.1f}). Without "
            "less with, per episode, mean ± its standard error over the episodes: SPL "
            f"{paired_difference(seeds[UNPENALISED_RUN], seeds[SEEDED_RUN], 'spl')}, success "
            f"{paired_difference(seeds[UNPENALISED_RUN], seeds[SEEDED_RUN], 'success')}.")
    return f"{title}\n\n" + "\n".join(lines) + "\n\n" + note


def seeded_figure(runs: Path, results: Path, path: Path, planner: str = "occant") -> bool:
    """The SPL and camera return of ``planner``'s run of ``SEEDED_RUNS`` beside that planner's rule cameras on the
    same episodes, one column per family (each training seed a dot on EXPO's bar, the mean the bar); False when
    nothing is there to draw."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run = SEEDED_RUNS[planner]
    families = [family for family in SEEDED_FAMILIES if final(runs, run, family) is not None]
    if not families:
        return False
    figure, axes = plt.subplots(2, len(families), figsize=(4.2 * len(families), 6.4), squeeze=False)
    for column, family in enumerate(families):
        row, seeds = final(runs, run, family), seed_rows(runs, run, family)
        rules = {rule["agent"].split("+")[1]: rule for rule in matched_rules(results, family, row, planner)}
        labels = [camera for camera in ("fixed", "heuristic") if camera in rules] + ["EXPO"]
        for axis, metric, name in ((axes[0][column], "spl", "SPL (%)"), (axes[1][column], "camera_return",
                                                                         "camera return")):
            values = [rules[camera][metric] for camera in labels[:-1]] + [row[metric]]
            axis.bar(labels, values, color=[{"fixed": "0.65", "heuristic": "0.45"}.get(label, "tab:blue")
                                            for label in labels])
            axis.plot([len(labels) - 1] * len(seeds), [seed[metric] for seed in seeds], "o", color="black",
                      markersize=4, label="training seeds")
            low = min(values + [seed[metric] for seed in seeds])
            axis.set_ylim(bottom=max(0.0, low - 0.15 * abs(low)) if metric == "spl" else None)
            axis.set_ylabel(name)
            axis.grid(axis="y", alpha=0.3)
        axes[0][column].set_title(f"{family} test ({row['num_episodes']} episodes x {len(row['seeds'])} seeds)")
    axes[0][0].legend(fontsize=8)
    figure.suptitle(f"EXPO + {planner}, the authors' reward, {len(seeds)} training seeds, beside the rule cameras")
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return True


def motor_use_figure(runs: Path, results: Path, path: Path) -> bool:
    """Motor use and SPL of ``SEEDED_RUN`` and ``UNPENALISED_RUN`` on houseexpo (each training seed a dot), the
    heuristic camera beside them, the paper's motor use dashed; False when either run is missing or the two
    were evaluated on other episodes or seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = {name: final(runs, name, "houseexpo") for name in (SEEDED_RUN, UNPENALISED_RUN)}
    if turn_penalty_problem(rows[SEEDED_RUN], rows[UNPENALISED_RUN]):
        return False
    rules = heuristic_rule(results, rows[SEEDED_RUN])
    labels = ["heuristic"] * len(rules) + ["EXPO, turn penalty", "EXPO, no turn penalty"]
    figure, axes = plt.subplots(1, 2, figsize=(9.0, 3.6))
    for axis, metric, name in ((axes[0], "motor_use", "camera-motor use (% of steps)"), (axes[1], "spl", "SPL (%)")):
        values = [rule[metric] for rule in rules] + [rows[run][metric] for run in (SEEDED_RUN, UNPENALISED_RUN)]
        axis.bar(labels, values, color=["0.45"] * len(rules) + ["tab:blue", "tab:orange"])
        for position, run in enumerate((SEEDED_RUN, UNPENALISED_RUN), start=len(rules)):
            seeds = [seed[metric] for seed in seed_rows(runs, run, "houseexpo")]
            axis.plot([position] * len(seeds), seeds, "o", color="black", markersize=4,
                      label="training seeds" if position == len(rules) else None)
        if metric == "motor_use":  # the paper's runs (MP3D), on the bars of the runs they correspond to
            for position, paper in ((len(rules), PAPER_MOTOR_USE[0]), (len(rules) + 1, PAPER_MOTOR_USE[1])):
                axis.hlines(paper, position - 0.4, position + 0.4, colors="black", linestyles="dashed",
                            label="paper" if position == len(rules) else None)
        else:
            axis.set_ylim(bottom=0.9 * min(values))
        axis.set_ylabel(name)
        axis.grid(axis="y", alpha=0.3)
        axis.tick_params(axis="x", labelsize=8)
    axes[0].legend(fontsize=8)
    row = rows[SEEDED_RUN]
    figure.suptitle(f"EXPO + occant with and without the turn penalty, 3 training seeds each\n(houseexpo test, "
                    f"{row['num_episodes']} episodes x {len(row['seeds'])} evaluation seeds)", fontsize=10)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return True


def cells(row: dict | None, metrics=METRICS[:4]) -> str:
    if row is None:
        return " | ".join("not run" for _ in metrics)
    return " | ".join(f"{row[m]:.1f} ± {row[m + '_std']:.1f}" for m in metrics)


def _reduced(row: dict | None) -> str:
    """A note on rows evaluated on fewer episodes or seeds than the protocol's 1,000 x 5."""
    if row is None or (row["num_episodes"] >= 1000 and len(row["seeds"]) >= 5):
        return ""
    return f" ({row['num_episodes']} episodes x {len(row['seeds'])} seeds)"


def table(rows, metrics=METRICS[:4]) -> str:
    header = "| agent | " + " | ".join(column_label(m) for m in metrics) + " |"
    lines = [header, "|---" * (len(metrics) + 1) + "|"]
    lines += [f"| {label}{_reduced(row)} | {cells(row, metrics)} |" for label, row in rows]
    return "\n".join(lines)


def _value(row: dict | None, metric: str) -> str:
    if row is None:
        return "not run"
    return f"{row[metric]:.1f}" if metric in row else "-"


def all_runs_table(runs: Path, found: list[str], results: Path) -> str:
    """One row per run found (houseexpo test, camera return beside the metrics), under the rule-based cameras."""
    metrics = ("spl", "success", "motor_use", "camera_return")
    lines = ["| run | options | SPL | success | motor use | camera return | transfer SPL |", "|---" * 7 + "|"]
    rules, transfer_rules = rule_rows(results, "houseexpo"), rule_rows(results, "transfer")
    for agent in [name for name in rules if name.split("+")[0] in ("occant", "fbe")]:  # Table 3's order
        values = " | ".join(_value(rules[agent], metric) for metric in metrics)
        lines.append(f"| {agent} (rule-based) | - | {values} | {_value(transfer_rules.get(agent), 'spl')} |")
    options = run_options()
    for name in found:
        row = final(runs, name, "houseexpo")
        values = " | ".join(_value(row, metric) for metric in metrics)
        lines.append(f"| {name}{_reduced(row)} | `{options.get(name, '')}` | {values} | "
                     f"{_value(final(runs, name, 'transfer'), 'spl')} |")
    return "\n".join(lines)


def write(results: Path, name: str, title: str, body: str, command: str) -> None:
    path = results / name
    path.write_text(f"# {title}\n\nCommand: `{command}` (rows from the runs' final evaluations: 3-ON, "
                    "1,000 test episodes x 5 seeds unless the run says otherwise).\n\n" + body + "\n")
    print(f"written {path}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", default="runs", help="directory holding the run directories (default runs)")
    parser.add_argument("--results", default=str(DEFAULT_RESULTS),
                        help=f"where the planner tables are and the outputs go (default {DEFAULT_RESULTS})")
    arguments = parser.parse_args(argv)
    results = Path(arguments.results)
    command = "python -m experiments.expo_tables " + " ".join(sys.argv[1:] if argv is None else argv)
    runs = Path(arguments.runs)
    found = [name for name in run_names() if (runs / name / "config.json").exists()]
    if not found:
        print(f"error: no training run of {RUNS_FILE} under {runs}/; train them first (see {RUNS_FILE})",
              file=sys.stderr)
        return 2
    sections = []
    for family in FAMILIES:
        rules = rule_rows(results, family)
        rows = []
        for planner in ("occant", "fbe"):
            rows += [(f"{planner} (fixed camera)", rules.get(f"{planner}+fixed")),
                     (f"{planner} + naive (random camera)", rules.get(f"{planner}+random")),
                     (f"{planner} + EXPO", final(runs, f"expo-{planner}", family))]
        sections.append(f"## {family} test\n\n" + table(rows))
    write(results, "table1_planners.md", "Table 1, planner rows: fixed, naive and learned camera",
          "\n\n".join(sections), command)
    sections = []
    for family in FAMILIES:
        rules = rule_rows(results, family)
        rows = []
        for planner in ("occant", "fbe"):
            rows += [(f"{planner}+{camera}", rules.get(f"{planner}+{camera}"))
                     for camera in ("fixed", "random", "swing", "heuristic")]
            rows.append((f"{planner}+expo", final(runs, f"expo-{planner}", family)))
        sections.append(f"## {family} test\n\n" + table(rows, METRICS))
    write(results, "table3_with_expo.md", "Table 3 with the learned camera", "\n\n".join(sections), command)
    rows = [(label, final(runs, name, "houseexpo")) for name, label in ABLATIONS]
    write(results, "table2_ablations.md", "Table 2: ablations of EXPO + occant (houseexpo test)", table(rows, METRICS),
          command)
    rows = [("EXPO + occant (turn penalty)", final(runs, "expo-occant", "houseexpo")),
            ("EXPO + occant, no turn penalty", final(runs, "expo-occant-no-turn-penalty", "houseexpo"))]
    write(results, "motor_use.md", "Camera-motor use with and without the turn penalty (paper: 5.70 % and 12.41 %)",
          motor_use_section(runs, results) + "\n\n## The old camera reward, one training seed each\n\n"
          + table(rows, ("motor_use", "spl")), command)
    write(results, "expo_3seeds.md", "EXPO with the authors' reward and settings, 3 training seeds, beside the "
          "rule cameras on the same episodes",
          "\n\n".join(seeded_section(runs, results, family, planner) for planner in SEEDED_RUNS
                      for family in SEEDED_FAMILIES), command)
    write(results, "all_runs.md", "Every training run (houseexpo test; camera return = summed camera reward per "
          "episode)", all_runs_table(runs, found, results), command)
    for name in found:
        target = results / "runs" / name
        if target.resolve() == (runs / name).resolve():
            continue  # rebuilt from the committed evidence (--runs experiments/results/runs)
        for source in (runs / name, *sorted((runs / name).glob("seed-*"))):
            destination = target / source.relative_to(runs / name)
            destination.mkdir(parents=True, exist_ok=True)
            for file in SMALL_FILES:
                if (source / file).exists():
                    shutil.copy2(source / file, destination / file)
    try:
        from jaxcam.viz import learning_curves_figure
    except ImportError:
        print("matplotlib is not installed: no learning-curve figure (pip install jaxcam[viz])", file=sys.stderr)
    else:
        curved = [name for name in found if (runs / name / "metrics.jsonl").exists()]  # none before its first update
        if curved:
            learning_curves_figure([runs / name for name in curved], results / "expo_learning_curves.png",
                                   labels=curved)
            print(f"written {results / 'expo_learning_curves.png'}")
        for planner, figure in SEEDED_FIGURES.items():
            if seeded_figure(runs, results, results / figure, planner):
                print(f"written {results / figure}")
        if motor_use_figure(runs, results, results / "motor_use.png"):
            print(f"written {results / 'motor_use.png'}")
    missing = sorted(set(run_names()) - set(found))
    if missing:
        print(f"not run yet: {', '.join(missing)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
