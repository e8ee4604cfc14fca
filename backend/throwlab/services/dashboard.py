"""What the dashboard's pages need in one query each: the roster, a session's throws with their chain timing,
the flag queue with names and loads. Every query goes through :meth:`Scope.athletes_sql`."""

from __future__ import annotations

import json
import zlib
from datetime import datetime, timedelta, timezone
from typing import Any

from .scope import Scope
from .throws import throw_result_json


def roster(db: Any, scope: Scope, now: datetime | None = None) -> list[dict]:
    """Each visible athlete: last session, throws in the last 7 days, latest and highest peak elbow varus
    torque, open flags."""
    since = ((now or datetime.now(timezone.utc)) - timedelta(days=7)).isoformat()
    where, params = scope.athletes_sql("a.id")
    rows = db.execute(f"""
        SELECT a.id, a.name, a.handedness, t.name AS team_name,
          (SELECT max(s.recorded_at) FROM sessions s WHERE s.athlete_id = a.id) AS last_session_date,
          (SELECT count(*) FROM throws th WHERE th.athlete_id = a.id AND th.recorded_at >= ?) AS throws_last_7_days,
          (SELECT th.peak_elbow_varus_torque_nm FROM throws th WHERE th.athlete_id = a.id
             ORDER BY th.recorded_at DESC, th.start_s DESC LIMIT 1) AS latest_peak_varus_nm,
          (SELECT max(th.peak_elbow_varus_torque_nm) FROM throws th WHERE th.athlete_id = a.id)
             AS highest_peak_varus_nm,
          (SELECT count(*) FROM flags f WHERE f.athlete_id = a.id AND f.resolved_at IS NULL) AS open_flags
        FROM athletes a JOIN teams t ON t.id = a.team_id
        WHERE {where} ORDER BY a.name""", (since, *params)).fetchall()
    return [dict(r) for r in rows]


def session_throws(db: Any, scope: Scope, session_id: int) -> list[dict]:
    """The session's throws (metrics) with each throw's chain timing from its stored result; NotFound for a
    session that does not exist or is outside the scope (not an empty list: ids do not leak)."""
    scope.session(db, session_id)
    where, params = scope.athletes_sql("th.athlete_id")
    rows = db.execute(f"""
        SELECT th.*, EXISTS(SELECT 1 FROM flags f WHERE f.throw_id = th.id AND f.resolved_at IS NULL) AS flagged,
               r.result AS result
        FROM throws th JOIN throw_results r ON r.throw_id = th.id
        WHERE th.session_id = ? AND {where} ORDER BY th.idx""", (session_id, *params)).fetchall()
    out = []
    for r in rows:
        d = {k: r[k] for k in r.keys() if k != "result"}
        d["index"] = d.pop("idx")
        d["flagged"] = bool(d["flagged"])
        d["timing"] = json.loads(zlib.decompress(r["result"]))["timing"]
        out.append(d)
    return out


def throw_detail(db: Any, scope: Scope, throw_id: int) -> tuple[Any, bytes, str]:
    """(metrics row, result JSON bytes, athlete name) — NotFound outside the scope."""
    row, result = throw_result_json(db, scope, throw_id)
    name = db.execute("SELECT name FROM athletes WHERE id = ?", (row["athlete_id"],)).fetchone()["name"]
    return row, result, name


def flag_queue(db: Any, scope: Scope, limit: int = 500) -> list[dict]:
    """Open flags across the visible athletes, newest first, with the athlete, the throw's load and who."""
    where, params = scope.athletes_sql("f.athlete_id")
    rows = db.execute(f"""
        SELECT f.id, f.throw_id, f.session_id, f.athlete_id, f.source, f.rule, f.reason, f.value, f.threshold,
               f.created_at, a.name AS athlete_name, u.name AS created_by_name,
               th.peak_elbow_varus_torque_nm, th.recorded_at
        FROM flags f JOIN athletes a ON a.id = f.athlete_id
             LEFT JOIN users u ON u.id = f.created_by LEFT JOIN throws th ON th.id = f.throw_id
        WHERE f.resolved_at IS NULL AND {where}
        ORDER BY f.created_at DESC, f.id DESC LIMIT ?""", (*params, limit)).fetchall()
    return [dict(r) for r in rows]
