"""Progress on the terminal: the bars of the CLIs, what a bar says while XLA compiles, and XLA's alarms.

- ``progress_bar``: a tqdm bar on stderr, or an object with the same methods that shows nothing;
- ``waiting(bar, what)``: while a block runs that the bar cannot count (a compilation, an evaluation in
  the middle of training), the bar says so and how long it has waited, every second; afterwards its
  clock is restarted, so its rate and its time left come from the work measured after the wait;
- ``compiling(bar, what)``: ``waiting`` for a compilation: "compiling (first chunk, 12 s so far)";
- ``xla_alarms_hidden()``: XLA prints ``E... slow_operation_alarm.cc ... Very slow compile? If you want to
  file a bug ...`` when one compilation passes two minutes, which a big program on a CPU does as a matter
  of course; those lines read like a crash next to a bar that says "compiling". While a bar waits, the
  process's stderr goes through a filter that drops them (everything else passes) and says once, in one
  line, that they were hidden.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import threading
import time

# An XLA log line of the alarm (its prefix names the source file), the banner lines around its message
# and the message itself.
_ALARM_LINE = re.compile(rb"slow_operation_alarm|Very slow compile\?|^\*{8,}\s*$")
ALARM_NOTE = ("(XLA's 'Very slow compile?' alarm was hidden: compiling a program this size takes minutes on a CPU; "
              "nothing is wrong)")


class _NoProgress:
    """A bar that shows nothing (``progress_bar(..., enabled=False)``)."""

    disable = True

    def update(self, count=1):
        pass

    def set_postfix(self, **_):
        pass

    def set_description_str(self, *_, **__):
        pass

    def unpause(self):
        pass

    def write(self, text):
        pass

    def close(self):
        pass


def progress_bar(total: int, enabled: bool, description: str, unit: str = "ep", initial: int = 0,
                 unit_scale: bool = False):
    """A tqdm bar on stderr, or an object with the same methods (update, set_postfix,
    set_description_str, unpause, write, close) that shows nothing."""
    if not enabled:
        return _NoProgress()
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc=description, unit=unit, unit_scale=unit_scale, file=sys.stderr)


@contextlib.contextmanager
def waiting(bar, what: str, every: float = 1.0, restart_clock: bool = True, hide_alarms: bool = False):
    """The block's wait shown on ``bar``: its description becomes "<description>: <what>, N s so far"
    (``what`` may hold ``{seconds}`` to place the count itself), refreshed every ``every`` seconds
    from a second thread (the block may be one long call into XLA); then the description is restored.
    ``restart_clock``: the bar's clock restarts after the block (tqdm's ``unpause``), so the wait counts in
    neither its rate nor its time left (a compilation; not the work the bar counts). ``hide_alarms``: XLA's
    slow-compile alarm is filtered out of stderr meanwhile (``xla_alarms_hidden``)."""
    shown = not getattr(bar, "disable", True)
    description = getattr(bar, "desc", "") or ""
    template = what if "{seconds}" in what else what + ", {seconds} s so far"
    start = time.perf_counter()
    stop = threading.Event()

    def show():
        while True:
            seconds = time.perf_counter() - start
            bar.set_description_str(f"{description}: {template.format(seconds=f'{seconds:.0f}')}", refresh=True)
            if stop.wait(every):
                return

    ticker = threading.Thread(target=show, name="progress-waiting", daemon=True) if shown else None
    with xla_alarms_hidden(bar) if hide_alarms else contextlib.nullcontext():
        if ticker is not None:
            ticker.start()
        try:
            yield
        finally:
            stop.set()
            if ticker is not None:
                ticker.join()
                bar.set_description_str(description, refresh=False)
                if restart_clock:
                    bar.unpause()


def compiling(bar, what: str = "first chunk", hide_alarms: bool | None = None):
    """``waiting`` for a compilation: the bar says "compiling (<what>, N s so far)", its clock restarts
    afterwards, and XLA's slow-compile alarm is hidden meanwhile (``hide_alarms`` None: when the bar shows)."""
    shown = not getattr(bar, "disable", True)
    return waiting(bar, f"compiling ({what}, {{seconds}} s so far)",
                   hide_alarms=shown if hide_alarms is None else hide_alarms)


class AlarmFilter:
    """Drops XLA's slow-compile alarm from a byte stream and passes the rest on, as it comes: complete
    lines are checked; an unfinished one (a bar redrawn with a carriage return) passes at once unless
    it could be the start of a log line."""

    def __init__(self, write):
        self.write = write
        self.pending = b""
        self.alarms = 0
        self._dropped_last = False

    def feed(self, data: bytes) -> None:
        self.pending += data
        *lines, self.pending = self.pending.split(b"\n")
        passed = []
        for line in lines:
            if _ALARM_LINE.search(line) or (self._dropped_last and not line.strip()):
                self.alarms += b"slow_operation_alarm" in line
                self._dropped_last = True
                continue
            self._dropped_last = False
            passed.append(line + b"\n")
        # A log line is written whole; what has no newline yet is a bar being redrawn.
        if self.pending and not re.match(rb"^[EWIF]\d|^\*", self.pending):
            passed.append(self.pending)
            self.pending = b""
        if passed:
            self.write(b"".join(passed))

    def close(self) -> None:
        if self.pending:
            self.feed(b"\n")
            self.pending = b""


@contextlib.contextmanager
def xla_alarms_hidden(bar=None):
    """While the block runs, the process's stderr (file descriptor 2, where XLA's C++ logs go) passes
    through an ``AlarmFilter``; afterwards, if an alarm was dropped, one line (``ALARM_NOTE``) says so
    (on ``bar`` when given). Does nothing where stderr can not be redirected."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):
        yield
        return
    read_end, write_end = os.pipe()
    os.dup2(write_end, 2)
    os.close(write_end)
    alarm_filter = AlarmFilter(lambda data: os.write(saved, data))

    def forward():
        while chunk := os.read(read_end, 65536):
            alarm_filter.feed(chunk)
        alarm_filter.close()

    forwarder = threading.Thread(target=forward, name="xla-alarm-filter", daemon=True)
    forwarder.start()
    try:
        yield alarm_filter
    finally:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            sys.stderr.flush()
        os.dup2(saved, 2)  # the pipe's last write end closes: the forwarder reads to its end and stops
        forwarder.join(timeout=10)
        os.close(read_end)
        os.close(saved)
        if alarm_filter.alarms:
            if bar is not None and not getattr(bar, "disable", True):
                bar.write(ALARM_NOTE, file=sys.stderr)
            else:
                print(ALARM_NOTE, file=sys.stderr, flush=True)
