"""Sessions: upload (checked by the reader in a worker process, then stored in one transaction with its job),
listing, raw files, re-analysis; collecting the raw files no session refers to.

An upload's files are staged, and promoted into the raw store by the transaction that commits the session
(:mod:`throwlab.store.raw`): whatever fails — the reader, a duplicate, a full disk (507), a crash — nothing of
it stays behind. :func:`collect_raw_garbage` removes what crashes and deleted sessions left (at start-up and
every ``THROWLAB_RAW_GC_INTERVAL_S``)."""

from __future__ import annotations

import asyncio
import json
import logging
import sqlite3
import time
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from datetime import datetime
from pathlib import PurePosixPath
from typing import Any

from throwlab.formats.errors import InputError
from throwlab.jobs.worker import AnalysisInputs
from throwlab.store.db import Database, is_disk_full, to_utc_iso, utc_now_iso

from .errors import Conflict, Invalid, NotFound, ServiceError, Unavailable, UnsupportedFile
from .scope import Scope
from .sensors import require_setup_of_the_day, setup_calibration

#: File types accepted as separate bundle files (the sensor CSVs, session.json / calibration.json, notes).
BUNDLE_FILE_SUFFIXES = (".csv", ".json", ".txt")
ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")
#: Raw files checked per transaction by the garbage collector (each batch holds the writer briefly).
GC_BATCH = 500
log = logging.getLogger("throwlab.server")


class InsufficientStorage(ServiceError):
    """The server's disk is full: nothing of the request was stored (HTTP 507)."""

    status_code = 507


@dataclass(frozen=True)
class UploadedFile:
    name: str
    data: bytes


def _session_where(scope: Scope) -> tuple[str, tuple]:
    return scope.athletes_sql("s.athlete_id")


SESSION_SELECT = ("SELECT s.*, a.name AS athlete_name, (SELECT count(*) FROM throws t WHERE t.session_id = s.id) "
                  "AS n_throws, (SELECT max(j.id) FROM jobs j WHERE j.session_id = s.id) AS job_id "
                  "FROM sessions s JOIN athletes a ON a.id = s.athlete_id")


def get_session(db: Any, scope: Scope, session_id: int) -> Any:
    where, params = _session_where(scope)
    row = db.execute(f"{SESSION_SELECT} WHERE s.id = ? AND {where}", (session_id, *params)).fetchone()
    if row is None:
        raise NotFound(f"session {session_id} not found")
    return row


def list_sessions(db: Any, scope: Scope, limit: int, offset: int, athlete_id: int | None = None,
                  status: str | None = None, date_from: Any = None, date_to: Any = None) -> tuple[list[Any], int]:
    where, params = _session_where(scope)
    conds, args = [where], list(params)
    if athlete_id is not None:
        conds.append("s.athlete_id = ?")
        args.append(athlete_id)
    if status is not None:
        conds.append("s.status = ?")
        args.append(status)
    if date_from is not None:
        conds.append("s.recorded_at >= ?")
        args.append(date_from.isoformat())
    if date_to is not None:
        conds.append("s.recorded_at < date(?, '+1 day')")
        args.append(date_to.isoformat())
    w = " AND ".join(conds)
    total = db.execute(f"SELECT count(*) FROM sessions s WHERE {w}", args).fetchone()[0]
    rows = db.execute(f"{SESSION_SELECT} WHERE {w} ORDER BY s.recorded_at DESC, s.id DESC LIMIT ? OFFSET ?",
                      (*args, limit, offset)).fetchall()
    return rows, total


def session_files(db: Any, scope: Scope, session_id: int) -> list[Any]:
    get_session(db, scope, session_id)
    return db.execute("SELECT name, sha256, size FROM session_files WHERE session_id = ? ORDER BY name",
                      (session_id,)).fetchall()


def session_file(db: Any, raw: Any, scope: Scope, session_id: int, name: str) -> bytes:
    """One raw file of a session, verbatim."""
    get_session(db, scope, session_id)
    row = db.execute("SELECT sha256 FROM session_files WHERE session_id = ? AND name = ?", (session_id, name)).fetchone()
    if row is None:
        raise NotFound(f"session {session_id} has no file {name!r}")
    return raw.get(row["sha256"])


