"""One owner per output directory: an exclusive lock on ``DIR/.lock`` held for a run's lifetime.

``tts-petsc run -o DIR``, ``tts-petsc run --restart DIR`` and ``tts-petsc sweep -o DIR`` (and each
sweep member in its own folder) take the lock on rank 0 before they create, truncate or remove
anything in the directory, and hold it until the process ends.  The lock is ``flock(LOCK_EX)`` on
the file ``DIR/.lock``, which also records the owner (``pid host`` and the command): the kernel
releases an flock when its process ends, however it ends (kill -9 included), so a ``.lock`` file
left behind by a dead run is no obstacle; only a live process holds the lock.  (On a network file
system flock is emulated by byte-range locks, held by the server for the client's lifetime.)

A second process asking for a held lock is refused at once (no waiting): :class:`DirectoryBusy`,
whose message names the directory and the owner's PID and host.
"""
from __future__ import annotations

import fcntl
import os
import socket
import sys
from pathlib import Path

NAME = ".lock"


class DirectoryBusy(RuntimeError):
    """The directory's lock is held by another live process; the message names it."""


def _owner_text(path: Path) -> str:
    try:
        text = path.read_text(errors="replace").split("\n")[0].split()
    except OSError:
        return "another process"
    if len(text) >= 2:
        return f"process {text[0]} on {text[1]}"
    return "another process"


def busy_message(directory, verb="is being written") -> str | None:
    """A refusal if ``directory`` is owned by a live process now, else None (takes no lock)."""
    path = Path(directory) / NAME
    if not path.is_file():
        return None
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC | os.O_NOFOLLOW)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return _busy(directory, path, verb)
        except OSError:
            return None
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def _busy(directory, path, verb) -> str:
    return (f"{shown(directory)} {verb} by {_owner_text(path)} ({shown(path)} is locked): wait for that run "
            f"to end, or choose another directory")


def shown(path) -> str:
    """A path as text that can always be printed (bytes that are not UTF-8 as \\xNN)."""
    return os.fsencode(os.fspath(path)).decode("utf-8", "backslashreplace")


class DirectoryLock:
    """The exclusive lock of ``directory`` (which must exist), taken at construction; raises
    :class:`DirectoryBusy` if a live process holds it.  :meth:`release` (or the end of the
    process) gives it up."""

    def __init__(self, directory, verb="is being written"):
        self.directory = Path(directory)
        self.path = self.directory / NAME
        if self.path.is_symlink() or (self.path.exists() and not self.path.is_file()):
            # (never written through a link: it could point at any file)
            raise OSError(f"{shown(self.path)} is not a regular file: remove it")
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | os.O_NOFOLLOW, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise DirectoryBusy(_busy(self.directory, self.path, verb)) from None
        except OSError:
            os.close(fd)
            raise
        self.fd = fd
        command = " ".join(shown(a) for a in sys.argv)[:500]
        record = f"{os.getpid()} {socket.gethostname()}\n{command}\n".encode()
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, record, 0)
        except OSError:
            pass                   # a full disk: the lock holds all the same, unnamed

    def release(self, remove=False):
        """Give the lock up (``remove``: delete ``.lock`` first, for a directory left empty)."""
        if self.fd is None:
            return
        if remove:
            try:
                os.unlink(self.path)
            except OSError:
                pass
        fd, self.fd = self.fd, None
        try:
            os.close(fd)
        except OSError:
            pass
