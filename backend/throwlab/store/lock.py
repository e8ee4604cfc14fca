"""The data folder: its server lock, and its permissions.

The server lock: one throwlab server per data folder (the single writer, and the proof that jobs left
``running`` by anyone else were interrupted). An exclusive ``flock`` on ``<data dir>/server.lock``, held for
the server's lifetime; the kernel releases it when the process dies, however it dies (kill -9 included), so a
restarted server takes over at once.

Permissions: the database holds password hashes and athletes' health data, the raw files their recordings.
Whatever the process umask (022 is common), the server makes its folders ``0700`` (:func:`make_private_dir`)
and its files ``0600`` (:func:`make_private_file`, ``O_CREAT`` with mode 0600 and an explicit ``chmod``, since
a umask can only take bits away), and tightens what an older version left looser when it starts.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX
    fcntl = None  # type: ignore[assignment]

LOCK_FILE = "server.lock"
log = logging.getLogger("throwlab.store")
#: Modes of the server's folders and files: the owner only.
PRIVATE_DIR_MODE = 0o700
PRIVATE_FILE_MODE = 0o600


def make_private_dir(path: Path) -> bool:
    """Create the folder ``path`` (and missing parents) if needed and make it mode 0700 (owner only), whatever
    the umask. Parents that existed are left alone; parents created here are 0700 too. Returns whether the
    mode had to change (an older or hand-made folder was looser)."""
    path = Path(path)
    create_private_dirs(path)
    return _chmod(path, PRIVATE_DIR_MODE)


def create_private_dirs(path: Path) -> None:
    """Create ``path``'s missing folders (``path`` included), each mode 0700 whatever the umask; folders that
    exist are left as they are (another process may create one at the same time: no error)."""
    missing = []
    p = Path(path)
    while not p.exists() and p != p.parent:
        missing.append(p)
        p = p.parent
    for p in reversed(missing):
        try:
            os.mkdir(p, PRIVATE_DIR_MODE)
        except FileExistsError:
            continue
        os.chmod(p, PRIVATE_DIR_MODE)


def make_private_file(path: Path) -> bool:
    """Make the existing file ``path`` mode 0600 (owner only); returns whether the mode had to change. A file
    missing (e.g. a WAL that was checkpointed away) is no error."""
    try:
        return _chmod(Path(path), PRIVATE_FILE_MODE)
    except FileNotFoundError:
        return False


def _chmod(path: Path, mode: int) -> bool:
    st = path.stat()
    if st.st_mode & 0o7777 == mode:
        return False
    try:
        os.chmod(path, mode)
    except PermissionError:  # not ours (an administrator's folder): say so rather than refuse to start
        log.warning("%s is mode %o and cannot be made %o (owned by uid %d): other local users may read it",
                    path, st.st_mode & 0o7777, mode, st.st_uid)
        return False
    return True


class ServerLockError(RuntimeError):
    """Another server holds the data folder."""


class ServerLock:
    def __init__(self, data_dir: Path) -> None:
        self.path = Path(data_dir) / LOCK_FILE
        self._fd: int | None = None

    def acquire(self) -> "ServerLock":
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, PRIVATE_FILE_MODE)
        if os.fstat(fd).st_mode & 0o7777 != PRIVATE_FILE_MODE:
            os.fchmod(fd, PRIVATE_FILE_MODE)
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
