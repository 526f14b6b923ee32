"""``metrics.jsonl``: the run's journal of records, one JSON object a line, and its repair on resume.

Each line is one record (a PPO update, or a periodic evaluation: ``{"update", "frames", "eval"}``),
written whole and ended by a newline. Appends are fsynced before the checkpoint that covers them, and
an append that fails (a full disk) is cut back off, so the file only ever ends in a whole line unless
the process died inside the write: a last line without its newline is **torn**, and any line that is
not a JSON object is **damaged**.

Every checkpoint keeps a copy of the journal as it stood (``checkpoint.npz``, see
``run_directory``). On resume ``repair`` compares the file with that copy: the lines the checkpoint
covers are kept if they are intact and restored from the copy if not, the lines past it are dropped
(the updates they logged are redone from the checkpoint), and each thing it finds is reported in one
line. A checkpoint written before checkpoints kept a copy can not restore anything; what is wrong is
then still reported, and damaged lines are kept as they are (they are not ours to delete).
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

from jaxcam import checkpoint

METRICS_FILE = "metrics.jsonl"


@dataclasses.dataclass(frozen=True)
class Parsed:
    """The lines of a journal's text: ``lines`` the whole ones (newline-ended), ``records`` the record
    of each (None where it is damaged), ``torn`` the text of a last line without its newline ("" if none)."""

    lines: tuple[str, ...]
    records: tuple[dict | None, ...]
    torn: str


def parse(text: str) -> Parsed:
    *whole, torn = text.split("\n")
    lines = tuple(line for line in whole if line)
    return Parsed(lines, tuple(_record(line) for line in lines), torn)


def _record(line: str) -> dict | None:
    try:
        record = json.loads(line)
    except json.JSONDecodeError:
        return None
    return record if isinstance(record, dict) else None


def read(path) -> str:
    path = Path(path)
    return path.read_text(errors="replace") if path.exists() else ""


def records(path) -> list[dict]:
    """The intact records of the journal at ``path`` (none if it is missing)."""
    return [record for record in parse(read(path)).records if record is not None]


def append(path, records_to_add) -> str:
    """Append ``records_to_add`` (dicts) to the journal at ``path`` and wait until they are on disk; the
    text appended. If the write fails (a full disk), what it wrote is cut off again before the error
    goes on: the file ends where it ended."""
    text = "".join(json.dumps(record) + "\n" for record in records_to_add)
    # Unbuffered: a buffer would keep what a failed write left and write it after the cut.
    descriptor = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        size = os.fstat(descriptor).st_size
        try:
            data = memoryview(text.encode())
            while data:
                data = data[os.write(descriptor, data):]
            os.fsync(descriptor)
        except BaseException as error:
            os.ftruncate(descriptor, size)
            if isinstance(error, OSError) and error.filename is None:  # a failed write() names no file: name it
                raise OSError(error.errno, error.strerror, str(path)) from error
            raise
    finally:
        os.close(descriptor)
    return text


def update_of(record: dict | None) -> int | None:
    return record.get("update") if isinstance(record, dict) else None


def repair(path, copy: str | None, update: int, since_checkpoint: bool = True) -> tuple[str, list[str]]:
    """(the journal's text to resume from, one line for each thing found wrong) for the journal at
    ``path``, resumed at update ``update`` from a checkpoint whose copy of the journal is ``copy``
    (None: the checkpoint has none; the file is then checked on its own). ``since_checkpoint`` False: the
    run has no checkpoint yet (``copy`` is then ""), and restarts from its seed.

    The text holds the lines the checkpoint covers: the file's own when they equal the copy, else the
    copy's. The lines past the checkpoint are left out: their updates are redone from it."""
    path = Path(path)
    parsed = parse(read(path))
    since = f"the checkpoint (update {update})" if since_checkpoint else "the run's start (it has no checkpoint yet)"
    if copy is not None:
        return _against_copy(path, parsed, parse(copy), update, since)
    return _on_its_own(path, parsed, update, since)


def _against_copy(path: Path, parsed: Parsed, kept: Parsed, update: int, since: str) -> tuple[str, list[str]]:
    notes = []
    covered = len(kept.lines)
    text = "".join(line + "\n" for line in kept.lines)
    differing = next((number for number, line in enumerate(kept.lines)
                      if number >= len(parsed.lines) or parsed.lines[number] != line), None)
    if differing is not None:
        if differing < len(parsed.lines):
            what = f"line {differing + 1} is damaged" if parsed.records[differing] is None else \
                f"line {differing + 1} differs from the checkpoint's copy"
        elif differing == len(parsed.lines) and parsed.torn:
            what = f"its last line (line {differing + 1}) was cut short (a crash while it was written)"
        else:
            what = f"it ends at line {len(parsed.lines)}, before the {covered} lines the checkpoint covers"
        notes.append(f"{path}: {what}; its first {covered} lines (to update {update}) are restored from the "
                     "checkpoint's copy")
    elif parsed.torn or len(parsed.lines) > covered:
        notes.append(f"{path}: {_describe(parsed.records[covered:], parsed.torn)} after {since}: dropped, the "
                     "updates are redone from there")
    return text, notes


def _on_its_own(path: Path, parsed: Parsed, update: int, since: str) -> tuple[str, list[str]]:
    notes = []
    kept = [(line, record) for line, record in zip(parsed.lines, parsed.records, strict=True)
            if record is None or (update_of(record) or 0) <= update]
    damaged = [number + 1 for number, record in enumerate(parsed.records) if record is None]
    if damaged:
        one = len(damaged) == 1
        notes.append(f"{path}: line{'' if one else 's'} {', '.join(map(str, damaged))} {'is' if one else 'are'} "
                     "damaged and the checkpoint keeps no copy to restore from (it was written before checkpoints "
                     f"did): kept as {'it is' if one else 'they are'}")
    logged = {update_of(record) for _, record in kept if record is not None and "eval" not in record}
    missing = [number for number in range(1, update + 1) if number not in logged]
    if missing and update > 0:
        notes.append(f"{path}: the records of {_span(missing)} are missing and the checkpoint keeps no copy of them")
    dropped = [record for record in parsed.records if record is not None and (update_of(record) or 0) > update]
    if dropped or parsed.torn:
        notes.append(f"{path}: {_describe(dropped, parsed.torn)} after {since}: dropped, the updates are redone "
                     "from there")
    return "".join(line + "\n" for line, _ in kept), notes


def _describe(records, torn: str) -> str:
    """What lines past a checkpoint hold, in words: "the records of updates 3-4 and a last line cut short ..."."""
    updates = sorted({update_of(record) for record in records if update_of(record) is not None})
    damaged = sum(record is None for record in records)
    parts = [f"the records of {_span(updates)}"] if updates else []
    if damaged:
        parts.append(f"{damaged} damaged line{'s' if damaged > 1 else ''}")
    if torn:
        parts.append("a last line cut short (a crash while it was written)")
    return " and ".join(parts)


def _span(updates) -> str:
    updates = list(updates)
    if len(updates) == 1:
        return f"update {updates[0]}"
    return f"updates {updates[0]}-{updates[-1]}" if updates == list(range(updates[0], updates[-1] + 1)) else \
        "updates " + ", ".join(map(str, updates))


def rewrite(path, text: str) -> None:
    """Replace the journal at ``path`` by ``text``, atomically."""
    checkpoint.write_text(path, text)
