"""SQLite connections: one writer, many readers, WAL.

The single-writer discipline
----------------------------
SQLite allows one writing transaction at a time. Instead of letting many connections race for the write
lock (and fail with ``database is locked`` under load), the server process owns exactly **one writer
connection**, guarded by a ``threading.Lock``: every write — a route's insert, a job's progress, a finished
analysis — runs as ``with db.write() as w: ...`` which takes the lock, opens ``BEGIN IMMEDIATE`` and commits
(or rolls back on any exception) at the end. Writes are short: CPU-heavy work (parsing, analysis, compressing
results) happens before the transaction, in worker processes.

Worker processes never open the database. They compute and return rows to the server process, which writes
them through the writer (see :mod:`throwlab.jobs.runner`); progress reaches the server through a queue.

Readers take a connection from a small pool (``with db.read() as r: ...``, ``query_only``, one read transaction
per block); in WAL mode they see the last committed state and never block the writer or each other.

``synchronous=FULL``: a commit is on disk when it returns (an acknowledged upload survives a power cut, not
just a crash). ``busy_timeout`` covers the rare other process (the ``throwlab demo`` seeding, a backup).

A transaction that does not commit — an exception inside the block, or a failing ``COMMIT`` (a full disk
answers ``SQLITE_FULL`` at commit time as readily as during a statement) — is rolled back before the writer
is handed on, so one failed write never leaves the writer inside a transaction that every later
``BEGIN IMMEDIATE`` would trip over. ``write(on_abort=...)`` runs a clean-up step (still holding the writer) in
that case: an upload removes the raw files it had just moved into the store.

Files: the database and its ``-wal`` / ``-shm`` are mode 0600 whatever the umask (SQLite gives the WAL and the
shared-memory file the database file's mode when it creates them; :func:`connect` creates the database file
with mode 0600 and tightens looser modes left by older versions).

A full disk: :func:`is_disk_full` recognises it (``ENOSPC`` / ``EDQUOT``, ``SQLITE_FULL``), and
:class:`DiskReserve` keeps a few megabytes allocated beside the database to give back when it happens, so
the server can still record what failed (a job's error) instead of failing to say so.

A later PostgreSQL store would keep this interface: ``read()`` / ``write()`` yielding a handle that runs SQL.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import queue
import sqlite3
import threading
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable, Iterator

import sqlite_utils

from .lock import PRIVATE_FILE_MODE, make_private_file

BUSY_TIMEOUT_MS = 10_000
#: The files SQLite keeps beside a database (WAL mode; ``-journal`` only from a rollback-journal past).
SIDE_FILES = ("-wal", "-shm", "-journal")
log = logging.getLogger("throwlab.store")


def is_disk_full(exc: BaseException) -> bool:
    """Whether ``exc`` says the disk (or the user's quota) is full: ``OSError`` ENOSPC / EDQUOT, or SQLite's
    ``SQLITE_FULL`` ("database or disk is full")."""
    if isinstance(exc, OSError):
        return exc.errno in (errno.ENOSPC, errno.EDQUOT)
    if isinstance(exc, sqlite3.Error):
        code = getattr(exc, "sqlite_errorcode", None)
        return (code is not None and code & 0xFF == sqlite3.SQLITE_FULL) or "disk is full" in str(exc)
    return False


def utc_now_iso() -> str:
    """Now as the store writes times: ISO 8601 UTC to the second, ``2024-05-01T17:03:00Z``."""
    return datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def to_utc_iso(dt: datetime) -> str:
    """``dt`` in the store's time format (naive datetimes are taken as UTC)."""
    if dt.tzinfo is None:
        dt = dt.replace(tzinfo=timezone.utc)
    return dt.astimezone(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def connect(path: str | Path, *, readonly: bool = False) -> sqlite3.Connection:
    """A connection with the project's pragmas: WAL, foreign keys, busy timeout, rows as ``sqlite3.Row``.

    ``isolation_level=None``: no implicit transactions; writers open ``BEGIN IMMEDIATE`` themselves. A writing
    connection first makes the database file (creating it) and its side files mode 0600."""
    if not readonly:
        _private_database_files(Path(path))
    conn = sqlite3.connect(str(path), timeout=BUSY_TIMEOUT_MS / 1000, isolation_level=None,
                           check_same_thread=False)
    conn.row_factory = sqlite3.Row
    conn.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")
    conn.execute("PRAGMA foreign_keys = ON")
    if readonly:
        conn.execute("PRAGMA query_only = ON")
    else:
        mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
        if str(mode).lower() != "wal":
            raise RuntimeError(f"{path}: could not switch SQLite to WAL mode (got {mode})")
        conn.execute("PRAGMA synchronous = FULL")
    return conn


def _private_database_files(path: Path) -> None:
    """Create ``path`` with mode 0600 if missing (SQLite would create it 0644 under a 022 umask, and give its
    WAL and shared-memory files the same mode); tighten the modes of an existing database and its side files."""
    if str(path) == ":memory:" or str(path).startswith("file:"):
        return
    fd = os.open(path, os.O_RDWR | os.O_CREAT, PRIVATE_FILE_MODE)
    try:
        if os.fstat(fd).st_mode & 0o7777 != PRIVATE_FILE_MODE:
            os.fchmod(fd, PRIVATE_FILE_MODE)
            log.warning("%s: made readable by its owner only (mode 0600)", path)
    finally:
        os.close(fd)
    for suffix in SIDE_FILES:
        make_private_file(path.with_name(path.name + suffix))


def wrap(conn: sqlite3.Connection) -> sqlite_utils.Database:
    """sqlite-utils' handle on a connection (table helpers; ``execute`` joins an open transaction)."""
    return sqlite_utils.Database(conn, execute_plugins=False)


class Database:
    """The server's database: one writer connection under a lock, a pool of reader connections.

    Thread-safe; use from route handlers (thread pool) and from ``asyncio.to_thread`` in async code."""

    def __init__(self, path: str | Path, *, readers: int = 16) -> None:
        self.path = Path(path)
        self._writer = wrap(connect(self.path))
        self._write_lock = threading.Lock()
        self._readers: queue.LifoQueue[sqlite_utils.Database] = queue.LifoQueue()
        self._n_readers = 0
        self._max_readers = readers
        self._pool_lock = threading.Lock()
        self._closed = False

    @contextlib.contextmanager
    def write(self, on_abort: Callable[[], None] | None = None) -> Iterator[sqlite_utils.Database]:
        """One write transaction (``BEGIN IMMEDIATE`` … ``COMMIT``). On any exception inside the block, and when
        the ``COMMIT`` itself fails (a full disk, a deferred constraint), the transaction is rolled back, then
        ``on_abort()`` runs (still holding the writer; its own errors are logged, not raised) and the exception
        propagates."""
        with self._write_lock:
            if self._closed:
                raise RuntimeError("the database is closed")
            conn = self._writer.conn
            conn.execute("BEGIN IMMEDIATE")
            try:
                yield self._writer
                conn.execute("COMMIT")
            except BaseException:
                if conn.in_transaction:
                    try:
                        conn.execute("ROLLBACK")
                    except sqlite3.Error:  # SQLite rolls back by itself on the errors that make ROLLBACK fail
                        log.exception("ROLLBACK failed")
                if on_abort is not None:
                    try:
                        on_abort()
                    except Exception:
                        log.exception("cleaning up after a failed write transaction failed")
                raise

    @contextlib.contextmanager
    def read(self) -> Iterator[sqlite_utils.Database]:
        """A reader connection (``query_only``) from the pool, for one request: one read transaction, so every
        query inside sees the same committed snapshot (a count and its page agree)."""
        handle = self._take_reader()
        try:
            handle.conn.execute("BEGIN")
            yield handle
        finally:
            if handle.conn.in_transaction:
                handle.conn.execute("ROLLBACK")
            self._readers.put(handle)

    def _take_reader(self) -> sqlite_utils.Database:
        try:
            return self._readers.get_nowait()
        except queue.Empty:
            pass
        with self._pool_lock:
            if self._n_readers < self._max_readers:
                self._n_readers += 1
                return wrap(connect(self.path, readonly=True))
        return self._readers.get(timeout=30)

    def close(self) -> None:
        with self._write_lock:
            self._closed = True
            self._writer.conn.close()
        while True:
            try:
                self._readers.get_nowait().conn.close()
            except queue.Empty:
                break


class DiskReserve:
    """A file of ``size`` allocated bytes on the database's disk, given back when the disk is full.

    With the disk full, SQLite cannot append even the one page that marks a job failed to its WAL: the job
    would stay ``running`` with nobody able to say why. The job runner calls :meth:`release` when a write fails
    with a full disk, so the failure itself can be recorded, and :meth:`ensure` later (every heartbeat) to make
    the reserve again once there is room. Blocks are allocated for real (``posix_fallocate``; zeros written
    where the file system cannot), so deleting the file frees them."""

    #: 4 MiB: a thousand 4 kB pages of WAL, far more than recording a few failures takes.
    DEFAULT_BYTES = 4 * 1024 * 1024

    def __init__(self, path: Path, size: int = DEFAULT_BYTES) -> None:
        self.path = Path(path)
        self.size = int(size)

    @classmethod
    def beside(cls, db_path: Path, folder: Path, size: int = DEFAULT_BYTES) -> "DiskReserve | None":
        """A reserve ``folder/disk_reserve`` if ``folder`` is on the database's file system (else None: it would
        free the wrong disk)."""
        try:
            same = os.stat(folder).st_dev == os.stat(Path(db_path).resolve().parent).st_dev
        except OSError:
            return None
        return cls(Path(folder) / "disk_reserve", size) if same else None

    def ensure(self) -> bool:
        """Make the reserve if it is missing; True if it is in place (False: no room for it yet)."""
        try:
            if self.path.stat().st_size >= self.size:
                return True
        except FileNotFoundError:
            pass
        tmp = self.path.with_name(self.path.name + ".new")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, PRIVATE_FILE_MODE)
            try:
                os.fchmod(fd, PRIVATE_FILE_MODE)
                try:
                    os.posix_fallocate(fd, 0, self.size)
                except OSError as exc:
                    if exc.errno not in (errno.EOPNOTSUPP, errno.EINVAL, errno.ENOSYS):
                        raise
                    chunk = bytes(1024 * 1024)
                    for offset in range(0, self.size, len(chunk)):
                        os.write(fd, chunk[:min(len(chunk), self.size - offset)])
                os.fsync(fd)
            finally:
                os.close(fd)
            os.replace(tmp, self.path)
            return True
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            if not is_disk_full(exc):
                log.warning("could not make the disk reserve %s: %s", self.path, exc)
            return False

    def release(self) -> bool:
        """Delete the reserve (freeing its blocks); True if it was there."""
        try:
            self.path.unlink()
        except FileNotFoundError:
            return False
        return True
