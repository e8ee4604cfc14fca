"""Athletes: body parameters (session.json's ``"athlete"`` format, validated by the reader), handedness, height,
sex, team, and the linked player account.

``body_json`` holds the athlete object with every value explicit (:func:`throwlab.formats.bundle.athlete_to_json`),
its ``"estimated"`` list naming the values the body table supplied; the ``height_m`` and ``sex`` columns hold
the measured height (NULL: not measured) and the sex (NULL: unspecified), in step with it."""

from __future__ import annotations

import json
import sqlite3
from typing import Any

from throwlab.formats.errors import InputError
from throwlab.motion.anthropometry import SEGMENTS
from throwlab.store.db import utc_now_iso

from .errors import Conflict, Forbidden, Invalid, NotFound
from .scope import Scope


def body_json(body: dict) -> dict:
    """Validate an ``"athlete"`` object with the bundle reader's rules; every value made explicit (the
    estimated ones listed in ``"estimated"``)."""
    from throwlab.formats.bundle import athlete_from_json, athlete_to_json

    try:
        athlete, _ = athlete_from_json(body, file="athlete", path="athlete")
    except InputError as exc:
        raise Invalid(str(exc), field=exc.field) from None
    return athlete_to_json(athlete)


def body_columns(full: dict) -> tuple[float | None, str | None]:
    """The ``height_m`` and ``sex`` columns of an explicit body (:func:`body_json`): the measured height or
    None, "male"/"female" or None."""
    height = None if "height_m" in full.get("estimated", ()) else full.get("height_m")
    sex = full.get("sex")
    return height, sex if sex in ("male", "female") else None


def merge_body(stored: dict, change: dict) -> dict:
    """A stored body with a PATCH's ``body`` applied: top-level values replaced (null: estimated again, e.g.
    ``"height_m": null``), segment values merged one by one; what the change gives is measured from now on
    (removed from ``"estimated"``), the other estimates stay estimates (they follow a new body mass, height,
    sex or table)."""
    merged = {**stored, **{k: v for k, v in change.items() if k not in SEGMENTS}}
    given = {k for k in change if k not in SEGMENTS}
    for seg in SEGMENTS:
        if seg in change:
            merged[seg] = {**(stored.get(seg) or {}), **change[seg]}
            given |= {f"{seg}.{k}" for k in change[seg]}
    if isinstance(stored.get("estimated"), list):
        merged["estimated"] = [p for p in stored["estimated"] if p not in given]
    return merged


def _check_link(db: Any, user_id: int | None, athlete_id: int | None = None) -> None:
    if user_id is None:
        return
    user = db.execute("SELECT role FROM users WHERE id = ?", (user_id,)).fetchone()
    if user is None:
        raise Invalid(f"user {user_id} does not exist")
    if user["role"] != "player":
        raise Invalid("only a player account can be linked to an athlete")
    other = db.execute("SELECT id FROM athletes WHERE user_id = ? AND id IS NOT ?", (user_id, athlete_id)).fetchone()
    if other:
        raise Conflict(f"user {user_id} is already linked to athlete {other['id']}")


def create_athlete_unchecked(w: Any, team_id: int, name: str, body: dict, user_id: int | None = None) -> Any:
    if not name.strip():
        raise Invalid("an athlete needs a name")
    full = body_json(body)
    height_m, sex = body_columns(full)
    _check_link(w, user_id)
    try:
        cur = w.execute("INSERT INTO athletes (team_id, user_id, name, handedness, body_mass_kg, height_m, sex, "
                        "body_json, created_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                        (team_id, user_id, name.strip(), full["handedness"], full["body_mass_kg"], height_m, sex,
                         json.dumps(full), utc_now_iso()))
    except sqlite3.IntegrityError as exc:
        raise Conflict(f"could not create the athlete: {exc}") from None
    return w.execute("SELECT * FROM athletes WHERE id = ?", (cur.lastrowid,)).fetchone()


def create_athlete(w: Any, scope: Scope, team_id: int, name: str, body: dict, user_id: int | None) -> Any:
    """A coach of ``team_id`` or an admin; only an admin links a player account (``user_id``)."""
    scope.team(w, team_id)
    if not scope.can_manage_athletes:
        raise Forbidden("only a coach of the team or an admin may add athletes")
    if user_id is not None and not scope.is_admin:
        raise Forbidden("only an admin may link a player account to an athlete")
    return create_athlete_unchecked(w, team_id, name, body, user_id)


def list_athletes(db: Any, scope: Scope, limit: int, offset: int, team_id: int | None = None) -> tuple[list[Any], int]:
    where, params = scope.athletes_sql("a.id")
    if team_id is not None:
        where, params = f"{where} AND a.team_id = ?", (*params, team_id)
    total = db.execute(f"SELECT count(*) FROM athletes a WHERE {where}", params).fetchone()[0]
    rows = db.execute(f"SELECT a.* FROM athletes a WHERE {where} ORDER BY a.name, a.id LIMIT ? OFFSET ?",
                      (*params, limit, offset)).fetchall()
    return rows, total


def get_athlete(db: Any, scope: Scope, athlete_id: int) -> Any:
    return scope.athlete(db, athlete_id)


def update_athlete(w: Any, scope: Scope, athlete_id: int, changes: dict) -> Any:
    """Change name, body parameters (``body``: merged into the stored object, :func:`merge_body`), team or
    linked account."""
    row = scope.require_manage_athlete(w, athlete_id)
    if "name" in changes and changes["name"] is not None:
        if not changes["name"].strip():
            raise Invalid("an athlete needs a name")
        w.execute("UPDATE athletes SET name = ? WHERE id = ?", (changes["name"].strip(), athlete_id))
    if changes.get("body") is not None:
        full = body_json(merge_body(json.loads(row["body_json"]), changes["body"]))
        height_m, sex = body_columns(full)
        w.execute("UPDATE athletes SET body_json = ?, handedness = ?, body_mass_kg = ?, height_m = ?, sex = ? "
                  "WHERE id = ?", (json.dumps(full), full["handedness"], full["body_mass_kg"], height_m, sex,
                                   athlete_id))
    if "team_id" in changes and changes["team_id"] is not None:
        scope.team(w, changes["team_id"])
        w.execute("UPDATE athletes SET team_id = ? WHERE id = ?", (changes["team_id"], athlete_id))
    if "user_id" in changes:
        if not scope.is_admin:
            raise Forbidden("only an admin may link a player account to an athlete")
        _check_link(w, changes["user_id"], athlete_id)
        w.execute("UPDATE athletes SET user_id = ? WHERE id = ?", (changes["user_id"], athlete_id))
    found = w.execute("SELECT * FROM athletes WHERE id = ?", (athlete_id,)).fetchone()
    if found is None:
        raise NotFound(f"athlete {athlete_id} not found")
    return found
