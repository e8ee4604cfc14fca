"""Live sessions, the database side (``docs/live_api.md``): create one (the same scope checks as an upload),
get and list them, store the throws found while it streams, and end it (its files, digest and analysis job
in one transaction).

A live session is a ``sessions`` row (status ``live``, source ``live``) plus its ``live_streams`` row (the raw
stream file, relative to the data folder; the ball mass; the parse counts; ``ended_at``). The streaming itself
is :class:`throwlab.api.live_hub.LiveHub`'s; everything here is short SQL run inside the caller's read or write
transaction, so access rules and writes go the way every other service's do.

Who may do what (on top of :mod:`.scope`: a session outside the user's reach is 404):

- create, and stream over the websocket: whoever may upload for the athlete (:meth:`Scope.require_upload`:
  admin, a coach of the team, the linked player — staff 403);
- a server-side serial source, and the serial ports list: admin, coach, staff (they run the bullpen's
  receiver; players never touch the server's hardware);
- end: either of the above.
"""

from __future__ import annotations

import fnmatch
import json
import os
import sqlite3
import stat
import uuid
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

from throwlab.jobs.worker import ThrowRow
from throwlab.store.db import to_utc_iso, utc_now_iso

from .errors import Forbidden, Invalid, NotFound, ServiceError
from .flags import apply_rules
from .results import THROW_COLUMNS
from .sensors import require_setup_of_the_day, setup_calibration
from .scope import Scope
from .throws import THROW_SELECT

#: The session's ``source`` column for live sessions.
LIVE_SOURCE = "live"
#: The names a live session's files get when it ends (the bundle reader reads ``live_stream.txt`` in place
#: of the two CSVs; ``session.json`` holds the athlete's body parameters and the ball mass used live;
#: ``calibration.json`` the setup's sensor calibrations the live analysis applied, if any).
STREAM_FILE = "live_stream.txt"
SESSION_FILE = "session.json"
CALIBRATION_FILE = "calibration.json"
#: Roles that may run a server-side serial source (and list the server's ports).
SERIAL_ROLES = ("admin", "coach", "staff")

LIVE_SELECT = ("SELECT s.*, a.name AS athlete_name, a.body_json AS athlete_body_json, "
               "(SELECT count(*) FROM throws t WHERE t.session_id = s.id) AS n_throws, "
               "(SELECT max(j.id) FROM jobs j WHERE j.session_id = s.id) AS job_id, "
               "ls.path AS live_path, ls.ball_mass_kg AS live_ball_mass_kg, ls.stats_json AS live_stats_json, "
               "ls.created_at AS live_created_at, ls.ended_at AS live_ended_at "
               "FROM sessions s JOIN athletes a ON a.id = s.athlete_id JOIN live_streams ls ON ls.session_id = s.id")
_INSERT_THROW = (f"INSERT INTO throws ({', '.join(THROW_COLUMNS)}) VALUES ({', '.join('?' * len(THROW_COLUMNS))}) "
                 f"ON CONFLICT (session_id, idx) DO NOTHING RETURNING id")


class Gone(ServiceError):
    """The live session has ended: nothing more can be streamed into it."""

    status_code = 410


def stream_path(data_dir: Path, live_dir: Path, session_id: int) -> tuple[str, Path]:
    """(path as stored — relative to the data folder when inside it —, absolute path) of a live session's raw
    stream file."""
    path = Path(live_dir) / f"{session_id}.txt"
    try:
        return path.relative_to(data_dir).as_posix(), path
    except ValueError:
        return str(path.resolve()), path


# ---------------------------------------------------------------------------------------------- reading


def get_live(db: Any, scope: Scope, session_id: int) -> Any:
    """The live session (``LIVE_SELECT`` row) if the user sees it; NotFound otherwise or when the session was
    not recorded live."""
    where, params = scope.athletes_sql("s.athlete_id")
    row = db.execute(f"{LIVE_SELECT} WHERE s.id = ? AND {where}", (session_id, *params)).fetchone()
    if row is None:
        raise NotFound(f"live session {session_id} not found")
    return row


def list_live(db: Any, scope: Scope) -> list[Any]:
    """The user's live sessions whose stream is still open, newest first."""
    where, params = scope.athletes_sql("s.athlete_id")
    return db.execute(f"{LIVE_SELECT} WHERE ls.ended_at IS NULL AND {where} ORDER BY s.created_at DESC, s.id DESC",
                      params).fetchall()


