"""Shared timing and result-writing for the benchmark scripts.

A measurement compiles a jitted function once (timed apart as ``compile_seconds``), then runs
it repeatedly on the same inputs until a minimum wall time has passed and reports the
steady-state rate. Results are printed as a table and appended to
``benchmarks/results/<name>.md`` and ``<name>.jsonl`` together with the command, the commit
and the machine, so every number in the repository says where it came from.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import os
import platform
import shlex
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import jax

RESULTS_DIRECTORY = Path(__file__).resolve().parent / "results"


def commit() -> str:
    """The current git commit (with '+dirty' when the tree has changes), or 'unknown'.

    ``JAXCAM_COMMIT`` wins when set: the device machine's copy of the tree carries git
    metadata that can be older than the tree itself (it said 822d762+dirty for 35abc08)."""
    if os.environ.get("JAXCAM_COMMIT", "unknown") != "unknown":
        return os.environ["JAXCAM_COMMIT"]
    try:
        root = Path(__file__).resolve().parent.parent
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], cwd=root, capture_output=True, text=True
        ).stdout.strip()
        return head + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return os.environ.get("JAXCAM_COMMIT", "unknown")


def device_description() -> str:
    """Which accelerator (or CPU, with its core count) the measurement ran on."""
    device = jax.devices()[0]
    if device.platform == "cpu":
        return f"cpu ({os.cpu_count()} cores, {platform.processor() or platform.machine()})"
    return f"{device.platform} ({device.device_kind})"


# Environment variables that change what a benchmark measures; a results file's command carries those that were set
# (a row run with XLA's flags and one without are different programs).
MEASURED_ENVIRONMENT = ("XLA_FLAGS",)


def command_line() -> str:
    """The command that made this run, as one shell line: its ``MEASURED_ENVIRONMENT`` settings, then the module."""
    settings = [f"{name}={shlex.quote(os.environ[name])}" for name in MEASURED_ENVIRONMENT if os.environ.get(name)]
    return " ".join([*settings, *(shlex.quote(part) for part in ["python", "-m", _module_name(), *sys.argv[1:]])])


def _module_name() -> str:
    main = sys.modules.get("__main__")
    spec = getattr(main, "__spec__", None)
    return spec.name if spec is not None else sys.argv[0]


def block(tree):
    return jax.tree_util.tree_map(lambda leaf: leaf.block_until_ready(), tree)


def time_compiled(function: Callable, arguments: tuple, minimum_seconds: float = 1.0, minimum_calls: int = 3):
    """Compile ``function`` on ``arguments`` and time steady-state calls.

    Returns ``(compile_seconds, seconds_per_call)``. ``function`` must be jitted; the first
    call (tracing + compilation + one run) is timed on its own.
    """
    start = time.perf_counter()
    block(function(*arguments))
    compile_seconds = time.perf_counter() - start
    calls = 0
    start = time.perf_counter()
    while True:
        block(function(*arguments))
        calls += 1
        elapsed = time.perf_counter() - start
        if calls >= minimum_calls and elapsed >= minimum_seconds:
            return compile_seconds, elapsed / calls


def bytes_accessed(jitted, arguments) -> float | None:
    """XLA's estimate of the bytes one call reads and writes (its cost analysis), or None."""
    try:
        analysis = jitted.lower(*arguments).compile().cost_analysis()
    except Exception:  # noqa: BLE001 - a backend without cost analysis: the column stays empty
        return None
    if isinstance(analysis, list | tuple):
        analysis = analysis[0] if analysis else None
    return None if not analysis else float(analysis.get("bytes accessed", 0.0)) or None


def device_memory_bytes() -> int | None:
    """Peak bytes in use on the first device, where the backend reports it (GPU), else None."""
    stats = jax.devices()[0].memory_stats() if hasattr(jax.devices()[0], "memory_stats") else None
    if not stats:
        return None
    return int(stats.get("peak_bytes_in_use", stats.get("bytes_in_use", 0)))


def _interrupt(signal_number, frame):
    raise KeyboardInterrupt


@contextlib.contextmanager
def keeping_rows(writer: ResultWriter):
    """Ends the measuring early, keeping the rows so far, when the run is interrupted (a stage's
    time limit in experiments/gpu_session.sh sends SIGINT; a plain ``timeout`` sends SIGTERM, taken
    here the same way: one H100 call lost its rows to it) or a size does not fit in device
    memory; the caller writes them after the ``with``. Both signals get the handler: a process that
    its shell started in the background, or a pytest-xdist worker, ignores SIGINT by default."""
    previous = {number: signal.signal(number, _interrupt) for number in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield
    except KeyboardInterrupt:
        print(f"interrupted: keeping the {len(writer.records)} rows measured", flush=True)
    except jax.errors.JaxRuntimeError as error:
        if "RESOURCE_EXHAUSTED" not in str(error):
            raise
        print(f"out of device memory ({str(error).splitlines()[0][:200]}): keeping the {len(writer.records)} rows "
              "measured; the larger sizes were not run", flush=True)
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)


