"""The persistent job queue: the :class:`JobQueue` interface and its SQLite implementation.

A job's life::

    queued ──claim──► running ──finish──► done
      ▲                 │  │
      │   lease expired │  └──fail──► failed ──retry (API)──► queued
      └─────────────────┘     (or queued again while attempts remain, for a failure worth retrying)

- **claim** hands the oldest queued job to a runner (``owner`` = one server instance's id) with a *lease*
  (``lease_expires_epoch``) and counts an attempt. The runner renews the leases of its running jobs
  (**heartbeat**) every lease/4.
- A server that dies leaves ``running`` jobs behind. On start the server takes the data folder's lock
  (:mod:`throwlab.jobs.runner`) and so knows every other owner is dead: **requeue_orphans** puts their jobs
  back at once. While running, **requeue_expired** does the same for any lease that ran out. A job interrupted
  ``max_attempts`` times is failed ("interrupted …") rather than retried forever.
- **finish** stores the results and marks the job done in *one* transaction, and only if the caller still
  owns the lease: a runner whose job was taken over cannot write stale results.

Every method opens its own short write transaction except :meth:`JobQueue.enqueue` and the ``store``
callback of :meth:`JobQueue.finish`, which run inside the caller's transaction (so an upload's session row
and its job commit together). A PostgreSQL queue would implement the same methods (``claim`` as
``UPDATE … WHERE id = (SELECT … FOR UPDATE SKIP LOCKED) RETURNING *``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Protocol

from throwlab.store.db import Database, utc_now_iso

STATUSES = ("queued", "running", "done", "failed")


@dataclass(frozen=True)
class Job:
    id: int
    kind: str
    session_id: int
    status: str
    stage: str
    progress: float
    attempts: int
    max_attempts: int
    error: str | None
    lease_owner: str | None
    lease_expires_epoch: float | None
    created_by: int | None
    created_at: str
    started_at: str | None
    finished_at: str | None
    updated_at: str

    @classmethod
    def from_row(cls, row: Any) -> "Job":
        return cls(**{k: row[k] for k in cls.__dataclass_fields__})


class JobQueue(Protocol):
    """What the server needs of a job queue (see the module docstring for the semantics)."""

    def enqueue(self, tx: Any, session_id: int, created_by: int | None, kind: str = "analyze") -> int: ...
    def get(self, job_id: int) -> Job | None: ...
    def claim(self, owner: str, lease_s: float) -> Job | None: ...
    def heartbeat(self, owner: str, job_ids: Iterable[int], lease_s: float) -> None: ...
    def progress(self, job_id: int, owner: str, stage: str, fraction: float) -> bool: ...
    def finish(self, job_id: int, owner: str, store: Callable[[Any], None]) -> bool: ...
    def fail(self, job_id: int, owner: str, error: str, retryable: bool = False) -> str | None: ...
    def retry(self, job_id: int) -> Job: ...
    def requeue_expired(self, now: float | None = None) -> list[int]: ...
    def requeue_orphans(self, owner: str) -> list[int]: ...
    def release(self, owner: str) -> list[int]: ...


class JobStateError(ValueError):
    """The job is not in a state that allows the operation (e.g. retrying a job that has not failed)."""


class SQLiteJobQueue:
    """:class:`JobQueue` on the ``jobs`` table, through the store's single writer."""

    def __init__(self, db: Database, max_attempts: int = 3) -> None:
        self.db = db
        self.max_attempts = max_attempts

    def enqueue(self, tx: Any, session_id: int, created_by: int | None, kind: str = "analyze") -> int:
        """Queue a job inside the caller's write transaction ``tx``. Raises sqlite3.IntegrityError when the
        session already has a queued or running job (one active job per session)."""
        now = utc_now_iso()
        cur = tx.execute("INSERT INTO jobs (kind, session_id, status, stage, max_attempts, created_by, created_at, "
                         "updated_at) VALUES (?, ?, 'queued', 'waiting for a worker', ?, ?, ?, ?)",
                         (kind, session_id, self.max_attempts, created_by, now, now))
        return int(cur.lastrowid)

    def get(self, job_id: int) -> Job | None:
        with self.db.read() as r:
            row = r.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return Job.from_row(row) if row else None

    def claim(self, owner: str, lease_s: float) -> Job | None:
        """The oldest queued job, now running under ``owner``'s lease; None when the queue is empty."""
        now, now_iso = time.time(), utc_now_iso()
        with self.db.write() as w:
            row = w.execute(
                "UPDATE jobs SET status = 'running', lease_owner = ?, lease_expires_epoch = ?, "
                "attempts = attempts + 1, started_at = ?, stage = 'starting', progress = 0, error = NULL, "
                "updated_at = ? WHERE id = (SELECT id FROM jobs WHERE status = 'queued' ORDER BY id LIMIT 1) "
                "RETURNING *", (owner, now + lease_s, now_iso, now_iso)).fetchone()
        return Job.from_row(row) if row else None

    def heartbeat(self, owner: str, job_ids: Iterable[int], lease_s: float) -> None:
        ids = list(job_ids)
        if not ids:
            return
        with self.db.write() as w:
            w.execute(f"UPDATE jobs SET lease_expires_epoch = ? WHERE status = 'running' AND lease_owner = ? "
                      f"AND id IN ({','.join('?' * len(ids))})", (time.time() + lease_s, owner, *ids))

    def progress(self, job_id: int, owner: str, stage: str, fraction: float) -> bool:
        """Record a running job's stage and progress (0–1); False if ``owner`` no longer holds it."""
        with self.db.write() as w:
            cur = w.execute("UPDATE jobs SET stage = ?, progress = ?, updated_at = ? WHERE id = ? AND "
                            "status = 'running' AND lease_owner = ?",
                            (stage[:200], min(max(float(fraction), 0.0), 1.0), utc_now_iso(), job_id, owner))
            return cur.rowcount == 1

    def finish(self, job_id: int, owner: str, store: Callable[[Any], None]) -> bool:
        """Run ``store(tx)`` and mark the job done, atomically; False (nothing written) if the lease is lost."""
        now = utc_now_iso()
        with self.db.write() as w:
            held = w.execute("SELECT 1 FROM jobs WHERE id = ? AND status = 'running' AND lease_owner = ?",
                             (job_id, owner)).fetchone()
            if not held:
                return False
            store(w)
            w.execute("UPDATE jobs SET status = 'done', stage = 'done', progress = 1, lease_owner = NULL, "
                      "lease_expires_epoch = NULL, finished_at = ?, updated_at = ? WHERE id = ?", (now, now, job_id))
        return True

    def fail(self, job_id: int, owner: str, error: str, retryable: bool = False) -> str | None:
        """Fail a running job (``retryable``: queue it again while attempts remain). Returns the new status, or
        None if ``owner`` no longer held the job."""
        now = utc_now_iso()
        with self.db.write() as w:
            row = w.execute("SELECT attempts, max_attempts FROM jobs WHERE id = ? AND status = 'running' AND "
                            "lease_owner = ?", (job_id, owner)).fetchone()
            if not row:
                return None
            status = "queued" if retryable and row["attempts"] < row["max_attempts"] else "failed"
            w.execute("UPDATE jobs SET status = ?, error = ?, lease_owner = NULL, lease_expires_epoch = NULL, "
                      "stage = CASE WHEN ? = 'failed' THEN 'failed' ELSE 'waiting for a worker' END, "
                      "finished_at = CASE WHEN ? = 'failed' THEN ? END, updated_at = ? WHERE id = ?",
                      (status, error[:4000], status, status, now, now, job_id))
        return status

    def retry(self, job_id: int) -> Job:
        """Queue a failed job again with fresh attempts. Raises JobStateError unless it has failed."""
        now = utc_now_iso()
        with self.db.write() as w:
            row = w.execute("UPDATE jobs SET status = 'queued', attempts = 0, error = NULL, stage = "
                            "'waiting for a worker', progress = 0, finished_at = NULL, updated_at = ? "
                            "WHERE id = ? AND status = 'failed' RETURNING *", (now, job_id)).fetchone()
            if row is None:
                cur = w.execute("SELECT status FROM jobs WHERE id = ?", (job_id,)).fetchone()
                raise JobStateError(f"job {job_id} is {cur['status'] if cur else 'unknown'}; only a failed job "
                                    f"can be retried")
        return Job.from_row(row)

    def _requeue(self, where: str, params: tuple) -> list[int]:
        now = utc_now_iso()
        with self.db.write() as w:
            rows = w.execute(f"SELECT id, attempts, max_attempts FROM jobs WHERE status = 'running' AND {where}",
                             params).fetchall()
            for r in rows:
                if r["attempts"] < r["max_attempts"]:
                    w.execute("UPDATE jobs SET status = 'queued', lease_owner = NULL, lease_expires_epoch = NULL, "
                              "stage = 'interrupted; waiting for a worker', updated_at = ? WHERE id = ?",
                              (now, r["id"]))
                else:
                    w.execute("UPDATE jobs SET status = 'failed', lease_owner = NULL, lease_expires_epoch = NULL, "
                              "stage = 'failed', error = ?, finished_at = ?, updated_at = ? WHERE id = ?",
                              (f"interrupted {r['attempts']} times (the server or its worker stopped while "
                               f"analysing); retry it to try again", now, now, r["id"]))
        return [r["id"] for r in rows]

    def requeue_expired(self, now: float | None = None) -> list[int]:
        """Running jobs whose lease ran out: queued again (or failed after max_attempts)."""
        return self._requeue("lease_expires_epoch < ?", (time.time() if now is None else now,))

    def requeue_orphans(self, owner: str) -> list[int]:
        """Running jobs of any owner but ``owner``: call only while holding the data folder's server lock."""
        return self._requeue("(lease_owner IS NULL OR lease_owner != ?)", (owner,))

    def release(self, owner: str) -> list[int]:
        """On a clean shutdown: ``owner``'s running jobs back to the queue, the attempt not counted."""
        now = utc_now_iso()
        with self.db.write() as w:
            rows = w.execute("UPDATE jobs SET status = 'queued', attempts = max(attempts - 1, 0), lease_owner = NULL, "
                             "lease_expires_epoch = NULL, stage = 'waiting for a worker', updated_at = ? "
                             "WHERE status = 'running' AND lease_owner = ? RETURNING id", (now, owner)).fetchall()
        return [r["id"] for r in rows]
