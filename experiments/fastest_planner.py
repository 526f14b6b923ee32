"""Print the ``python -m jaxcam.train`` options of the fastest planner relaxation measured here.

Usage (on the device machine, after ``python -m benchmarks.planner``)::

    python -m experiments.fastest_planner --num-envs 128    # e.g. --relaxation-method sweep --relaxation-unroll 8

Reads the newest ``benchmarks/results/planner.jsonl`` rows of this machine's device at that
number of envs and prints the options of the variant with the most env-steps/s, so a GPU
session can train with what it has just measured (every variant gives exact fields; sweep
unrolls give the same values as the plain sweep).
"""

from __future__ import annotations

import argparse
import json

from benchmarks.harness import RESULTS_DIRECTORY, device_description


def fastest(rows, num_envs: int, device: str) -> dict:
    candidates = [row for row in rows if row["num_envs"] == num_envs and row["device"] == device]
    if not candidates:
        raise SystemExit(f"no planner benchmark rows for {num_envs} envs on {device}; run python -m benchmarks.planner")
    return max(candidates, key=lambda row: row["steps_per_second"])


def options(variant: str) -> str:
    parts = variant.split()  # "occant sweep unroll=8" or "occant lines"
    unroll = next((part.split("=")[1] for part in parts if part.startswith("unroll=")), "1")
    return f"--relaxation-method {parts[1]} --relaxation-unroll {unroll}"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--num-envs", type=int, default=128)
    arguments = parser.parse_args(argv)
    path = RESULTS_DIRECTORY / "planner.jsonl"
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.exists() else []
    print(options(fastest(rows, arguments.num_envs, device_description())["variant"]))


if __name__ == "__main__":
    main()
