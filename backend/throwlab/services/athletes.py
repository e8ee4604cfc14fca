"""Athletes: body parameters (session.json's ``"athlete"`` format, validated by the reader), handedness, team,
and the linked player account."""

from __future__ import annotations

import json
import sqlite3
from typing import Any

from throwlab.formats.errors import InputError
from throwlab.store.db import utc_now_iso

from .errors import Conflict, Forbidden, Invalid, NotFound
from .scope import Scope


def body_json(body: dict) -> dict:
    """Validate an ``"athlete"`` object with the bundle reader's rules; every value made explicit."""
    from throwlab.formats.bundle import athlete_from_json, athlete_to_json

    try:
        athlete, _ = athlete_from_json(body, file="athlete", path="athlete")
    except InputError as exc:
        raise Invalid(str(exc), field=exc.field) from None
    return athlete_to_json(athlete)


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
    _check_link(w, user_id)
    try:
        cur = w.execute("INSERT INTO athletes (team_id, user_id, name, handedness, body_mass_kg, body_json, created_at) "
                        "VALUES (?, ?, ?, ?, ?, ?, ?)", (team_id, user_id, name.strip(), full["handedness"],
                                                         full["body_mass_kg"], json.dumps(full), utc_now_iso()))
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
    """Change name, body parameters (``body``: merged into the stored object), team or linked account."""
    row = scope.require_manage_athlete(w, athlete_id)
    if "name" in changes and changes["name"] is not None:
        if not changes["name"].strip():
            raise Invalid("an athlete needs a name")
        w.execute("UPDATE athletes SET name = ? WHERE id = ?", (changes["name"].strip(), athlete_id))
    if changes.get("body") is not None:
        merged = {**json.loads(row["body_json"]), **changes["body"]}
        if "body_mass_kg" in changes["body"]:  # segment masses/inertias follow a new body mass
            for seg in ("upper_arm", "forearm"):
                if seg not in changes["body"]:
                    merged[seg] = {k: v for k, v in merged[seg].items() if k in ("length_m", "sensor_position_m")}
        full = body_json(merged)
        w.execute("UPDATE athletes SET body_json = ?, handedness = ?, body_mass_kg = ? WHERE id = ?",
                  (json.dumps(full), full["handedness"], full["body_mass_kg"], athlete_id))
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