def open_sessions(db: Any) -> list[Any]:
    """Every live session whose stream is still open (no scope: the server's own bookkeeping)."""
    return db.execute(f"{LIVE_SELECT} WHERE ls.ended_at IS NULL ORDER BY s.id").fetchall()


def session_row(db: Any, session_id: int) -> dict | None:
    """The ``LIVE_SELECT`` row of a live session as a dict, without scope (the hub's own bookkeeping)."""
    row = db.execute(f"{LIVE_SELECT} WHERE s.id = ?", (session_id,)).fetchone()
    return None if row is None else dict(row)


def ended_stream_files(db: Any) -> list[tuple[str, int]]:
    """(stream path, stored size) of the ended live sessions whose stream is in the raw store: their files
    in the live folder are leftovers (a crash between the end's commit and the file's removal)."""
    return [(r["path"], r["size"]) for r in db.execute(
        "SELECT ls.path, f.size FROM live_streams ls JOIN session_files f ON f.session_id = ls.session_id "
        "AND f.name = ? WHERE ls.ended_at IS NOT NULL", (STREAM_FILE,))]


def require_stream(db: Any, scope: Scope, session_id: int) -> Any:
    """The live session, if the user may stream into it (upload rights for its athlete) and it is open.

    Raises NotFound (not visible / not live), Forbidden (visible, no upload rights), Gone (ended)."""
    row = get_live(db, scope, session_id)
    scope.require_upload(db, row["athlete_id"])
    if row["live_ended_at"] is not None:
        raise Gone(f"live session {session_id} has ended; its analysis is job {row['job_id']}")
    return row


def check_serial_port(port: str, patterns: tuple[str, ...], *, must_exist: bool = True) -> None:
    """Refuse (Invalid, field ``port``) what is not a serial device path of this machine allowed by
    ``patterns`` (THROWLAB_LIVE_SERIAL_PORTS; the path as given, so /dev/serial/by-id/… symlinks work).
    Pyserial URLs (socket://, rfc2217://) are refused: they would make the server connect anywhere; so are
    terminals (/dev/pts/*, /dev/tty) unless the server's owner allows them: the server would read someone's
    keyboard. With ``must_exist`` false a missing path is accepted (a receiver not plugged in yet: the source
    waits for it), a path that is not a character device never is."""
    if "://" in port or not os.path.isabs(port):
        raise Invalid(f"port must be the absolute path of a serial device of the server (e.g. /dev/ttyUSB0), "
                      f"not {port!r}; GET /api/v1/live/ports lists them", field="port")
    if os.path.normpath(port) != port or "/../" in port + "/":  # a pattern's * also matches "/": no way out
        raise Invalid(f"port must be a plain device path, without '..', '.' or repeated '/' (not {port!r})",
                      field="port")
    if not any(fnmatch.fnmatchcase(port, p) for p in patterns):
        raise Invalid(f"{port} is not among the serial ports this server may open ({', '.join(patterns)}; "
                      f"THROWLAB_LIVE_SERIAL_PORTS)", field="port")
    try:
        st = os.stat(port)
    except OSError as exc:
        if not must_exist and isinstance(exc, FileNotFoundError):
            return
        raise Invalid(f"no serial device at {port} ({exc.strerror}); GET /api/v1/live/ports lists the server's "
                      f"ports", field="port") from None
    if not stat.S_ISCHR(st.st_mode):
        raise Invalid(f"{port} is not a serial device (not a character device)", field="port")


def serial_sources(db: Any) -> list[tuple[int, str, int]]:
    """(session id, port, baud rate) of the open live sessions whose server-side serial source was running
    when the server last stopped (no scope: the server's own bookkeeping)."""
    return [(int(r["session_id"]), r["serial_port"], int(r["serial_baudrate"])) for r in db.execute(
        "SELECT session_id, serial_port, serial_baudrate FROM live_streams WHERE ended_at IS NULL "
        "AND serial_port IS NOT NULL ORDER BY session_id")]


def remember_serial(w: Any, session_id: int, port: str | None, baudrate: int | None = None) -> None:
    """Record the session's running serial source (``port`` None: none runs — stopped on purpose)."""
    w.execute("UPDATE live_streams SET serial_port = ?, serial_baudrate = ? WHERE session_id = ?",
              (port, baudrate if port is not None else None, session_id))


def require_serial_role(scope: Scope) -> None:
    if scope.user.role not in SERIAL_ROLES:
        raise Forbidden("only admins, coaches and staff may use the server's serial ports")


def require_serial(db: Any, scope: Scope, session_id: int) -> Any:
    """The open live session, if the user may run a server-side serial source for it."""
    row = get_live(db, scope, session_id)
    require_serial_role(scope)
    if row["live_ended_at"] is not None:
        raise Gone(f"live session {session_id} has ended; its analysis is job {row['job_id']}")
    return row


