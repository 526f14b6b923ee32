"""``jaxcam.progress``: the bar says "compiling (..., N s so far)" while it waits, its clock restarts afterwards,
and XLA's slow-compile alarm is kept out of the terminal with one line saying so."""

import os
import sys
import time

from jaxcam import progress

ALARM = (b"E1218 18:02:11.123456   4242 slow_operation_alarm.cc:140] \n"
         b"********************************\n"
         b"[Compiling module jit_chunk] Very slow compile? If you want to file a bug, run with envvar "
         b"XLA_FLAGS=--xla_dump_to=/tmp/foo and attach the results.\n"
         b"********************************\n")


class _Bar:
    """The methods of a tqdm bar that ``waiting`` calls, recorded."""

    disable = False
    desc = "training"

    def __init__(self):
        self.descriptions, self.unpaused, self.written = [], 0, []

    def set_description_str(self, text, refresh=True):
        self.descriptions.append(text)

    def unpause(self):
        self.unpaused += 1

    def write(self, text, file=None):
        self.written.append(text)


def test_the_bar_says_compiling_while_it_waits_then_restarts_its_clock():
    bar = _Bar()
    with progress.compiling(bar, hide_alarms=False):
        time.sleep(0.05)
    assert bar.descriptions[0] == "training: compiling (first chunk, 0 s so far)"
    assert bar.descriptions[-1] == "training"  # restored
    assert bar.unpaused == 1  # the compilation counts in neither the rate nor the time left


def test_the_filter_drops_the_alarm_and_passes_the_rest_as_it_comes():
    out = []
    alarm_filter = progress.AlarmFilter(out.append)
    alarm_filter.feed(b"before\n" + ALARM[:40])
    alarm_filter.feed(ALARM[40:] + b"\nafter\n")
    alarm_filter.feed(b"\r 42%|####      | 21/50")  # a bar redrawn, no newline: passed at once
    alarm_filter.close()
    assert b"".join(out) == b"before\nafter\n\r 42%|####      | 21/50" and alarm_filter.alarms == 1


def test_alarms_written_to_the_process_stderr_are_hidden_and_said_in_one_line(capfd):
    with progress.xla_alarms_hidden():
        os.write(2, b"a warning of our own\n" + ALARM)
    sys.stderr.flush()
    err = capfd.readouterr().err
    assert err == "a warning of our own\n" + progress.ALARM_NOTE + "\n"
