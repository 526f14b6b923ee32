"""JAX's persistent compilation cache for the command lines (issue 27).

The first training chunk and an evaluation sweep compile for minutes on a small CPU; the compiled
programs depend only on the shapes and the static configs, so a second run of the same command
loads them from disk instead (``jax.config`` ``jax_compilation_cache_dir``). The CLIs call
``enable`` with the directory of ``--compilation-cache`` (``add_argument``), default
``$JAXCAM_COMPILATION_CACHE`` or ``~/.cache/jaxcam/xla``; ``--no-compilation-cache`` turns it off.
Benchmarks leave it off: they time compilation.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import jax

ENVIRONMENT_VARIABLE = "JAXCAM_COMPILATION_CACHE"
# Programs that compile faster than this are not written (the cache would fill with small ones).
MIN_COMPILE_SECONDS = 1.0


def default_directory() -> Path:
    """``$JAXCAM_COMPILATION_CACHE``, else ``~/.cache/jaxcam/xla``."""
    return Path(os.environ.get(ENVIRONMENT_VARIABLE) or Path.home() / ".cache" / "jaxcam" / "xla")


def enable(directory: str | Path | None = None) -> Path:
    """Turn the persistent cache on for this process, in ``directory`` (default ``default_directory()``);
    returns the directory. Call it before the first compilation."""
    path = Path(directory) if directory is not None else default_directory()
    path.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path


def add_argument(parser: argparse.ArgumentParser) -> None:
    """``--compilation-cache DIR`` and ``--no-compilation-cache`` on a CLI's parser."""
    parser.add_argument("--compilation-cache", default=None, metavar="DIR",
                        help=f"directory of JAX's persistent compilation cache, so a second run of the same shapes "
                             f"starts at once (default ${ENVIRONMENT_VARIABLE} or ~/.cache/jaxcam/xla)")
    parser.add_argument("--no-compilation-cache", action="store_true",
                        help="compile everything afresh, without reading or writing the persistent cache")


def enable_from_arguments(arguments) -> Path | None:
    """``enable`` as the options of ``add_argument`` ask; None when turned off."""
    if arguments.no_compilation_cache:
        return None
    return enable(arguments.compilation_cache)


HELP = (" Compiled programs are kept in JAX's persistent compilation cache, so a second run of the same shapes "
        f"starts sooner: --compilation-cache DIR (default ${ENVIRONMENT_VARIABLE} or ~/.cache/jaxcam/xla), "
        "--no-compilation-cache to compile afresh.")


def split_arguments(argv=None) -> tuple[argparse.Namespace, list[str]]:
    """(the options of ``add_argument``, the other arguments: the CLI's own). The cache is no part of a
    CLI's config (a run's config.json, resuming): the same command computes alike with it or without."""
    parser = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    add_argument(parser)
    return parser.parse_known_args(sys.argv[1:] if argv is None else list(argv))