CUT_OFF = ": cut off (the rows measured before the process was killed, kept by the next run of this benchmark)"


class ResultWriter:
    """Collects records, prints them as a table and writes markdown + JSON lines into ``directory``
    (default ``benchmarks/results``): NAME.md gets one section per run, NAME.jsonl one line per row.

    Each row is also written at once to NAME.partial.md / .partial.jsonl, which ``write`` removes. A
    process killed before ``write`` (a device call's hard limit: ``timeout -k`` sends SIGKILL when a long
    compile or kernel holds off the SIGINT that ``keeping_rows`` catches) leaves them, and the next writer
    of the same name appends them to NAME.md and NAME.jsonl first, its section marked as cut off."""

    def __init__(self, name: str, columns: list[str], directory: Path | None = None):
        self.name = name
        self.columns = columns
        self.directory = Path(directory) if directory is not None else RESULTS_DIRECTORY
        self.records: list[dict] = []
        self.context = {
            "commit": commit(),
            "device": device_description(),
            "command": command_line(),
            "jax": jax.__version__,
            "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        }
        self._keep_cut_off_run()

    def _paths(self, suffix: str = "") -> tuple[Path, Path]:
        return self.directory / f"{self.name}{suffix}.md", self.directory / f"{self.name}{suffix}.jsonl"

    def _keep_cut_off_run(self) -> None:
        """Append the rows a killed run of this benchmark left in NAME.partial.* to NAME.md / .jsonl."""
        for partial, whole in zip(self._paths(".partial"), self._paths(), strict=True):
            if partial.exists():
                with whole.open("a") as handle:
                    handle.write(partial.read_text())
                partial.unlink()
                print(f"kept the rows of a run cut off before it wrote them: appended {partial.name} to {whole.name}")

    def add(self, **record) -> dict:
        full = {**record, "commit": self.context["commit"], "device": self.context["device"],
                "command": self.context["command"]}
        self.records.append(full)
        print(" | ".join(_format(full.get(column)) for column in self.columns), flush=True)
        self.directory.mkdir(parents=True, exist_ok=True)
        markdown, jsonl = self._paths(".partial")
        markdown.write_text(self._section(CUT_OFF))
        jsonl.write_text(self._json_lines())
        return full

    def _section(self, note: str = "") -> str:
        lines = [
            f"## {self.context['date']}: {self.context['device']}{note}",
            "",
            f"Command: `{self.context['command']}`; commit `{self.context['commit']}`; jax {self.context['jax']}.",
            "",
            "| " + " | ".join(self.columns) + " |",
            "|" + "---|" * len(self.columns),
        ]
        lines += ["| " + " | ".join(_format(record.get(c)) for c in self.columns) + " |" for record in self.records]
        return "\n".join(lines) + "\n\n"

    def _json_lines(self) -> str:
        return "".join(json.dumps(record) + "\n" for record in self.records)

    def header(self) -> None:
        print(f"# {self.name}: {self.context['device']}, jax {self.context['jax']}, commit {self.context['commit']}")
        print(" | ".join(self.columns), flush=True)

    def write(self) -> tuple[Path, Path]:
        """Append this run's section and rows (NAME.md, NAME.jsonl); the partial files go."""
        self.directory.mkdir(parents=True, exist_ok=True)
        markdown, jsonl = self._paths()
        with markdown.open("a") as handle:
            handle.write(self._section())
        with jsonl.open("a") as handle:
            handle.write(self._json_lines())
        for partial in self._paths(".partial"):
            partial.unlink(missing_ok=True)
        return markdown, jsonl


def _format(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        if value >= 100:
            return f"{value:,.0f}"
        return f"{value:.3g}"
    return str(value)


def time_training_chunks(run_chunk, runner_state, updates_per_chunk: int, repeats: int):
    """(runner state, compile seconds, seconds per update) of a trainer's compiled chunk
    (``jaxcam.training.setup.chunk_runner``): the first call compiles, the next ``repeats`` are timed."""
    block(runner_state)
    start = time.perf_counter()
    runner_state, _ = run_chunk(runner_state, updates_per_chunk)
    block(runner_state)
    compile_seconds = time.perf_counter() - start
    start = time.perf_counter()
    for _ in range(repeats):
        runner_state, _ = run_chunk(runner_state, updates_per_chunk)
    block(runner_state)
    return runner_state, compile_seconds, (time.perf_counter() - start) / (repeats * updates_per_chunk)
