"""An exclusive lock on a campaign directory: two campaigns never write one store at once.

The lock is an operating-system advisory lock (``flock``; ``msvcrt.locking`` on Windows) held on
``DIR/campaign.lock`` for as long as the campaign runs. The kernel drops it when its process
ends, however it ends, so a lock file left behind by a killed campaign is detected as stale
(the file is there but nobody holds the lock) and taken over; a pid check could not tell a dead
owner on another host from a live one. The file records the owner's pid, host and start time:
a refused campaign names them, and a take-over reports the stale owner.
"""
from __future__ import annotations

import errno
import json
import os
import socket
import time
from pathlib import Path

try:
    import fcntl
except ImportError:  # Windows
    fcntl = None
    import msvcrt

__all__ = ["DirectoryLock", "DirectoryLocked", "LOCK_NAME", "describe_owner"]

LOCK_NAME = "campaign.lock"
# msvcrt locks a byte range that readers then cannot read: lock one byte far past the record
_WINDOWS_LOCK_OFFSET = 1 << 30


class DirectoryLocked(ValueError):
    """The directory is held by another running campaign."""


def _try_lock(fd: int) -> bool:
    try:
        if fcntl is not None:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        else:
            os.lseek(fd, _WINDOWS_LOCK_OFFSET, os.SEEK_SET)
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
    except OSError as exc:
        if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK, errno.EDEADLK):
            return False
        raise
    return True


def _read_owner(fd: int) -> dict | None:
    os.lseek(fd, 0, os.SEEK_SET)
    raw = os.read(fd, 4096)
    try:
        owner = json.loads(raw)
    except ValueError:
        return None
    return owner if isinstance(owner, dict) else None


def describe_owner(owner: dict | None) -> str:
    if not owner:
        return "an unknown owner"
    started = owner.get("started")
    when = time.strftime(" since %Y-%m-%d %H:%M:%S", time.localtime(started)) if isinstance(started, (int, float)) else ""
    return f"pid {owner.get('pid')} on host {owner.get('host')}{when}"


class DirectoryLock:
    """``with DirectoryLock(dir):`` holds ``dir/campaign.lock`` or raises :class:`DirectoryLocked`.

    ``stale`` is the record of a previous owner whose lock file was left behind (it died
    without releasing), or None.
    """

    def __init__(self, directory, name: str = LOCK_NAME):
        self.path = Path(directory) / name
        self.stale: dict | None = None
        self._fd: int | None = None

    def acquire(self) -> "DirectoryLock":
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                if not _try_lock(fd):
                    owner = _read_owner(fd)
                    raise DirectoryLocked(f"{str(self.path.parent)!r} is in use by another campaign "
                                          f"({describe_owner(owner)}; lock file {self.path})")
                # the previous owner may have released (and unlinked) the file between our open
                # and our lock: then we hold a lock on a name nobody else sees; open again
                if fcntl is None or os.path.exists(self.path) and os.path.samestat(os.fstat(fd), os.stat(self.path)):
                    break
            except BaseException:
                os.close(fd)
                raise
            os.close(fd)
        self.stale = _read_owner(fd)
        record = json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "started": time.time()})
        os.lseek(fd, 0, os.SEEK_SET)
        os.ftruncate(fd, 0)
        os.write(fd, record.encode())
        os.fsync(fd)
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        try:
            # unlink while still holding the lock, so no one takes a lock on a name about to vanish
            os.unlink(self.path)
        except OSError:
            pass
        os.close(fd)

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()
