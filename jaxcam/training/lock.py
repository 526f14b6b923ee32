"""One training process per run directory: an exclusive lock on ``DIR/.train.lock``.

The lock is the kernel's (``fcntl.flock`` on the lock file), not the file's existence: the kernel
drops it when its process ends, however it ends (SIGKILL, a crash, a node reboot), so a lock left
behind by a dead process is never in the way: the next run takes it over and says so. The file holds
the holder's process id and host, for the message that refuses a second process. On a network file
system ``flock`` goes through the server's lock manager (Linux NFS maps it onto POSIX locks).

The holder removes the file when it is done, so a finished run directory holds no lock file. Removing
it races with a process that opened it just before: that process then holds a lock on a file no longer
in the directory, so ``acquire`` checks after locking that the path still names the file it locked, and
starts over if not.
"""

from __future__ import annotations

import errno
import fcntl
import os
import socket
from pathlib import Path

LOCK_FILE = ".train.lock"


class RunDirectoryLocked(ValueError):
    """Another process trains in this run directory (a user error: exit 2)."""


class Lock:
    """The exclusive lock of one run directory, held from ``acquire`` to ``release``."""

    def __init__(self, directory):
        self.path = Path(directory) / LOCK_FILE
        self.descriptor: int | None = None
        self.previous_holder: str | None = None  # what a lock file of a dead process said, when taken over

    def acquire(self) -> None:
        """Take the lock (the directory must exist); ``RunDirectoryLocked`` naming the holder if another
        process has it."""
        while True:
            descriptor = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as error:
                holder = _read(descriptor)
                os.close(descriptor)
                if error.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise
                raise RunDirectoryLocked(
                    f"{self.path.parent} is in use by another training process ({holder or 'process unknown'}, "
                    f"lock {self.path}); wait for it to finish or stop it, or choose another --out") from None
            if _names(self.path, descriptor):
                break
            os.close(descriptor)  # the holder removed the file after we opened it: lock the new one
        self.previous_holder = _read(descriptor) or None
        os.ftruncate(descriptor, 0)
        os.pwrite(descriptor, f"process {os.getpid()} on {socket.gethostname()}\n".encode(), 0)
        self.descriptor = descriptor

    def release(self) -> None:
        """Remove the lock file and drop the lock (removed first, while still held: see the module docstring)."""
        if self.descriptor is None:
            return
        try:
            self.path.unlink(missing_ok=True)
        finally:
            os.close(self.descriptor)
            self.descriptor = None


def _read(descriptor: int) -> str:
    return os.pread(descriptor, 200, 0).decode(errors="replace").strip()


def _names(path: Path, descriptor: int) -> bool:
    """Whether ``path`` is still the file open as ``descriptor``."""
    try:
        return os.stat(path).st_ino == os.fstat(descriptor).st_ino
    except FileNotFoundError:
        return False
