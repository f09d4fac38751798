"""Target locks: ``flock`` on the target's ``.lock`` file, so two runners (threads,
processes or dask workers) never write the same target. The lock file is opened
with ``O_NOFOLLOW``: a symlinked ``.lock`` is refused, never written through."""

from __future__ import annotations

import errno
import fcntl
import os
import stat
from pathlib import Path


class Locked(RuntimeError):
    """The target is being written by another runner."""


class Lock:
    """Exclusive lock on a target: ``flock`` on ``path`` (holding ``pid@host``).

    The OS releases it when the holder dies, so a crashed runner never leaves a
    lock that blocks; the file itself is removed on a clean release. Raises
    :class:`Locked` (a RuntimeError) if another process or thread holds it.
    """

    def __init__(self, path: Path, info: str = ""):
        self.path = Path(path)
        self.info = info          # second line of the file (the runner writes the target's identity)
        self._fd = None

    def __enter__(self):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(20):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_RDWR | os.O_NOFOLLOW, 0o644)
            except OSError as e:
                if e.errno == errno.ELOOP:
                    raise OSError(errno.ELOOP, f"refusing symlinked lock {self.path} (symlinks in a results "
                                               "folder are never followed)") from None
                raise
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                holder = self.holder(self.path) or "another runner"
                raise Locked(f"target is being written by {holder} ({self.path} is locked)") from None
            try:  # the file we locked may have been unlinked by a releasing holder meanwhile
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                try:
                    os.ftruncate(fd, 0)
                    os.write(fd, f"{os.getpid()}@{os.uname().nodename}\n{self.info}".encode())
                except OSError:  # disk full: the flock holds all the same; only the holder's name is lost
                    pass
                self._fd = fd
                return self
            os.close(fd)
        raise Locked(f"could not take lock {self.path}")

    def __exit__(self, *exc):
        if self._fd is not None:
            self.path.unlink(missing_ok=True)
            os.close(self._fd)
            self._fd = None
        return False

    @staticmethod
    def holder(path: Path) -> str | None:
        """``pid@host`` of a live holder of the lock at ``path``, or None if it is free."""
        path = Path(path)
        try:  # O_NONBLOCK: a FIFO planted at the name must not block the reader (status, clean)
            fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
        except OSError:
            return None
        try:
            if not stat.S_ISREG(os.fstat(fd).st_mode):   # not a lock file: nobody holds it
                return None
            try:
                fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
            except BlockingIOError:
                try:
                    first = os.pread(fd, 4096, 0).decode(errors="replace").split("\n", 1)[0].strip()
                    return first or "another runner"
                except OSError:
                    return "another runner"
            fcntl.flock(fd, fcntl.LOCK_UN)
            return None
        finally:
            os.close(fd)
