"""The end-to-end agents' tables (paper Table 1's DD-PPO and MultiON rows, Tables A, B, C, the enhanced baseline).

Command (after the runs of experiments/end_to_end_runs.txt were trained into runs/, e.g. by
``bash experiments/gpu_session.sh e2e``, and Table B's planner rows evaluated by ``bash
experiments/gpu_session.sh tableb``)::

    python -m experiments.end_to_end_tables

Reads each run's final evaluation (``runs/NAME/final_<family>.json``: with ``--num-seeds 3`` the
mean ± standard deviation over the training seeds), the four-camera planner rows of
``experiments/results/tableB_houseexpo.json`` (``python -m experiments.planner_table``) and the
EXPO + occant run of experiments/expo_runs.txt, and writes into experiments/results/:

- ``table1_end_to_end.md``: ddppo and multion with the fixed camera, the naive camera and EXPO,
  houseexpo test and transfer, beside the paper's MP3D numbers;
- ``tableA_end_to_end_cameras.md``: multion with one fixed camera, four fixed cameras and EXPO;
- ``tableB_planner_cameras.md``: occant and fbe with one fixed camera, four fixed cameras and EXPO;
- ``tableC_separated.md``: ddppo and multion with separated and joint camera policies;
- ``enhanced_baseline.md``: multion, the enhanced baseline (EXPO's inputs and rewards, no
  camera action) and multion + EXPO.

Each table ends with the paper's claim for it, marked held, not held or not run (SPL on
houseexpo test, the mean over training seeds; a difference within one standard deviation over the
training seeds is reported as not separated). A run that is missing is listed as not run, never
filled in; a run stopped before 30 M frames says how far it got.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from experiments.expo_tables import DEFAULT_RESULTS, FAMILIES, _reduced, cells, final, write

RUNS_FILE = Path("experiments/end_to_end_runs.txt")
FULL_FRAMES = 30_000_000
# The paper's MP3D numbers (SPL, PPL, Success, Progress): Table 1, Tables A, B, C and Sec. 4.3.
PAPER = {
    "multion+fixed": (33.0, 43.8, 44.1, 60.5), "multion+expo": (38.7, 49.5, 51.1, 67.3),
    "ddppo+fixed": (16.7, 29.2, 22.2, 40.9), "ddppo+expo": (19.1, 34.0, 24.0, 43.9),
    "multion+four": (37.75, 48.3, 49.1, 65.6), "multion+separated": (29.1, 40.4, 37.3, 54.1),
    "ddppo+separated": (12.2, 27.1, 13.6, 32.7), "multion+enhanced": (35.1, 45.9, 48.0, 63.2),
    "occant+fixed": (53.0, 57.7, 72.0, 80.2), "occant+four": (68.3, 72.2, 79.4, 85.3),
    "occant+expo": (57.9, 62.1, 75.6, 82.6), "fbe+fixed": (40.1, 45.4, 62.3, 72.5),
    "fbe+expo": (44.6, 49.8, 64.2, 74.1),
}


def run_name(agent: str) -> str:
    """The run directory of an end-to-end agent in experiments/end_to_end_runs.txt."""
    return "e2e-" + agent.replace("+", "-")


def frames_note(runs: Path, name: str) -> str:
    """'' for a run of 30 M frames; otherwise how many frames it was trained on."""
    path = runs / name / "checkpoint.json"
    if not path.exists():
        return ""
    frames = json.loads(path.read_text()).get("frames", FULL_FRAMES)
    return "" if frames >= FULL_FRAMES else f" ({frames / 1e6:.1f} M of 30 M frames: see its learning curve)"


def rows_table(rows) -> str:
    """rows: (label, paper key, our row or None, note)."""
    lines = ["| agent | SPL | PPL | Success | Progress | paper (MP3D) SPL / PPL / Success / Progress |",
             "|---|---|---|---|---|---|"]
    for label, key, row, note in rows:
        paper = " / ".join(f"{value:g}" for value in PAPER[key]) if key in PAPER else "-"
        lines.append(f"| {label}{_reduced(row)}{note} | {cells(row)} | {paper} |")
    return "\n".join(lines)


def compare(better: dict | None, worse: dict | None, claim: str) -> str:
    """'claim: held / not held / not separated / not run' on houseexpo-test SPL."""
    if better is None or worse is None:
        return f"- {claim}: not run"
    difference = better["spl"] - worse["spl"]
    spread = max(better.get("spl_std", 0.0), worse.get("spl_std", 0.0))
    verdict = "held" if difference > spread else "not held" if difference < -spread else "not separated"
    return f"- {claim}: {verdict} (SPL {better['spl']:.1f} against {worse['spl']:.1f}, spread {spread:.1f})"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", default="runs", help="directory holding the run directories (default runs)")
    parser.add_argument("--results", default=str(DEFAULT_RESULTS),
                        help=f"where the planner tables are and the outputs go (default {DEFAULT_RESULTS})")
    arguments = parser.parse_args(argv)
    results, runs = Path(arguments.results), Path(arguments.runs)
    command = "python -m experiments.end_to_end_tables " + " ".join(sys.argv[1:] if argv is None else argv)

    def row(agent: str, family: str = "houseexpo"):
        return final(runs, run_name(agent), family)

    def entry(agent: str, label: str, family: str = "houseexpo"):
        return label, agent, row(agent, family), frames_note(runs, run_name(agent))

    sections = []
    for family in FAMILIES:
        entries = []
        for navigation, title in (("multion", "MultiON"), ("ddppo", "DD-PPO")):
            entries += [entry(f"{navigation}+fixed", title, family),
                        entry(f"{navigation}+naive", f"{title} + naive camera", family),
                        entry(f"{navigation}+expo", f"{title} + EXPO (joint)", family)]
        sections.append(f"## {family} test\n\n" + rows_table(entries))
    claims = [compare(row(f"{n}+expo", family), row(f"{n}+fixed", family), f"EXPO improves {n} on {family} test")
              for family in FAMILIES for n in ("multion", "ddppo")]
    claims += [compare(row(f"{n}+fixed"), row(f"{n}+naive"), f"naive camera actions do not help {n} (fixed >= naive)")
               for n in ("multion", "ddppo")]
    write(results, "table1_end_to_end.md", "Table 1, end-to-end rows: fixed, naive and joint EXPO camera",
          "\n\n".join(sections) + "\n\nClaims (houseexpo/transfer test SPL):\n\n" + "\n".join(claims), command)

    entries = [entry("multion+fixed", "single fixed camera (MultiON)"), entry("multion+four", "four fixed cameras"),
               entry("multion+expo", "single active camera (EXPO)")]
    claims = [compare(row("multion+four"), row("multion+fixed"), "four fixed cameras beat one fixed camera"),
              compare(row("multion+expo"), row("multion+four"),
                      "one active camera beats four fixed cameras (end-to-end)")]
    write(results, "tableA_end_to_end_cameras.md", "Table A: camera types for an end-to-end agent (houseexpo test)",
          rows_table(entries) + "\n\nClaims:\n\n" + "\n".join(claims), command)

    planner_path = results / "tableB_houseexpo.json"
    planner = ({item["agent"]: item for item in json.loads(planner_path.read_text())["results"]}
               if planner_path.exists() else {})
    entries, claims = [], []
    for navigation in ("occant", "fbe"):
        expo = final(runs, f"expo-{navigation}", "houseexpo")
        entries += [(f"{navigation}, single fixed camera", f"{navigation}+fixed", planner.get(f"{navigation}+fixed"),
                     ""),
                    (f"{navigation}, four fixed cameras", f"{navigation}+four", planner.get(f"{navigation}+four"),
                     ""),
                    (f"{navigation} + EXPO (run expo-{navigation})", f"{navigation}+expo", expo, "")]
        claims.append(compare(planner.get(f"{navigation}+four"), expo,
                              f"four fixed cameras beat one active camera for {navigation} (planner)"))
    write(results, "tableB_planner_cameras.md", "Table B: camera types for the planner agents (houseexpo test)",
          rows_table(entries) + "\n\nClaims:\n\n" + "\n".join(claims), command)

    entries, claims = [], []
    for navigation, title in (("multion", "MultiON"), ("ddppo", "DD-PPO")):
        entries += [entry(f"{navigation}+fixed", title), entry(f"{navigation}+separated", f"{title} + separated"),
                    entry(f"{navigation}+expo", f"{title} + joint (EXPO)")]
        claims += [compare(row(f"{navigation}+expo"), row(f"{navigation}+separated"),
                           f"joint beats separated for {navigation}"),
                   compare(row(f"{navigation}+fixed"), row(f"{navigation}+separated"),
                           f"separated is worse than {navigation} without an active camera")]
    write(results, "tableC_separated.md", "Table C: separated and joint navigation-camera policies (houseexpo test)",
          rows_table(entries) + "\n\nClaims:\n\n" + "\n".join(claims), command)

    entries = [entry("multion+fixed", "MultiON"), entry("multion+enhanced", "enhanced baseline (EXPO's inputs and "
                                                                            "rewards, no camera action)"),
               entry("multion+expo", "MultiON + EXPO")]
    claims = [compare(row("multion+enhanced"), row("multion+fixed"), "the enhanced baseline beats MultiON"),
              compare(row("multion+expo"), row("multion+enhanced"), "EXPO beats the enhanced baseline")]
    write(results, "enhanced_baseline.md", "The enhanced baseline (paper Sec. 4.3, houseexpo test)",
          rows_table(entries) + "\n\nClaims:\n\n" + "\n".join(claims), command)
    names = [line.split()[0] for line in RUNS_FILE.read_text().splitlines() if line.strip() and line[0] != "#"]
    missing = [name for name in names if not (runs / name / "config.json").exists()]
    if missing:
        print(f"not run yet: {', '.join(missing)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
