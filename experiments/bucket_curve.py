"""Equal-frames training curves, padded against size-bucketed banks (issue 15).

Usage (after ``gpu_session.sh bucketcurve`` trained the two runs of experiments/expo_runs.txt)::

    python -m experiments.bucket_curve --runs experiments/results/runs \\
        --out experiments/results/bucket_curve

Reads the per-seed ``metrics.jsonl`` of ``bucket-curve-padded`` and ``bucket-curve-3buckets`` (the same
EXPO + occant training, several seeds each, at equal frames; only ``--num-buckets`` differs) and
compares, at every logged frame count both runs share, the seed mean of each metric in
``METRICS``. A difference counts as within seed noise when it is under ``--tolerance`` (default
2) standard errors of the difference of two seed means (the seeds' spread of both runs, pooled).
Writes OUT.md (a table every few points and the summary) and OUT.json; OUT.png with matplotlib.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

RUNS = ("bucket-curve-padded", "bucket-curve-3buckets")
METRICS = ("mean_reward", "episode_return", "spl", "success")


def read_seeds(run: Path) -> list[list[dict]]:
    """The metric rows of each seed of a run (OUT/seed-<s>/metrics.jsonl, or OUT/metrics.jsonl for one)."""
    files = sorted(run.glob("seed-*/metrics.jsonl")) or sorted(run.glob("metrics.jsonl"))
    if not files:
        raise FileNotFoundError(f"no metrics.jsonl in {run} or its seed-*/ folders; train it first "
                                "(bash experiments/gpu_session.sh bucketcurve)")
    seeds = []
    for path in files:
        rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
        seeds.append([row for row in rows if "frames" in row and "eval" not in row])
    return seeds


def curves(seeds: list[list[dict]], metric: str) -> dict[int, list[float]]:
    """frames -> the metric of each seed that logged it."""
    by_frames: dict[int, list[float]] = {}
    for rows in seeds:
        for row in rows:
            value = row.get(metric)
            if isinstance(value, int | float) and math.isfinite(value):
                by_frames.setdefault(int(row["frames"]), []).append(float(value))
    return by_frames


def compare(padded: list[list[dict]], bucketed: list[list[dict]], tolerance: float = 2.0) -> dict:
    """Per metric, at each frame count both runs logged with at least 2 seeds: seed means, their
    difference and its standard error; and the share of points within ``tolerance`` standard errors."""
    result = {}
    for metric in METRICS:
        first, second = curves(padded, metric), curves(bucketed, metric)
        points = []
        for frames in sorted(set(first) & set(second)):
            a, b = np.asarray(first[frames]), np.asarray(second[frames])
            if a.size < 2 or b.size < 2:
                continue
            error = math.sqrt(a.var(ddof=1) / a.size + b.var(ddof=1) / b.size)
            difference = float(b.mean() - a.mean())
            within = abs(difference) <= tolerance * error if error > 0 else difference == 0
            points.append({"frames": frames, "padded": float(a.mean()), "padded_sd": float(a.std(ddof=1)),
                           "bucketed": float(b.mean()), "bucketed_sd": float(b.std(ddof=1)),
                           "difference": difference, "standard_error": error,
                           "within_noise": bool(within)})
        within = [point["within_noise"] for point in points]
        result[metric] = {"points": points, "within_noise_share": float(np.mean(within)) if within else None,
                          "seeds": [len(padded), len(bucketed)]}
    return result


def markdown(result: dict, command: str, every: int) -> str:
    lines = [f"Command: `{command}`", "",
             "Seed means (sd) of the training metrics at equal frames, padded bank against 3 size buckets; "
             "\"within noise\": the difference is under the tolerance in standard errors of the difference.", ""]
    for metric, entry in result.items():
        share = entry["within_noise_share"]
        lines += [f"## {metric}", "",
                  f"{entry['seeds'][0]} and {entry['seeds'][1]} seeds; points within seed noise: "
                  + ("-" if share is None else f"{100 * share:.0f} % of {len(entry['points'])}"), "",
                  "| frames | padded | 3 buckets | difference | standard error | within noise |",
                  "|---|---|---|---|---|---|"]
        points = entry["points"]
        shown = points[::every] + ([points[-1]] if points and (len(points) - 1) % every else [])
        for point in shown:
            lines.append(f"| {point['frames']:,} | {point['padded']:.3f} ({point['padded_sd']:.3f}) | "
                         f"{point['bucketed']:.3f} ({point['bucketed_sd']:.3f}) | {point['difference']:+.3f} | "
                         f"{point['standard_error']:.3f} | {'yes' if point['within_noise'] else 'no'} |")
        lines.append("")
    return "\n".join(lines)


def figure(result: dict, path: Path) -> bool:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    fig, axes = plt.subplots(1, len(result), figsize=(4 * len(result), 3.2))
    for axis, (metric, entry) in zip(np.atleast_1d(axes), result.items(), strict=True):
        frames = np.asarray([point["frames"] for point in entry["points"]]) / 1e6
        for key, label in (("padded", "padded bank"), ("bucketed", "3 buckets")):
            mean = np.asarray([point[key] for point in entry["points"]])
            spread = np.asarray([point[f"{key}_sd"] for point in entry["points"]])
            axis.plot(frames, mean, label=label)
            axis.fill_between(frames, mean - spread, mean + spread, alpha=0.25)
        axis.set_title(metric)
        axis.set_xlabel("frames (millions)")
    np.atleast_1d(axes)[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return True


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", default="experiments/results/runs", help="folder holding the two run directories")
    parser.add_argument("--out", default="experiments/results/bucket_curve", help="output path without extension")
    parser.add_argument("--tolerance", type=float, default=2.0, help="standard errors counted as seed noise")
    parser.add_argument("--every", type=int, default=5, help="table row every N logged points")
    arguments = parser.parse_args(argv)
    try:
        padded, bucketed = (read_seeds(Path(arguments.runs) / name) for name in RUNS)
    except FileNotFoundError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    result = compare(padded, bucketed, arguments.tolerance)
    out = Path(arguments.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    command = "python -m experiments.bucket_curve " + " ".join(argv if argv is not None else sys.argv[1:])
    out.with_suffix(".md").write_text(markdown(result, command.strip(), max(1, arguments.every)))
    out.with_suffix(".json").write_text(json.dumps(result, indent=1))
    drawn = figure(result, out.with_suffix(".png"))
    for metric, entry in result.items():
        share = entry["within_noise_share"]
        print(f"{metric}: " + ("no shared points" if share is None else
                               f"{100 * share:.0f} % of {len(entry['points'])} points within seed noise"))
    print(f"written to {out.with_suffix('.md')}" + (" and .png" if drawn else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
