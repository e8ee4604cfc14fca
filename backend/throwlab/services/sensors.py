"""Sensors (serial numbers, calibration history) and sensor setups (an athlete's placement for a day)."""

from __future__ import annotations

import hashlib
import json
import sqlite3
from datetime import date, datetime, timezone
from typing import Any

from throwlab.formats.errors import InputError
from throwlab.store.db import utc_now_iso

from .errors import Conflict, Forbidden, Invalid, NotFound
from .scope import Scope

CALIBRATION_NAME = "calibration"


# -------------------------------------------------------------------------------------------- sensors


def list_sensors(db: Any, scope: Scope, limit: int, offset: int, team_id: int | None = None) -> tuple[list[Any], int]:
    where, params = scope.teams_sql("s.team_id")
    if team_id is not None:
        where, params = f"{where} AND s.team_id = ?", (*params, team_id)
    total = db.execute(f"SELECT count(*) FROM sensors s WHERE {where}", params).fetchone()[0]
    rows = db.execute(f"SELECT s.*, (SELECT max(c.id) FROM sensor_calibrations c WHERE c.sensor_id = s.id) "
                      f"AS calibration_id FROM sensors s WHERE {where} ORDER BY s.id LIMIT ? OFFSET ?",
                      (*params, limit, offset)).fetchall()
    return rows, total


def get_sensor(db: Any, scope: Scope, sensor_id: int) -> Any:
    where, params = scope.teams_sql("s.team_id")
    row = db.execute(f"SELECT s.*, (SELECT max(c.id) FROM sensor_calibrations c WHERE c.sensor_id = s.id) "
                     f"AS calibration_id FROM sensors s WHERE s.id = ? AND {where}", (sensor_id, *params)).fetchone()
    if row is None:
        raise NotFound(f"sensor {sensor_id} not found")
    return row


def create_sensor(w: Any, scope: Scope, team_id: int, serial: str, model: str) -> Any:
    scope.team(w, team_id)
    if not scope.can_manage_athletes:
        raise Forbidden("only a coach of the team or an admin may register sensors")
    if not serial.strip():
        raise Invalid("a sensor needs its serial number")
    try:
        cur = w.execute("INSERT INTO sensors (team_id, serial, model, created_at) VALUES (?, ?, ?, ?)",
                        (team_id, serial.strip(), model.strip(), utc_now_iso()))
    except sqlite3.IntegrityError:
        raise Conflict(f"a sensor with serial {serial.strip()!r} is already registered") from None
    return get_sensor(w, scope, cur.lastrowid)


def _validate_calibration(obj: Any) -> None:
    """One IMU's calibration in the format of :mod:`throwlab.formats.calibration_json`."""
    if not isinstance(obj, dict):
        raise Invalid("a calibration is a JSON object (one IMU: gyroscope / accelerometer / magnetometer)")
    try:
        from throwlab.formats.calibration_json import parse_imu_calibration
    except ImportError:  # the reader is not there: accept any object, as the bundle reader would keep it
        return
    try:
        parse_imu_calibration(obj, CALIBRATION_NAME)
    except InputError as exc:
        raise Invalid(str(exc), field=exc.field) from None


def add_calibration(w: Any, scope: Scope, sensor_id: int, calibration: Any) -> Any:
    get_sensor(w, scope, sensor_id)
    if not scope.can_manage_athletes:
        raise Forbidden("only a coach of the team or an admin may calibrate sensors")
    _validate_calibration(calibration)
    text = json.dumps(calibration, sort_keys=True, separators=(",", ":"))
    cur = w.execute("INSERT INTO sensor_calibrations (sensor_id, calibration_json, sha256, created_at, created_by) "
                    "VALUES (?, ?, ?, ?, ?)", (sensor_id, text, hashlib.sha256(text.encode()).hexdigest(),
                                               utc_now_iso(), scope.user.id))
    return w.execute("SELECT * FROM sensor_calibrations WHERE id = ?", (cur.lastrowid,)).fetchone()


def list_calibrations(db: Any, scope: Scope, sensor_id: int, limit: int, offset: int) -> tuple[list[Any], int]:
    get_sensor(db, scope, sensor_id)
    total = db.execute("SELECT count(*) FROM sensor_calibrations WHERE sensor_id = ?", (sensor_id,)).fetchone()[0]
    rows = db.execute("SELECT * FROM sensor_calibrations WHERE sensor_id = ? ORDER BY id DESC LIMIT ? OFFSET ?",
                      (sensor_id, limit, offset)).fetchall()
    return rows, total


