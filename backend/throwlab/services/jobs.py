"""Jobs as users see them: those of visible sessions; retrying a failed one."""

from __future__ import annotations

from typing import Any

from throwlab.jobs.queue import JobStateError

from .errors import Conflict, NotFound
from .scope import Scope

JOB_SELECT = "SELECT j.*, s.athlete_id AS athlete_id FROM jobs j JOIN sessions s ON s.id = j.session_id"


def get_job(db: Any, scope: Scope, job_id: int) -> Any:
    where, params = scope.athletes_sql("s.athlete_id")
    row = db.execute(f"{JOB_SELECT} WHERE j.id = ? AND {where}", (job_id, *params)).fetchone()
    if row is None:
        raise NotFound(f"job {job_id} not found")
    return row


def list_jobs(db: Any, scope: Scope, limit: int, offset: int, status: str | None = None,
              session_id: int | None = None) -> tuple[list[Any], int]:
    where, params = scope.athletes_sql("s.athlete_id")
    conds, args = [where], list(params)
    if status is not None:
        conds.append("j.status = ?")
        args.append(status)
    if session_id is not None:
        conds.append("j.session_id = ?")
        args.append(session_id)
    w = " AND ".join(conds)
    total = db.execute(f"SELECT count(*) FROM jobs j JOIN sessions s ON s.id = j.session_id WHERE {w}",
                       args).fetchone()[0]
    rows = db.execute(f"{JOB_SELECT} WHERE {w} ORDER BY j.id DESC LIMIT ? OFFSET ?", (*args, limit, offset)).fetchall()
    return rows, total


def check_retry(db: Any, scope: Scope, job_id: int) -> Any:
    """The job, if the user may retry it (whoever may upload for the athlete)."""
    job = get_job(db, scope, job_id)
    scope.require_upload(db, job["athlete_id"])
    return job


def retry_job(db: Any, queue: Any, scope: Scope, job_id: int) -> Any:
    """Queue a failed job again (``db``: the :class:`~throwlab.store.db.Database`; the check, the retry and the
    answer are three short transactions)."""
    with db.read() as r:
        check_retry(r, scope, job_id)
    try:
        queue.retry(job_id)
    except JobStateError as exc:
        raise Conflict(str(exc)) from None
    with db.read() as r:
        return get_job(r, scope, job_id)
