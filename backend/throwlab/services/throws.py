"""The throws list (filters, sort, pagination over the metric columns) and a throw's full result."""

from __future__ import annotations

import json
import zlib
from dataclasses import dataclass, field
from datetime import date
from typing import Any

from throwlab.jobs.metrics import METRIC_COLUMNS

from .errors import Invalid, NotFound
from .scope import Scope

SORT_FIELDS = ("recorded_at", *METRIC_COLUMNS)
QUALITIES = ("ok", "warn", "bad")

THROW_SELECT = ("SELECT t.*, a.name AS athlete_name, a.team_id AS team_id, EXISTS (SELECT 1 FROM flags f "
                "WHERE f.throw_id = t.id AND f.resolved_at IS NULL) AS flagged FROM throws t "
                "JOIN athletes a ON a.id = t.athlete_id")


@dataclass(frozen=True)
class ThrowFilter:
    """Filters of the throws list; ``minimum`` / ``maximum`` map metric columns to inclusive bounds."""

    athlete_ids: tuple[int, ...] = ()
    team_id: int | None = None
    session_id: int | None = None
    date_from: date | None = None
    date_to: date | None = None
    quality: tuple[str, ...] = ()
    flagged: bool | None = None
    minimum: dict[str, float] = field(default_factory=dict)
    maximum: dict[str, float] = field(default_factory=dict)


def _where(scope: Scope, f: ThrowFilter) -> tuple[str, list]:
    where, params = scope.athletes_sql("t.athlete_id")
    conds, args = [where], list(params)
    if f.athlete_ids:
        conds.append(f"t.athlete_id IN ({', '.join('?' * len(f.athlete_ids))})")
        args += list(f.athlete_ids)
    if f.team_id is not None:
        conds.append("t.athlete_id IN (SELECT id FROM athletes WHERE team_id = ?)")
        args.append(f.team_id)
    if f.session_id is not None:
        conds.append("t.session_id = ?")
        args.append(f.session_id)
    if f.date_from is not None:
        conds.append("t.recorded_at >= ?")
        args.append(f.date_from.isoformat())
    if f.date_to is not None:
        conds.append("t.recorded_at < date(?, '+1 day')")
        args.append(f.date_to.isoformat())
    if f.quality:
        bad = [q for q in f.quality if q not in QUALITIES]
        if bad:
            raise Invalid(f"quality must be among {', '.join(QUALITIES)}, not {', '.join(bad)}")
        conds.append(f"t.quality IN ({', '.join('?' * len(f.quality))})")
        args += list(f.quality)
    if f.flagged is not None:
        conds.append(("" if f.flagged else "NOT ") +
                     "EXISTS (SELECT 1 FROM flags f WHERE f.throw_id = t.id AND f.resolved_at IS NULL)")
    for bounds, op in ((f.minimum, ">="), (f.maximum, "<=")):
        for col, v in bounds.items():
            if col not in METRIC_COLUMNS:
                raise Invalid(f"no metric {col!r}; the metrics are {', '.join(METRIC_COLUMNS)}")
            conds.append(f"t.{col} {op} ?")
            args.append(v)
    return " AND ".join(conds), args


def _order(sort: str) -> str:
    desc = sort.startswith("-")
    key = sort.lstrip("-+")
    if key not in SORT_FIELDS:
        raise Invalid(f"cannot sort by {key!r}; choose one of {', '.join(SORT_FIELDS)} (prefix - for descending)")
    d = "DESC" if desc else "ASC"
    if key == "recorded_at":
        return f"t.recorded_at {d}, t.session_id {d}, t.idx {d}"
    return f"t.{key} IS NULL, t.{key} {d}, t.id {d}"  # missing values last either way


def list_throws(db: Any, scope: Scope, f: ThrowFilter, sort: str, limit: int, offset: int) -> tuple[list[Any], int]:
    where, args = _where(scope, f)
    order = _order(sort)
    total = db.execute(f"SELECT count(*) FROM throws t WHERE {where}", args).fetchone()[0]
    rows = db.execute(f"{THROW_SELECT} WHERE {where} ORDER BY {order} LIMIT ? OFFSET ?",
                      (*args, limit, offset)).fetchall()
    return rows, total


def get_throw(db: Any, scope: Scope, throw_id: int) -> Any:
    where, params = scope.athletes_sql("t.athlete_id")
    row = db.execute(f"{THROW_SELECT} WHERE t.id = ? AND {where}", (throw_id, *params)).fetchone()
    if row is None:
        raise NotFound(f"throw {throw_id} not found")
    return row


def throw_result_json(db: Any, scope: Scope, throw_id: int) -> tuple[Any, bytes]:
    """(throw row, the output contract's JSON of this throw as UTF-8 bytes, as stored)."""
    row = get_throw(db, scope, throw_id)
    res = db.execute("SELECT encoding, result FROM throw_results WHERE throw_id = ?", (throw_id,)).fetchone()
    if res is None:
        raise NotFound(f"throw {throw_id} has no stored result")
    if res["encoding"] != "json+zlib":
        raise RuntimeError(f"unknown result encoding {res['encoding']!r}")
    return row, zlib.decompress(res["result"])


def throw_result(db: Any, scope: Scope, throw_id: int) -> dict:
    return json.loads(throw_result_json(db, scope, throw_id)[1])