def analysis_inputs(db: Database, session_id: int) -> AnalysisInputs:
    """What a job needs to analyse a session: its files, the athlete's body parameters, and its sensor setup's
    alignment and sensor calibrations (see :class:`~throwlab.jobs.worker.AnalysisInputs`)."""
    with db.read() as r:
        files = {row["name"]: row["sha256"] for row in
                 r.execute("SELECT name, sha256 FROM session_files WHERE session_id = ?", (session_id,))}
        a = r.execute("SELECT a.body_json, st.alignment_json, st.upper_arm_sensor_id, st.forearm_sensor_id "
                      "FROM sessions s JOIN athletes a ON a.id = s.athlete_id "
                      "LEFT JOIN sensor_setups st ON st.id = s.setup_id WHERE s.id = ?", (session_id,)).fetchone()
        if a is None:
            return AnalysisInputs(files)
        calibration = setup_calibration(r, a["upper_arm_sensor_id"], a["forearm_sensor_id"])
    return AnalysisInputs(files, json.loads(a["body_json"]),
                          json.loads(a["alignment_json"]) if a["alignment_json"] else None, calibration)


# ------------------------------------------------------------------------------------------------- upload


def _check_file_types(bundle: UploadedFile | None, files: list[UploadedFile]) -> tuple[bytes | None, dict | None, str]:
    """(zip bytes, separate files, source name) after checking the upload's shape and file types."""
    if bundle is not None and files:
        raise Invalid("send either one bundle .zip (field 'bundle') or the separate files (field 'files'), not both")
    if bundle is None and not files:
        raise Invalid("no files: send a bundle .zip as 'bundle', or upper_arm.csv, forearm.csv (and optionally "
                      "session.json) as 'files'")
    if bundle is not None:
        name = PurePosixPath(bundle.name.replace("\\", "/")).name or "bundle.zip"
        if not bundle.data.startswith(ZIP_MAGIC):
            raise UnsupportedFile(f"{name}: wrong file type — not a .zip file; a session bundle is a .zip holding "
                                  f"upper_arm.csv and forearm.csv (or send those files themselves as 'files')",
                                  file=name)
        return bundle.data, None, name
    out: dict[str, bytes] = {}
    for f in files:
        name = PurePosixPath(f.name.replace("\\", "/")).name
        if not name:
            raise Invalid("a file without a name was sent")
        if not name.lower().endswith(BUNDLE_FILE_SUFFIXES):
            if f.data.startswith(ZIP_MAGIC):
                raise UnsupportedFile(f"{name}: a .zip bundle goes in the 'bundle' field, not 'files'", file=name)
            raise UnsupportedFile(f"{name}: wrong file type — a bundle's files are .csv (the sensors), .json "
                                  f"(session.json, calibration.json) or .txt", file=name)
        if name in out:
            raise Invalid(f"{name} was sent twice")
        out[name] = f.data
    return None, out, "uploaded files"


def _parse_recorded_at(recorded_at: datetime | None) -> str:
    if recorded_at is None:
        return utc_now_iso()
    return to_utc_iso(recorded_at)


def _disk_full(source: str) -> InsufficientStorage:
    return InsufficientStorage(f"{source}: the server's disk is full, so the upload could not be stored; nothing of "
                               f"it was kept. Free some disk space on the server (or ask its administrator to), "
                               f"then send it again", file=source)


