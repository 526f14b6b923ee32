"""Rebuild every table and figure of RESULTS.md from the committed run files; print the rest.

Command::

    python -m experiments.paper            # run every CPU step, then print the GPU / long commands
    python -m experiments.paper --list     # list the steps and what each writes, run nothing
    python -m experiments.paper --steps expo-tables planner-tables

The CPU steps need no GPU and no trained policy (only the small files committed under
``experiments/results/``) and take a few minutes on a laptop CPU:

- ``planner-tables``: the rule-camera tables (``table3_*.md``, ``spin_check.md``) and their
  exploration-curve figures, re-rendered from their ``.json`` (no evaluation is re-run);
- ``expo-tables``: ``python -m experiments.expo_tables --runs experiments/results/runs`` (Tables 1,
  2, 3 with EXPO, motor use, ``all_runs.md``, ``expo_learning_curves.png``);
- ``partial-curves``: the learning curves of the stopped runs (``PARTIAL_RUNS``);
- ``ppo-cartpole``: ``python -m experiments.ppo_cartpole`` into ``build/paper/`` (retrains, a few minutes; needs
  gymnax), then says whether it learned what ``experiments/results/ppo_cartpole.json`` records, seed by seed;
- ``scene-gallery``, ``rgbd-example``, ``pictures``: the pictures in ``docs/images/``.

Everything the steps write into the tree is fixed by the code, the committed files and the seeds (the
tables' headers name the device their evaluations ran on; the pictures play seeded episodes), so a run
on a fresh clone leaves ``git status`` clean; what depends on the machine (training times, the commit)
goes to ``build/paper/``.

Everything else (the evaluations behind the rule-camera tables, the training runs, the reward
term tables that need trained policies, the benchmarks) needs a GPU or a long CPU run: its
command, read from the header of the table it makes, is printed at the end. A step whose optional
dependency (matplotlib, gymnax) is missing is skipped with a message, not failed.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

RESULTS = Path("experiments/results")
IMAGES = Path("docs/images")
# Where a step writes what depends on the machine (times, the commit): outside the tracked tree, so that a run of
# every step leaves `git status` clean.
SCRATCH = Path("build/paper")
# The stopped runs kept for their learning signal: directory -> (curves, a label each); a several-seed
# run's curves are its seeds' directories.
PARTIAL_RUNS = {
    "expo_occant_h100_partial": ((".",), ("EXPO + occant (H100, stopped at 688k frames)",)),
    "expo_cpu_10x_partial": (("seed-0", "seed-1", "seed-2"),
                             ("seed 0 (--preset cpu, 10x frames, stopped at 240k)", "seed 1", "seed 2")),
}


@dataclass(frozen=True)
class Step:
    name: str
    command: str  # the equivalent shell command
    writes: str
    run: Callable[[Path, Path], None]  # (results, images) -> None


class Skipped(Exception):
    """A step that cannot run here (an optional dependency is missing)."""


def _need(module: str, extra: str) -> None:
    try:
        __import__(module)
    except ImportError as error:
        raise Skipped(f"{module} is not installed (pip install -e \".[{extra}]\")") from error


# Tables whose JSON holds evaluation summaries but whose markdown and picture another script draws (its own
# command rebuilds them): re-rendering them as evaluation tables would overwrite both.
OWN_RENDERERS = ("python -m experiments.cpu_preset",)


def evaluation_tables(results: Path) -> list[Path]:
    """The ``.json`` files of ``experiments/results`` written by ``jaxcam.evaluate.write_results``."""
    found = []
    for path in sorted(results.glob("*.json")):
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        rows = data.get("results") if isinstance(data, dict) else None
        if not rows or "command" not in data or str(data["command"]).startswith(OWN_RENDERERS):
            continue
        if all(isinstance(r, dict) and "agent" in r and "curves" in r for r in rows):
            found.append(path)
    return found


def _planner_tables(results: Path, images: Path) -> None:
    _need("matplotlib", "viz")
    from jaxcam.evaluate import write_results
    from jaxcam.viz import curves_figure

    for path in evaluation_tables(results):
        data = json.loads(path.read_text())
        out = path.with_suffix("")
        write_results(data["results"], out, data["command"])
        curves_figure(data["results"], out.with_suffix(".png"))
        print(f"written {out.with_suffix('.md')}, {out.with_suffix('.png')}")


def _expo_tables(results: Path, images: Path) -> None:
    from experiments import expo_tables

    argv = ["--runs", str(RESULTS / "runs")]
    if results != RESULTS:
        argv += ["--results", str(results)]
    if expo_tables.main(argv) != 0:
        raise RuntimeError("experiments.expo_tables failed")


def _partial_curves(results: Path, images: Path) -> None:
    _need("matplotlib", "viz")
    from jaxcam.viz import learning_curves_figure

    for name, (curves, labels) in PARTIAL_RUNS.items():
        (results / name).mkdir(parents=True, exist_ok=True)
        learning_curves_figure([RESULTS / name / curve for curve in curves], results / name / "learning_curves.png",
                               labels=list(labels))
        print(f"written {results / name / 'learning_curves.png'}")


def _ppo_cartpole(results: Path, images: Path) -> None:
    """Retrains into the scratch folder (its times and commit are the machine's, not the tree's) and checks the
    learning numbers against the committed table."""
    _need("gymnax", "test")
    _need("matplotlib", "viz")
    from experiments import ppo_cartpole

    out = SCRATCH / "ppo_cartpole"
    ppo_cartpole.main(["--out", str(out)])
    committed = RESULTS / "ppo_cartpole.json"
    found = ppo_cartpole.differences(json.loads(out.with_suffix(".json").read_text()),
                                     json.loads(committed.read_text()))
    if found:
        print(f"   differs from {committed} (another CPU or JAX version rounds floats otherwise; "
              f"`python -m experiments.ppo_cartpole` rewrites it): " + "; ".join(found))
    else:
        print(f"   reproduces {committed}: every seed learns the same (the times are this machine's, in {out}.md)")


def _scene_gallery(results: Path, images: Path) -> None:
    _need("matplotlib", "viz")
    from experiments import scene_gallery

    images.mkdir(parents=True, exist_ok=True)
    saved = sys.argv
    sys.argv = ["scene_gallery.py", "--output", str(images / "scenes.png")]
    try:
        scene_gallery.main()
    finally:
        sys.argv = saved


def _rgbd_example(results: Path, images: Path) -> None:
    _need("matplotlib", "viz")
    from experiments import rgbd_example

    images.mkdir(parents=True, exist_ok=True)
    rgbd_example.OUT = images / "rgbd_example.png"
    rgbd_example.main()


def _pictures(results: Path, images: Path) -> None:
    _need("matplotlib", "viz")
    from experiments import pictures

    images.mkdir(parents=True, exist_ok=True)
    pictures.IMAGES = images
    pictures.main()


STEPS = (
    Step("planner-tables", "(re-render) jaxcam.evaluate.write_results on experiments/results/*.json",
         "experiments/results/table3_*.md/.png, spin_check.md/.png", _planner_tables),
    Step("expo-tables", "python -m experiments.expo_tables --runs experiments/results/runs",
         "experiments/results/table1_planners.md, table2_ablations.md, table3_with_expo.md, motor_use.md, "
         "all_runs.md, expo_learning_curves.png", _expo_tables),
    Step("partial-curves", "jaxcam.viz.learning_curves_figure on experiments/results/{" + ",".join(PARTIAL_RUNS) + "}",
         ", ".join(f"experiments/results/{name}/learning_curves.png" for name in PARTIAL_RUNS), _partial_curves),
    Step("ppo-cartpole", f"python -m experiments.ppo_cartpole --out {SCRATCH}/ppo_cartpole",
         f"{SCRATCH}/ppo_cartpole.md/.json/.png (checked against experiments/results/ppo_cartpole.json)",
         _ppo_cartpole),
    Step("scene-gallery", "python -m experiments.scene_gallery --output docs/images/scenes.png",
         "docs/images/scenes.png", _scene_gallery),
    Step("rgbd-example", "python -m experiments.rgbd_example", "docs/images/rgbd_example.png", _rgbd_example),
    Step("pictures", "python -m experiments.pictures",
         "docs/images/trajectory_occant_fixed.png, trajectory_occant_heuristic.png, episode.gif", _pictures),
)

# Tables the CPU steps above rebuild; every other table's command is printed for a GPU / long run.
_REBUILT = re.compile(r"^(table1_planners|table2_ablations|table3_with_expo|motor_use|all_runs|ppo_cartpole)\.md$")

GPU_STEPS = (
    ("training runs of experiments/expo_runs.txt (GPU; then the expo-tables step)",
     "bash experiments/gpu_session.sh train"),
    ("benchmarks (GPU)", "bash experiments/gpu_session.sh bench benchtrain"),
    ("MJX embodiment and noise rows, MJX benchmark (GPU; the mjx extra's wheels in .whl)",
     "ROBUSTNESS_CHECKPOINT=runs/expo-occant bash experiments/gpu_session.sh benchmjx robustness"),
)


def recorded_commands(results: Path = RESULTS) -> list[tuple[str, str]]:
    """(table, command) for every committed table not rebuilt by a CPU step, from its header."""
    found = []
    for path in sorted(results.glob("*.md")):
        if _REBUILT.match(path.name):
            continue
        match = re.search(r"^Command: `([^`]+)`", path.read_text(), re.MULTILINE)
        if match:
            found.append((str(path), match.group(1)))
    return found


def list_steps(results: Path = RESULTS) -> str:
    lines = ["CPU steps (run by default; names for --steps):"]
    for step in STEPS:
        lines.append(f"  {step.name:<15} {step.command}\n  {'':<15} writes {step.writes}")
    lines.append("\nGPU or long runs (printed, not run; the table headers name them):")
    for what, command in GPU_STEPS:
        lines.append(f"  {what}:\n    {command}")
    for table, command in recorded_commands(results):
        lines.append(f"  {table}:\n    {command}")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m experiments.paper", description=__doc__.split("\n\n")[0])
    parser.add_argument("--list", action="store_true", help="list the steps and the GPU commands; run nothing")
    parser.add_argument("--steps", nargs="+", choices=[step.name for step in STEPS], default=None,
                        help="run only these CPU steps (default: all)")
    parser.add_argument("--results", default=str(RESULTS),
                        help=f"where the tables are read and written (default {RESULTS}; the runs are always "
                             f"read from {RESULTS / 'runs'})")
    parser.add_argument("--images", default=str(IMAGES), help=f"where the pictures go (default {IMAGES})")
    arguments = parser.parse_args(argv)
    if arguments.list:
        print(list_steps(Path(arguments.results)))
        return 0
    results, images = Path(arguments.results), Path(arguments.images)
    chosen = [step for step in STEPS if arguments.steps is None or step.name in arguments.steps]
    failed, skipped = [], []
    for step in chosen:
        print(f"== {step.name}: {step.command}", flush=True)
        start = time.perf_counter()
        try:
            step.run(results, images)
        except Skipped as reason:
            print(f"   skipped: {reason}", flush=True)
            skipped.append(step.name)
            continue
        except Exception as error:  # report and go on: one broken step must not hide the others
            print(f"   FAILED: {type(error).__name__}: {error}", file=sys.stderr, flush=True)
            failed.append(step.name)
            continue
        print(f"   done in {time.perf_counter() - start:.0f} s", flush=True)
    if arguments.steps is None:
        print("\nStill to run elsewhere (GPU or long CPU runs):")
        for what, command in GPU_STEPS:
            print(f"  {what}:\n    {command}")
        for table, command in recorded_commands(results if results.exists() else RESULTS):
            print(f"  {table}:\n    {command}")
    if skipped:
        print(f"skipped (optional dependency missing): {', '.join(skipped)}")
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