def require_end(db: Any, scope: Scope, session_id: int) -> Any:
    """The live session, if the user may end it (stream rights or a serial role); Gone once ended."""
    row = get_live(db, scope, session_id)
    if scope.user.role not in SERIAL_ROLES:
        scope.require_upload(db, row["athlete_id"])
    if row["live_ended_at"] is not None:
        raise Gone(f"live session {session_id} has already ended; its analysis is job {row['job_id']}")
    return row


@dataclass(frozen=True)
class RunInputs:
    """What the hub needs to (re)start a live session's stream.

    athlete_json: the athlete record's body parameters (session.json's ``"athlete"`` format); setup_alignment:
    the sensor setup's alignment (the output contract's ``alignment`` object) or None; calibration: the newest
    calibration of each of the setup's sensors that has one, as a bundle's ``calibration.json`` object
    (``{"upper_arm": {...}, "forearm": {...}}``; None without a setup or calibrations); stored_idx: indices of
    the throws already stored for the session."""

    session_id: int
    athlete_id: int
    path: str
    ball_mass_kg: float
    athlete_json: dict
    setup_alignment: dict | None
    calibration: dict | None
    stored_idx: frozenset[int]
    ended: bool


def run_inputs(db: Any, session_id: int) -> RunInputs:
    row = db.execute("SELECT s.id, s.athlete_id, a.body_json, st.alignment_json, st.upper_arm_sensor_id, "
                     "st.forearm_sensor_id, ls.path, ls.ball_mass_kg, ls.ended_at FROM sessions s "
                     "JOIN athletes a ON a.id = s.athlete_id JOIN live_streams ls ON ls.session_id = s.id "
                     "LEFT JOIN sensor_setups st ON st.id = s.setup_id WHERE s.id = ?", (session_id,)).fetchone()
    if row is None:
        raise NotFound(f"live session {session_id} not found")
    idx = frozenset(r[0] for r in db.execute("SELECT idx FROM throws WHERE session_id = ?", (session_id,)))
    calibration = setup_calibration(db, row["upper_arm_sensor_id"], row["forearm_sensor_id"])
    return RunInputs(session_id=row["id"], athlete_id=row["athlete_id"], path=row["path"],
                     ball_mass_kg=float(row["ball_mass_kg"]), athlete_json=json.loads(row["body_json"]),
                     setup_alignment=json.loads(row["alignment_json"]) if row["alignment_json"] else None,
                     calibration=calibration, stored_idx=idx, ended=row["ended_at"] is not None)


# ---------------------------------------------------------------------------------------------- writing


def _resolve_athlete(db: Any, scope: Scope, athlete_id: int | None) -> Any:
    """The athlete a new session is for (a player may leave it out: their own), with upload rights."""
    aid = athlete_id
    if aid is None:
        if scope.user.role != "player":
            raise Invalid("athlete_id is required", field="athlete_id")
        ids = scope.visible_athlete_ids(db)
        if len(ids) != 1:
            raise Invalid("athlete_id is required" if ids else "your account is not linked to an athlete",
                          field="athlete_id")
        aid = ids[0]
    return scope.require_upload(db, aid)


def create_live(w: Any, scope: Scope, data_dir: Path, live_dir: Path, *, athlete_id: int | None, setup_id: int | None,
                recorded_at: datetime | None, notes: str, ball_mass_kg: float) -> Any:
    """Create a live session and its empty raw stream file, inside the caller's write transaction ``w``.

    The file is created (exclusively, fsynced with its folder) before the transaction commits; if anything
    fails the transaction rolls back and the file is removed, so neither exists without the other.

    Raises:
        NotFound / Forbidden: the athlete (or setup) is not the user's to add to.
        Invalid: no athlete given where one is needed, a setup of another day, a ball mass outside 0–1 kg.
    """
    if not 0.0 <= ball_mass_kg <= 1.0:
        raise Invalid(f"ball_mass_kg must be between 0 and 1 kg, not {ball_mass_kg:g}", field="ball_mass_kg")
    when = to_utc_iso(recorded_at) if recorded_at is not None else utc_now_iso()
    athlete = _resolve_athlete(w, scope, athlete_id)
    if setup_id is not None:
        require_setup_of_the_day(w, setup_id, athlete["id"], recorded_at, field="setup_id")
    now = utc_now_iso()
    cur = w.execute("INSERT INTO sessions (athlete_id, setup_id, recorded_at, source, notes, digest, status, "
                    "upload_warnings, uploaded_by, created_at) VALUES (?, ?, ?, ?, ?, ?, 'live', '[]', ?, ?)",
                    (athlete["id"], setup_id, when, LIVE_SOURCE, notes or "", f"live:{uuid.uuid4().hex}",
                     scope.user.id, now))
    sid = int(cur.lastrowid)
    rel, path = stream_path(data_dir, live_dir, sid)
    w.execute("INSERT INTO live_streams (session_id, path, ball_mass_kg, created_at) VALUES (?, ?, ?, ?)",
              (sid, rel, float(ball_mass_kg), now))
    _create_empty(path)
    try:
        return get_live(w, scope, sid)
    except BaseException:
        path.unlink(missing_ok=True)
        raise