async def upload_session(db: Database, runner: Any, raw: Any, scope: Scope, *, athlete_id: int | None,
                         recorded_at: datetime | None, setup_id: int | None, notes: str,
                         bundle: UploadedFile | None, files: list[UploadedFile],
                         limits: Any = None) -> tuple[Any, Any]:
    """Check an upload with the reader (in a worker process, its files staged in ``raw``), then store the
    session, its files and its job in one transaction that also promotes the staged files into the store.
    Nothing is stored when anything is wrong. ``limits``: what a bundle may hold
    (:class:`~throwlab.formats.bundle.BundleLimits`, the server's settings; default the reader's).

    Raises:
        NotFound / Forbidden: the athlete (or setup) is not the user's to add to.
        UnsupportedFile: not a zip / not a bundle file type.
        Invalid: what the reader found wrong (``file``, ``line``, ``field`` in ``extra``; the file named as
            the user sent it — the bundle's name, and a member's as in the zip), or a bad setup.
        Conflict: these exact files were already uploaded for this athlete (``session_id`` in ``extra``).
        InsufficientStorage: the disk is full (writing the files or the database); nothing was kept.
    """
    when = _parse_recorded_at(recorded_at)
    zip_bytes, separate, source = _check_file_types(bundle, files)

    def resolve() -> Any:
        with db.read() as r:
            aid = athlete_id
            if aid is None:
                if scope.user.role != "player":
                    raise Invalid("athlete_id is required")
                ids = scope.visible_athlete_ids(r)
                if len(ids) != 1:
                    raise Invalid("athlete_id is required" if ids else "your account is not linked to an athlete")
                aid = ids[0]
            athlete = scope.require_upload(r, aid)
            if setup_id is not None:
                require_setup_of_the_day(r, setup_id, aid, recorded_at)
            return athlete

    athlete = await asyncio.to_thread(resolve)
    upload_id = raw.begin_upload()
    try:
        return await _check_and_store(db, runner, raw, scope, upload_id, athlete, when, setup_id, notes,
                                      zip_bytes, separate, source, limits)
    finally:
        await asyncio.to_thread(raw.discard, upload_id)


async def _check_and_store(db: Database, runner: Any, raw: Any, scope: Scope, upload_id: str, athlete: Any,
                           when: str, setup_id: int | None, notes: str, zip_bytes: bytes | None,
                           separate: dict | None, source: str, limits: Any) -> tuple[Any, Any]:
    try:
        check = await runner.check_upload(zip_bytes, separate, source, limits, staging=upload_id)
    except BrokenProcessPool:
        raise Unavailable("a worker process stopped while checking the upload; please send it again") from None
    except InputError as exc:
        detail = str(exc) if zip_bytes is None or exc.file == source else f"{source}: {exc}"
        raise Invalid(detail, file=exc.file, line=exc.line, field=exc.field) from None
    except OSError as exc:
        if is_disk_full(exc):
            raise _disk_full(source) from None
        raise

    warnings = list(check.warnings)
    if check.athlete_json is not None and check.athlete_json["handedness"] != athlete["handedness"]:
        warnings.append(f"session.json says {check.athlete_json['handedness']}-handed but the athlete record says "
                        f"{athlete['handedness']}-handed; the analysis follows session.json")

    def store() -> tuple[int, int]:
        placed: list = []  # files this upload moved into the store: removed again if the commit fails
        remembered: list[int] = []

        def on_abort() -> None:  # still holding the writer
            raw.unplace(placed)
            for sid in remembered:  # the id is handed out again after a rollback: its hint must go
                runner.forget(sid)

        with db.write(on_abort=on_abort) as w:
            dup = w.execute("SELECT id FROM sessions WHERE athlete_id = ? AND digest = ?",
                            (athlete["id"], check.digest)).fetchone()
            if dup:
                raise Conflict(f"these files were already uploaded as session {dup['id']}; it is not analysed "
                               f"again (re-analyse that session instead)", session_id=dup["id"])
            try:
                cur = w.execute(
                    "INSERT INTO sessions (athlete_id, setup_id, recorded_at, source, notes, digest, status, "
                    "upload_warnings, uploaded_by, created_at) VALUES (?, ?, ?, ?, ?, ?, 'queued', ?, ?, ?)",
                    (athlete["id"], setup_id, when, f"upload:{source}", notes or "", check.digest,
                     json.dumps(warnings), scope.user.id, utc_now_iso()))
            except sqlite3.IntegrityError:
                raise Conflict("these files were just uploaded by someone else") from None
            sid = int(cur.lastrowid)
            w.execute("INSERT INTO session_files (session_id, name, sha256, size) VALUES "
                      + ", ".join("(?, ?, ?, ?)" for _ in check.files),
                      [v for name, sha, size in check.files for v in (sid, name, sha, size)])
            job_id = runner.queue.enqueue(w, sid, scope.user.id)
            # last, under the writer: the garbage collector cannot run between the promotion and the commit
            raw.promote(upload_id, [sha for _, sha, _ in check.files], placed)
            # before the commit: the dispatcher cannot claim the job (it needs the writer) before the hint is there
            runner.remember(sid, check.parsed)
            remembered.append(sid)
        return sid, job_id

    try:
        session_id, job_id = await asyncio.to_thread(store)
    except (OSError, sqlite3.Error) as exc:
        if is_disk_full(exc):
            raise _disk_full(source) from None
        raise
    runner.wake()

    def fetch() -> tuple[Any, Any]:
        with db.read() as r:
            return get_session(r, scope, session_id), r.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()

    return await asyncio.to_thread(fetch)


