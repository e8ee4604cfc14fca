"""The data folder's server lock: one throwlab server per data folder (the single writer, and the proof that
jobs left ``running`` by anyone else were interrupted).

An exclusive ``flock`` on ``<data dir>/server.lock``, held for the server's lifetime; the kernel releases it
when the process dies, however it dies (kill -9 included), so a restarted server takes over at once.
"""

from __future__ import annotations

import os
from pathlib import Path

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX
    fcntl = None  # type: ignore[assignment]

LOCK_FILE = "server.lock"


class ServerLockError(RuntimeError):
    """Another server holds the data folder."""


class ServerLock:
    def __init__(self, data_dir: Path) -> None:
        self.path = Path(data_dir) / LOCK_FILE
        self._fd: int | None = None

    def acquire(self) -> "ServerLock":
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                raise ServerLockError(f"another throwlab server is using {self.path.parent} (it holds "
                                      f"{self.path}); stop it first, or give this one its own --db / data folder") \
                    from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
