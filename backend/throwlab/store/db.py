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

A later PostgreSQL store would keep this interface: ``read()`` / ``write()`` yielding a handle that runs SQL.
"""

from __future__ import annotations

import contextlib
import queue
import sqlite3
import threading
from datetime import datetime, timezone
from pathlib import Path
from typing import Iterator

import sqlite_utils

BUSY_TIMEOUT_MS = 10_000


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

    ``isolation_level=None``: no implicit transactions; writers open ``BEGIN IMMEDIATE`` themselves."""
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
    def write(self) -> Iterator[sqlite_utils.Database]:
        """One write transaction (``BEGIN IMMEDIATE`` … ``COMMIT``; ``ROLLBACK`` on any exception)."""
        with self._write_lock:
            if self._closed:
                raise RuntimeError("the database is closed")
            conn = self._writer.conn
            conn.execute("BEGIN IMMEDIATE")
            try:
                yield self._writer
            except BaseException:
                if conn.in_transaction:
                    conn.execute("ROLLBACK")
                raise
            else:
                conn.execute("COMMIT")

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
