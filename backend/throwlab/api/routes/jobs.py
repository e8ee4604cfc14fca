"""Analysis jobs: status, stage and percent; retrying a failed one."""

from __future__ import annotations

import sqlite3
from typing import Literal

from fastapi import APIRouter

from throwlab.services import jobs as svc
from throwlab.services.sessions import disk_full_answer

from ..deps import DbDep, PageDep, QueueDep, RunnerDep, ScopeDep
from ..schemas import JobPublic, Page, SafeInt

router = APIRouter(prefix="/jobs", tags=["jobs"])


@router.get("", response_model=Page[JobPublic])
def list_jobs(scope: ScopeDep, db: DbDep, page: PageDep,
              status: Literal["queued", "running", "done", "failed"] | None = None,
              session_id: SafeInt | None = None) -> Page[JobPublic]:
    """Newest first."""
    with db.read() as r:
        rows, total = svc.list_jobs(r, scope, page.limit, page.offset, status, session_id)
    return Page(items=[JobPublic.of(j) for j in rows], total=total, limit=page.limit, offset=page.offset)


@router.get("/{job_id}", response_model=JobPublic)
def get_job(job_id: SafeInt, scope: ScopeDep, db: DbDep) -> JobPublic:
    with db.read() as r:
        return JobPublic.of(svc.get_job(r, scope, job_id))


@router.post("/{job_id}/retry", response_model=JobPublic, status_code=202,
             responses={507: {"description": "the server's disk is full: nothing was queued"}})
def retry_job(job_id: SafeInt, scope: ScopeDep, db: DbDep, queue: QueueDep, runner: RunnerDep) -> JobPublic:
    """Queue a failed job again."""
    try:
        job = svc.retry_job(db, queue, scope, job_id)
    except (OSError, sqlite3.Error) as exc:
        full = disk_full_answer(exc, "the job could not be queued again")
        if full is None:
            raise
        raise full from None
    runner.wake()
    return JobPublic.of(job)