def disk_full_answer(exc: BaseException, what: str) -> InsufficientStorage | None:
    """The 507 for ``exc`` if it says the disk is full (``what``: what could not be done), else None."""
    if is_disk_full(exc):
        return InsufficientStorage(f"the server's disk is full: {what}. Free some disk space on the server (or ask "
                                   f"its administrator to), then try again")
    return None


def reanalyze(w: Any, queue: Any, scope: Scope, session_id: int) -> Any:
    """Queue a new analysis of a session from its raw files (admin or coach); the results replace the old
    ones atomically when it finishes. Conflict if an analysis is already queued or running."""
    s = get_session(w, scope, session_id)
    scope.require_manage_athlete(w, s["athlete_id"])
    if s["status"] == "live":
        raise Conflict(f"session {session_id} is still being recorded live: end it first (POST "
                       f"/api/v1/live/{session_id}/end); ending it queues its analysis")
    try:
        job_id = queue.enqueue(w, session_id, scope.user.id)
    except sqlite3.IntegrityError:
        raise Conflict(f"session {session_id} already has an analysis queued or running") from None
    return w.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()


# --------------------------------------------------------------------------------------- garbage collection


@dataclass(frozen=True)
class RawGarbageReport:
    """What one collection removed: raw files no session refers to, upload staging folders, ``.partial-``
    files; and how many folder and file modes it tightened (to 0700 / 0600)."""

    files: int
    staging: int
    partials: int
    tightened: int


def collect_raw_garbage(db: Database, raw: Any, grace_s: float, startup: bool = False,
                        now: float | None = None) -> RawGarbageReport:
    """Remove the raw files no session refers to that are older than ``grace_s`` seconds, the ``.partial-``
    files older than that, and upload staging folders (all of them at ``startup``, when no upload can be in
    flight; else those older than ``grace_s`` that no upload of this process is using).

    Safe against concurrent uploads and live sessions (see :mod:`throwlab.store.raw`): each batch is decided
    and deleted while holding the database's writer, which the commit of an upload's files needs too, and a
    file is deleted only if it is still older than the grace period under the raw store's exclusive lock."""
    cutoff = (time.time() if now is None else now) - grace_s
    swept = raw.sweep(cutoff, None if startup else cutoff)
    deleted = 0
    batch: list[str] = []

    def flush() -> int:
        with db.write() as w:
            used = {r[0] for r in w.execute(f"SELECT DISTINCT sha256 FROM session_files WHERE sha256 IN "
                                            f"({','.join('?' * len(batch))})", batch)}
            return len(raw.delete_unused([k for k in batch if k not in used], cutoff))

    for key in raw.keys_older_than(cutoff):
        batch.append(key)
        if len(batch) >= GC_BATCH:
            deleted += flush()
            batch = []
    if batch:
        deleted += flush()
    report = RawGarbageReport(deleted, swept.staging, swept.partials, swept.tightened)
    if deleted or swept.staging or swept.partials:
        log.info("raw store: removed %d file(s) no session refers to, %d upload staging folder(s) and %d partly "
                 "written file(s)", deleted, swept.staging, swept.partials)
    if swept.tightened:
        log.warning("raw store: made %d folder(s) and file(s) readable by the server's user only", swept.tightened)
    return report


async def raw_garbage_loop(db: Database, raw: Any, grace_s: float, interval_s: float) -> None:
    """:func:`collect_raw_garbage` every ``interval_s`` seconds, until cancelled (errors are logged)."""
    while True:
        await asyncio.sleep(interval_s)
        try:
            await asyncio.to_thread(collect_raw_garbage, db, raw, grace_s)
        except asyncio.CancelledError:
            raise
        except Exception:
            log.exception("collecting unreferenced raw files failed")
