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
- ``motor_use.md``: camera-motor use with and without the turn penalty (paper 5.70 % / 12.41 %);
- ``all_runs.md``: every run found, with its options, beside the rule-based cameras (the
  investigation runs, such as the stay prior, appear only here);
- ``expo_learning_curves.png``: the training curves of every run found;
- ``runs/NAME/``: each run's small files (config, metrics, final tables), kept as evidence.

A run that is missing is listed as not run, never filled in.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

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
               "final_transfer.md", "final_transfer.json", "learning_curves.png")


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
    header = "| agent | " + " | ".join(m.replace("_", " ").upper() if m in ("spl", "ppl") else m.replace("_", " ")
                                      for m in metrics) + " |"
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
          table(rows, ("motor_use", "spl")), command)
    write(results, "all_runs.md", "Every training run (houseexpo test; camera return = summed camera reward per "
          "episode)", all_runs_table(runs, found, results), command)
    for name in found:
        target = results / "runs" / name
        if target.resolve() == (runs / name).resolve():
            continue  # rebuilt from the committed evidence (--runs experiments/results/runs)
        target.mkdir(parents=True, exist_ok=True)
        for file in SMALL_FILES:
            if (runs / name / file).exists():
                shutil.copy2(runs / name / file, target / file)
    try:
        from jaxcam.viz import learning_curves_figure
    except ImportError:
        print("matplotlib is not installed: no learning-curve figure (pip install jaxcam[viz])", file=sys.stderr)
    else:
        learning_curves_figure([runs / name for name in found], results / "expo_learning_curves.png", labels=found)
        print(f"written {results / 'expo_learning_curves.png'}")
    missing = sorted(set(run_names()) - set(found))
    if missing:
        print(f"not run yet: {', '.join(missing)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
