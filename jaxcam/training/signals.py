"""Ctrl-C (SIGINT) and SIGTERM, what a cluster scheduler sends before it kills a job, stop a run alike.

``terminate_as_interrupt`` makes SIGTERM raise ``Terminated``, a ``KeyboardInterrupt``, so every place
that saves a checkpoint on a Ctrl-C saves one on a SIGTERM too; ``interrupts_held`` holds both while a
block writes files that must agree (the records and the checkpoint), and raises the first one after.
Neither touches a signal whose handler is not Python's default one (a process started with SIGINT
ignored keeps ignoring it; a host program's own SIGTERM handler stays), nor works outside the main
thread, where Python delivers no signals.
"""

from __future__ import annotations

import contextlib
import signal
import threading

EXIT_INTERRUPTED = 128 + signal.SIGINT  # 130, what a shell reports for a Ctrl-C
EXIT_TERMINATED = 128 + signal.SIGTERM  # 143, what a scheduler expects of a job it terminated


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived: handled as a Ctrl-C (the checkpoint is saved), reported as a termination."""


def _raise_terminated(signal_number, frame):
    raise Terminated


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def terminate_as_interrupt():
    """SIGTERM raises ``Terminated`` during the block (where its handler is the default one)."""
    if not _in_main_thread() or signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        yield
        return
    signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


# The handlers that turn a signal into an exception, and the exception each raises.
_RAISING = {signal.SIGINT: (signal.default_int_handler, KeyboardInterrupt),
            signal.SIGTERM: (_raise_terminated, Terminated)}


@contextlib.contextmanager
def interrupts_held():
    """Hold a Ctrl-C or a SIGTERM until the block is done, then raise it (the first that came): the
    block writes the metrics and the checkpoint that must agree."""
    held = [number for number, (handler, _) in _RAISING.items() if signal.getsignal(number) is handler] \
        if _in_main_thread() else []
    received: list[int] = []
    previous = {number: signal.signal(number, lambda number, frame: received.append(number)) for number in held}
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
    if received:
        raise _RAISING[received[0]][1]
