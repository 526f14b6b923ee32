"""The command line of ``python -m jaxcam.train``: parse the options, train, and turn what went wrong
into one line and an exit status.

Exit status: 0 done; 2 a user error (a bad option, a run directory that can not be used as it is, one
another process trains in), named in one ``error:`` line before anything is built; 1 training stopped
(NaN or infinite weights, a full disk), one ``error:`` line; 130 Ctrl-C and 143 SIGTERM, after the
checkpoint is saved and a line says so.
"""

from __future__ import annotations

import argparse
import sys

import tyro

from jaxcam import compilation_cache
from jaxcam.training.config import TrainConfig
from jaxcam.training.loop import train
from jaxcam.training.presets import PRESETS, preset
from jaxcam.training.run_directory import TrainingFailed
from jaxcam.training.signals import EXIT_INTERRUPTED, EXIT_TERMINATED, Terminated

EXIT_USER_ERROR = 2
EXIT_FAILED = 1

DESCRIPTION = ("python -m jaxcam.train: train the EXPO camera policy with PPO on top of a planner, or an end-to-end "
               "agent. Compiled programs are kept in JAX's persistent compilation cache, so a second run of the "
               "same shapes starts at once: --compilation-cache DIR (default $JAXCAM_COMPILATION_CACHE or "
               "~/.cache/jaxcam/xla), --no-compilation-cache to compile afresh. --preset NAME starts from a named "
               f"config ({', '.join(sorted(PRESETS))}; jaxcam.training.presets) whose fields the other options "
               "change: --preset cpu trains 3 seeds on two CPU cores in under 30 minutes.")


def split_preset(arguments: list[str]) -> tuple[str | None, list[str]]:
    """(the name after --preset, or None; the other arguments). --help lists the preset's values as defaults."""
    parser = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    parser.add_argument("--preset", default=None)
    known, rest = parser.parse_known_args(arguments)
    return known.preset, rest


def parse_arguments(argv=None) -> TrainConfig:
    """The TrainConfig of the command line: the defaults, or those of --preset NAME, changed by the options.
    ValueError for an unknown preset."""
    _, rest = compilation_cache.split_arguments(argv)
    name, rest = split_preset(rest)
    default = TrainConfig() if name is None else preset(name)
    return tyro.cli(TrainConfig, default=default, args=rest, prog="python -m jaxcam.train", description=DESCRIPTION)


def main(argv=None) -> int:
    cache, _ = compilation_cache.split_arguments(argv)
    try:
        config = parse_arguments(argv)  # tyro prints the usage line and exits 2 on unknown options
    except ValueError as error:  # an unknown --preset
        print(f"error: {error}", file=sys.stderr)
        return EXIT_USER_ERROR
    compilation_cache.enable_from_arguments(cache)
    try:
        config.validate()
        summary = train(config)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_USER_ERROR
    except TrainingFailed as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_FAILED
    except Terminated:
        return EXIT_TERMINATED
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    print(summary_line(summary, config.out))
    return 0


def summary_line(summary: dict, out: str) -> str:
    if summary["status"] != "trained":
        done = "; final evaluation written" if summary["status"] == "evaluated" else ""
        return f"run complete: {summary['frames']:,} frames{done}, see {out}"
    last = summary["last"]
    if summary["compile_seconds"] is None:  # the checkpoint was already the last update
        return f"run complete: {summary['frames']:,} frames ({summary['seconds']:.0f} s), see {out}"
    return (f"trained {summary['frames']:,} frames in {summary['seconds']:.0f} s (compilation "
            f"{summary['compile_seconds']:.0f} s); last update: return {last.get('episode_return', 0):.2f}, "
            f"success {last.get('success', 0):.2f}; run directory {out}")