def _create_empty(path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    dfd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dfd)
    finally:
        os.close(dfd)


def store_live_throws(w: Any, session_id: int, throws: list[ThrowRow], version: str,
                      stats_json: str | None = None) -> list[Any]:
    """Store throws found while the session streams (inside ``w``), each once: a throw whose index is already
    stored is skipped. The team's flag rules are applied to the new ones. Nothing is stored once the stream
    has ended (its analysis job replaces the live throws).

    Returns the new throws as ``services.throws.THROW_SELECT`` rows (with ``flagged``)."""
    session = w.execute("SELECT s.* FROM sessions s JOIN live_streams ls ON ls.session_id = s.id "
                        "WHERE s.id = ? AND ls.ended_at IS NULL", (session_id,)).fetchone()
    if session is None:
        return []
    new_ids = []
    for th in throws:
        values = {"session_id": session_id, "athlete_id": session["athlete_id"],
                  "recorded_at": session["recorded_at"], "analysis_version": version, **th.metrics}
        row = w.execute(_INSERT_THROW, tuple(values[c] for c in THROW_COLUMNS)).fetchone()
        if row is None:  # this index is stored already
            continue
        w.execute("INSERT INTO throw_results (throw_id, encoding, result) VALUES (?, 'json+zlib', ?)",
                  (row["id"], th.result_z))
        new_ids.append(row["id"])
    if not new_ids:
        return []
    marks = ", ".join("?" * len(new_ids))
    apply_rules(w, session, w.execute(f"SELECT * FROM throws WHERE id IN ({marks})", new_ids).fetchall())
    if stats_json is not None:
        save_stats(w, session_id, stats_json)
    return w.execute(f"{THROW_SELECT} WHERE t.id IN ({marks}) ORDER BY t.idx", new_ids).fetchall()


def save_stats(w: Any, session_id: int, stats_json: str) -> None:
    w.execute("UPDATE live_streams SET stats_json = ? WHERE session_id = ? AND ended_at IS NULL",
              (stats_json, session_id))


def finish_live(w: Any, queue: Any, session_id: int, user_id: int | None, files: list[tuple[str, str, int]],
                digest: str, stats_json: str) -> int:
    """End a live session inside ``w``: its files (name, sha256, size — already in the raw store), its digest,
    the final stats, ``ended_at``, and its analysis job — the job's insert moves the status from ``live`` to
    ``queued`` (the jobs triggers). Returns the job id.

    Raises Gone when it has ended already (e.g. two ends at once)."""
    row = w.execute("SELECT s.athlete_id, ls.ended_at FROM sessions s JOIN live_streams ls ON ls.session_id = s.id "
                    "WHERE s.id = ?", (session_id,)).fetchone()
    if row is None:
        raise NotFound(f"live session {session_id} not found")
    if row["ended_at"] is not None:
        raise Gone(f"live session {session_id} has already ended")
    w.execute("DELETE FROM session_files WHERE session_id = ?", (session_id,))
    w.execute("INSERT INTO session_files (session_id, name, sha256, size) VALUES "
              + ", ".join("(?, ?, ?, ?)" for _ in files), [v for f in files for v in (session_id, *f)])
    try:  # the same bytes uploaded before for this athlete keep the placeholder digest (the session is not lost)
        w.execute("UPDATE sessions SET digest = ? WHERE id = ?", (digest, session_id))
    except sqlite3.IntegrityError:
        pass
    w.execute("UPDATE live_streams SET ended_at = ?, stats_json = ?, serial_port = NULL, serial_baudrate = NULL "
              "WHERE session_id = ?", (utc_now_iso(), stats_json, session_id))
    return queue.enqueue(w, session_id, user_id)


def job_row(db: Any, job_id: int) -> Any:
    return db.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
