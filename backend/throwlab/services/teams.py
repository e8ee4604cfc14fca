"""Teams, their members (coaches, staff) and their flag rules."""

from __future__ import annotations

import sqlite3
from typing import Any

from throwlab.store.db import utc_now_iso

from .errors import Conflict, Forbidden, Invalid, NotFound
from .scope import Scope, User

RULE_FIELDS = ("varus_limit_nm", "varus_baseline_pct", "baseline_min_throws", "baseline_window")


def list_teams(db: Any, scope: Scope, limit: int, offset: int) -> tuple[list[Any], int]:
    where, params = scope.teams_sql("t.id")
    total = db.execute(f"SELECT count(*) FROM teams t WHERE {where}", params).fetchone()[0]
    rows = db.execute(f"SELECT t.* FROM teams t WHERE {where} ORDER BY t.id LIMIT ? OFFSET ?",
                      (*params, limit, offset)).fetchall()
    return rows, total


def get_team(db: Any, scope: Scope, team_id: int) -> Any:
    return scope.team(db, team_id)


def _check_rules(values: dict) -> None:
    if values.get("varus_limit_nm") is not None and values["varus_limit_nm"] <= 0:
        raise Invalid("varus_limit_nm must be positive (or null to switch the rule off)")
    if values.get("varus_baseline_pct") is not None and values["varus_baseline_pct"] <= 0:
        raise Invalid("varus_baseline_pct must be positive (or null to switch the rule off)")
    for k in ("baseline_min_throws", "baseline_window"):
        if values.get(k) is not None and values[k] < 1:
            raise Invalid(f"{k} must be at least 1")


#: Rules of a new team unless given: no absolute limit, 15 % above the median of the last 50 throws once 10
#: earlier throws exist.
DEFAULT_RULES = {"varus_limit_nm": None, "varus_baseline_pct": 15.0, "baseline_min_throws": 10,
                 "baseline_window": 50}


def create_team_unchecked(w: Any, name: str, rules: dict) -> Any:
    values = {**DEFAULT_RULES, **{k: v for k, v in rules.items() if k in RULE_FIELDS}}
    _check_rules(values)
    try:
        cur = w.execute("INSERT INTO teams (name, created_at, varus_limit_nm, varus_baseline_pct, baseline_min_throws, "
                        "baseline_window) VALUES (?, ?, ?, ?, ?, ?)",
                        (name.strip(), utc_now_iso(), *(values[k] for k in RULE_FIELDS)))
    except sqlite3.IntegrityError:
        raise Conflict(f"a team named {name!r} already exists") from None
    return w.execute("SELECT * FROM teams WHERE id = ?", (cur.lastrowid,)).fetchone()


def create_team(w: Any, scope: Scope, name: str, rules: dict) -> Any:
    scope.require_admin()
    if not name.strip():
        raise Invalid("a team needs a name")
    return create_team_unchecked(w, name, rules)


def update_team(w: Any, scope: Scope, team_id: int, changes: dict) -> Any:
    """Rename a team or change its flag rules (admin or one of its coaches). ``changes`` holds only the
    fields to change; a rule set to None is switched off."""
    scope.require_manage_team(w, team_id)
    _check_rules(changes)
    sets = {k: v for k, v in changes.items() if k in ("name", *RULE_FIELDS)}
    for k in ("baseline_min_throws", "baseline_window", "name"):
        if k in sets and sets[k] is None:
            raise Invalid(f"{k} cannot be null")
    if sets:
        try:
            w.execute(f"UPDATE teams SET {', '.join(f'{k} = ?' for k in sets)} WHERE id = ?", (*sets.values(), team_id))
        except sqlite3.IntegrityError:
            raise Conflict(f"a team named {sets.get('name')!r} already exists") from None
    return w.execute("SELECT * FROM teams WHERE id = ?", (team_id,)).fetchone()


def list_members(db: Any, scope: Scope, team_id: int) -> list[User]:
    """Coaches and staff of a team (visible to its coaches, staff and admins)."""
    scope.team(db, team_id)
    if scope.user.role == "player":
        raise Forbidden("players do not see the team's member list")
    rows = db.execute("SELECT u.* FROM team_members m JOIN users u ON u.id = m.user_id WHERE m.team_id = ? "
                      "ORDER BY u.id", (team_id,)).fetchall()
    return [User.from_row(r) for r in rows]


def add_member_unchecked(w: Any, team_id: int, user_id: int) -> None:
    user = w.execute("SELECT role FROM users WHERE id = ?", (user_id,)).fetchone()
    if user is None:
        raise NotFound(f"user {user_id} not found")
    if user["role"] not in ("coach", "staff"):
        raise Invalid("team members are coaches or staff; a player joins a team through their athlete")
    w.execute("INSERT OR IGNORE INTO team_members (team_id, user_id) VALUES (?, ?)", (team_id, user_id))


def add_member(w: Any, scope: Scope, team_id: int, user_id: int) -> None:
    scope.require_admin()
    scope.team(w, team_id)
    add_member_unchecked(w, team_id, user_id)


def remove_member(w: Any, scope: Scope, team_id: int, user_id: int) -> None:
    scope.require_admin()
    scope.team(w, team_id)
    if w.execute("DELETE FROM team_members WHERE team_id = ? AND user_id = ?", (team_id, user_id)).rowcount == 0:
        raise NotFound(f"user {user_id} is not a member of team {team_id}")
