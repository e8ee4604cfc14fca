"""Sessions: multipart upload (a bundle .zip or the separate files), listing, raw files, re-analysis."""

from __future__ import annotations

import json
import sqlite3
from datetime import datetime
from typing import Annotated
from urllib.parse import quote

from fastapi import APIRouter, File, Form, Response, UploadFile, status

from throwlab.services import sessions as svc

from ..deps import DbDep, PageDep, QueueDep, RawDep, RunnerDep, ScopeDep, SettingsDep
from ..schemas import (
    IsoDate,
    JobPublic,
    Page,
    SafeInt,
    SessionDetail,
    SessionFilePublic,
    SessionPublic,
    SessionStatus,
    UploadResult,
)

router = APIRouter(prefix="/sessions", tags=["sessions"])


@router.post("", response_model=UploadResult, status_code=status.HTTP_202_ACCEPTED, responses={
    409: {"description": "these exact files were already uploaded for this athlete (`session_id` says which)"},
    413: {"description": "the request is larger than the server's upload limit"},
    415: {"description": "wrong file type"},
    422: {"description": "the reader's message: `detail`, and `file`, `line`, `field` where known (the file named "
                         "as sent: the bundle's name, a member's as in the zip)"},
    507: {"description": "the server's disk is full: nothing of the upload was stored"}})
async def upload_session(
        scope: ScopeDep, db: DbDep, runner: RunnerDep, raw: RawDep, settings: SettingsDep,
        bundle: Annotated[UploadFile | None, File(description="a session bundle .zip")] = None,
        files: Annotated[list[UploadFile] | None, File(description="or the bundle's files: upper_arm.csv, "
                                                                   "forearm.csv, optionally session.json, …")] = None,
        athlete_id: Annotated[SafeInt | None, Form(description="whose session (a player: defaults to "
                                                             "themselves)")] = None,
        recorded_at: Annotated[datetime | None, Form(description="when it was recorded (default: now)")] = None,
        setup_id: Annotated[SafeInt | None, Form(description="a sensor setup of that day (recorded_at's own calendar "
                                                         "day, its UTC offset kept; today in UTC without it)")] = None,
        notes: Annotated[str, Form()] = "") -> UploadResult:
    """Upload a session; answers at once (202) with the session and its analysis job (poll ``/jobs/{id}``).

    The files are checked by the reader first: anything wrong stores nothing and answers 4xx with the reader's
    message. The same files uploaded again for the same athlete are recognised by checksum (409). A full disk
    answers 507, and nothing is kept."""
    parts = [svc.UploadedFile(f.filename or "", await f.read()) for f in (files or [])]
    one = svc.UploadedFile(bundle.filename or "bundle.zip", await bundle.read()) if bundle is not None else None
    session, job = await svc.upload_session(db, runner, raw, scope, athlete_id=athlete_id, recorded_at=recorded_at,
                                            setup_id=setup_id, notes=notes, bundle=one, files=parts,
                                            limits=settings.bundle_limits)
    return UploadResult(session=SessionPublic.of(session), job=JobPublic.of(job))


@router.get("", response_model=Page[SessionPublic])
def list_sessions(scope: ScopeDep, db: DbDep, page: PageDep, athlete_id: SafeInt | None = None,
                  status: SessionStatus | None = None, date_from: IsoDate | None = None,
                  date_to: IsoDate | None = None) -> Page[SessionPublic]:
    """Newest first."""
    with db.read() as r:
        rows, total = svc.list_sessions(r, scope, page.limit, page.offset, athlete_id, status, date_from, date_to)
    return Page(items=[SessionPublic.of(s) for s in rows], total=total, limit=page.limit, offset=page.offset)


@router.get("/{session_id}", response_model=SessionDetail)
def get_session(session_id: SafeInt, scope: ScopeDep, db: DbDep) -> SessionDetail:
    with db.read() as r:
        row = svc.get_session(r, scope, session_id)
        files = svc.session_files(r, scope, session_id)
    return SessionDetail(**SessionPublic.of(row).model_dump(),
                         files=[SessionFilePublic(**dict(f)) for f in files],
                         analysis=json.loads(row["analysis_json"]) if row["analysis_json"] else None)


@router.get("/{session_id}/files/{name:path}", response_class=Response,
            responses={200: {"content": {"text/csv": {}, "application/json": {}, "application/octet-stream": {}}}})
def get_session_file(session_id: SafeInt, name: str, scope: ScopeDep, db: DbDep, raw: RawDep) -> Response:
    """One raw file of the session, byte for byte as uploaded."""
    with db.read() as r:
        data = svc.session_file(r, raw, scope, session_id, name)
    media = "text/csv" if name.endswith(".csv") else "application/json" if name.endswith(".json") else \
        "application/octet-stream"
    return Response(data, media_type=media, headers={
        "Content-Disposition": f"attachment; filename*=UTF-8''{quote(name.rsplit('/', 1)[-1])}"})


@router.post("/{session_id}/reanalyze", response_model=JobPublic, status_code=status.HTTP_202_ACCEPTED,
             responses={507: {"description": "the server's disk is full: nothing was queued"}})
def reanalyze(session_id: SafeInt, scope: ScopeDep, db: DbDep, queue: QueueDep, runner: RunnerDep) -> JobPublic:
    """Analyse again from the kept raw files (e.g. after an algorithm update); the new results replace the
    old ones atomically when the job finishes (admins and coaches)."""
    try:
        with db.write() as w:
            job = svc.reanalyze(w, queue, scope, session_id)
    except (OSError, sqlite3.Error) as exc:
        full = svc.disk_full_answer(exc, "the analysis could not be queued")
        if full is None:
            raise
        raise full from None
    runner.wake()
    return JobPublic.of(job)
