"""Flags on throws: manual (staff, coaches, admins; with a note) and rule-based.

Rules (per team, :mod:`.teams`), evaluated when a session's throws are stored, on every throw whose quality
is not ``bad`` (a bad throw's peaks are not trustworthy):

- ``varus_limit``: peak elbow varus torque above ``varus_limit_nm``;
- ``varus_baseline``: peak elbow varus torque more than ``varus_baseline_pct`` percent above the athlete's
  baseline — the median of their last ``baseline_window`` earlier throws (earlier sessions by recording time,
  and earlier throws of the same session; ``bad`` throws excluded), once ``baseline_min_throws`` exist.

Re-analysing a session replaces its rule flags; manual flags stay (moved to the new throw with the same index
and start within 1 s, else kept on the session with no throw).
"""

from __future__ import annotations

import statistics
from typing import Any

from throwlab.store.db import utc_now_iso

from .errors import Invalid, NotFound
from .scope import Scope

FLAG_SELECT = "SELECT f.* FROM flags f"


def _insert(w: Any, throw: Any, session: Any, source: str, rule: str | None, reason: str, value: float | None,
            threshold: float | None, created_by: int | None) -> int:
    cur = w.execute("INSERT INTO flags (throw_id, session_id, athlete_id, source, rule, reason, value, threshold, "
                    "created_by, created_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (throw["id"], session["id"], session["athlete_id"], source, rule, reason, value, threshold,
                     created_by, utc_now_iso()))
    return int(cur.lastrowid)


def baseline_nm(w: Any, athlete_id: int, recorded_at: str, session_id: int, idx: int, window: int) -> list[float]:
    """Peak varus torques of the athlete's ``window`` throws before (recorded_at, session_id, idx)."""
    rows = w.execute(
        "SELECT peak_elbow_varus_torque_nm FROM throws WHERE athlete_id = ? AND quality != 'bad' AND "
        "peak_elbow_varus_torque_nm IS NOT NULL AND (recorded_at < ? OR (recorded_at = ? AND (session_id < ? OR "
        "(session_id = ? AND idx < ?)))) ORDER BY recorded_at DESC, session_id DESC, idx DESC LIMIT ?",
        (athlete_id, recorded_at, recorded_at, session_id, session_id, idx, window)).fetchall()
    return [r[0] for r in rows]


def apply_rules(w: Any, session: Any, throws: list[Any]) -> int:
    """Rule flags for ``throws`` (rows of the ``throws`` table, one session); returns how many were raised."""
    team = w.execute("SELECT t.* FROM teams t JOIN athletes a ON a.team_id = t.id WHERE a.id = ?",
                     (session["athlete_id"],)).fetchone()
    n = 0
    for th in sorted(throws, key=lambda r: r["idx"]):
        v = th["peak_elbow_varus_torque_nm"]
        if v is None or th["quality"] == "bad":
            continue
        limit = team["varus_limit_nm"]
        if limit is not None and v > limit:
            _insert(w, th, session, "rule", "varus_limit", f"peak elbow varus torque {v:.1f} N·m is above the "
                    f"team's limit of {limit:g} N·m", v, limit, None)
            n += 1
        pct = team["varus_baseline_pct"]
        if pct is not None:
            earlier = baseline_nm(w, session["athlete_id"], th["recorded_at"], session["id"], th["idx"],
                                  team["baseline_window"])
            if len(earlier) >= team["baseline_min_throws"]:
                base = statistics.median(earlier)
                threshold = base * (1 + pct / 100)
                if v > threshold:
                    _insert(w, th, session, "rule", "varus_baseline",
                            f"peak elbow varus torque {v:.1f} N·m is {100 * (v / base - 1):.0f} % above the "
                            f"athlete's baseline of {base:.1f} N·m (median of the last {len(earlier)} throws; "
                            f"the team flags more than {pct:g} %)", v, threshold, None)
                    n += 1
    return n


# ------------------------------------------------------------------------------------------------- manual


def create_flag(w: Any, scope: Scope, throw_id: int, note: str) -> Any:
    where, params = scope.athletes_sql("t.athlete_id")
    th = w.execute(f"SELECT t.* FROM throws t WHERE t.id = ? AND {where}", (throw_id, *params)).fetchone()
    if th is None:
        raise NotFound(f"throw {throw_id} not found")
    scope.require_flag()
    if not note.strip():
        raise Invalid("a manual flag needs a note saying why")
    session = w.execute("SELECT * FROM sessions WHERE id = ?", (th["session_id"],)).fetchone()
    fid = _insert(w, th, session, "manual", None, note.strip(), None, None, scope.user.id)
    return get_flag(w, scope, fid)


def get_flag(db: Any, scope: Scope, flag_id: int) -> Any:
    where, params = scope.athletes_sql("f.athlete_id")
    row = db.execute(f"{FLAG_SELECT} WHERE f.id = ? AND {where}", (flag_id, *params)).fetchone()
    if row is None:
        raise NotFound(f"flag {flag_id} not found")
    return row


def resolve_flag(w: Any, scope: Scope, flag_id: int, resolved: bool, note: str | None) -> Any:
    get_flag(w, scope, flag_id)
    scope.require_flag()
    if resolved:
        w.execute("UPDATE flags SET resolved_at = ?, resolved_by = ?, resolution_note = ? WHERE id = ?",
                  (utc_now_iso(), scope.user.id, note, flag_id))
    else:
        w.execute("UPDATE flags SET resolved_at = NULL, resolved_by = NULL, resolution_note = ? WHERE id = ?",
                  (note, flag_id))
    return get_flag(w, scope, flag_id)


def list_flags(db: Any, scope: Scope, limit: int, offset: int, *, athlete_id: int | None = None,
               throw_id: int | None = None, session_id: int | None = None, source: str | None = None,
               resolved: bool | None = None) -> tuple[list[Any], int]:
    where, params = scope.athletes_sql("f.athlete_id")
    conds, args = [where], list(params)
    for col, v in (("f.athlete_id", athlete_id), ("f.throw_id", throw_id), ("f.session_id", session_id),
                   ("f.source", source)):
        if v is not None:
            conds.append(f"{col} = ?")
            args.append(v)
    if resolved is not None:
        conds.append("f.resolved_at IS NOT NULL" if resolved else "f.resolved_at IS NULL")
    w = " AND ".join(conds)
    total = db.execute(f"SELECT count(*) FROM flags f WHERE {w}", args).fetchone()[0]
    rows = db.execute(f"{FLAG_SELECT} WHERE {w} ORDER BY f.created_at DESC, f.id DESC LIMIT ? OFFSET ?",
                      (*args, limit, offset)).fetchall()
    return rows, total