# --------------------------------------------------------------------------------------------- setups


def create_setup(w: Any, scope: Scope, athlete_id: int, day: date, upper_arm_sensor_id: int | None,
                 forearm_sensor_id: int | None, placement: dict) -> Any:
    """A placement for ``day``; the sensors must be visible to the user and of the athlete's team."""
    athlete = scope.require_upload(w, athlete_id)
    for sid in (upper_arm_sensor_id, forearm_sensor_id):
        if sid is not None:
            s = get_sensor(w, scope, sid)
            if s["team_id"] != athlete["team_id"]:
                raise Invalid(f"sensor {sid} belongs to another team")
    cur = w.execute("INSERT INTO sensor_setups (athlete_id, date, upper_arm_sensor_id, forearm_sensor_id, "
                    "placement_json, created_at, created_by) VALUES (?, ?, ?, ?, ?, ?, ?)",
                    (athlete_id, day.isoformat(), upper_arm_sensor_id, forearm_sensor_id,
                     json.dumps(placement or {}), utc_now_iso(), scope.user.id))
    return get_setup(w, scope, cur.lastrowid)


def get_setup(db: Any, scope: Scope, setup_id: int) -> Any:
    where, params = scope.athletes_sql("s.athlete_id")
    row = db.execute(f"SELECT s.* FROM sensor_setups s WHERE s.id = ? AND {where}", (setup_id, *params)).fetchone()
    if row is None:
        raise NotFound(f"sensor setup {setup_id} not found")
    return row


def list_setups(db: Any, scope: Scope, limit: int, offset: int, athlete_id: int | None = None,
                day: date | None = None) -> tuple[list[Any], int]:
    where, params = scope.athletes_sql("s.athlete_id")
    if athlete_id is not None:
        where, params = f"{where} AND s.athlete_id = ?", (*params, athlete_id)
    if day is not None:
        where, params = f"{where} AND s.date = ?", (*params, day.isoformat())
    total = db.execute(f"SELECT count(*) FROM sensor_setups s WHERE {where}", params).fetchone()[0]
    rows = db.execute(f"SELECT s.* FROM sensor_setups s WHERE {where} ORDER BY s.date DESC, s.id DESC "
                      f"LIMIT ? OFFSET ?", (*params, limit, offset)).fetchall()
    return rows, total


def require_setup_of_the_day(db: Any, setup_id: int, athlete_id: int, recorded_at: datetime | None,
                             field: str | None = None) -> Any:
    """The athlete's sensor setup ``setup_id`` if it is for the day the session was recorded: that day is
    ``recorded_at``'s own calendar date as the client sent it (its UTC offset kept: a coach's evening is still
    their day; a naive time counts as UTC), or today in UTC without ``recorded_at``.

    Raises NotFound (no such setup for the athlete), Invalid (a setup of another day)."""
    setup = db.execute("SELECT * FROM sensor_setups WHERE id = ? AND athlete_id = ?", (setup_id, athlete_id)).fetchone()
    extra = {"field": field} if field else {}
    if setup is None:
        raise NotFound(f"sensor setup {setup_id} not found for athlete {athlete_id}", **extra)
    day = (recorded_at.date() if recorded_at is not None else datetime.now(timezone.utc).date()).isoformat()
    if setup["date"] != day:
        raise Invalid(f"sensor setup {setup_id} is for {setup['date']}; this session is recorded on {day} (a setup "
                      f"is reused only on its own day)", **extra)
    return setup


def setup_calibration(db: Any, upper_arm_sensor_id: int | None, forearm_sensor_id: int | None) -> dict | None:
    """The newest calibration of each of a setup's sensors that has one, as a bundle's ``calibration.json``
    object (``{"upper_arm": {...}, "forearm": {...}}``), or None when neither has one."""
    out = {}
    for imu, sensor_id in (("upper_arm", upper_arm_sensor_id), ("forearm", forearm_sensor_id)):
        if sensor_id is None:
            continue
        row = db.execute("SELECT calibration_json FROM sensor_calibrations WHERE sensor_id = ? ORDER BY id DESC "
                         "LIMIT 1", (sensor_id,)).fetchone()
        if row is not None:
            out[imu] = json.loads(row["calibration_json"])
    return out or None
