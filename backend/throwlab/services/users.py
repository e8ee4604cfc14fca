"""Users and roles: an admin manages accounts; everyone sees themselves and may change their password."""

from __future__ import annotations

import sqlite3
from typing import Any

from throwlab.store.db import utc_now_iso

from . import auth
from .errors import Conflict, Invalid, NotFound, Unauthorized
from .scope import ROLES, Scope, User


def _check_password(password: str) -> None:
    if len(password) < auth.MIN_PASSWORD_LENGTH:
        raise Invalid(f"a password needs at least {auth.MIN_PASSWORD_LENGTH} characters")


def _check_email(email: str) -> str:
    email = email.strip()
    if "@" not in email or email.startswith("@") or email.endswith("@") or any(c.isspace() for c in email):
        raise Invalid(f"{email!r} is not an email address")
    return email


def create_user_unchecked(w: Any, email: str, name: str, role: str, password: str) -> User:
    """Create a user without an access check (first admin, demo seeding); see :func:`create_user`."""
    if role not in ROLES:
        raise Invalid(f"role must be one of {', '.join(ROLES)}")
    _check_password(password)
    email = _check_email(email)
    try:
        cur = w.execute("INSERT INTO users (email, name, role, password_hash, created_at) VALUES (?, ?, ?, ?, ?)",
                        (email, name.strip() or email, role, auth.hash_password(password), utc_now_iso()))
    except sqlite3.IntegrityError:
        raise Conflict(f"a user with email {email} already exists") from None
    return User.from_row(w.execute("SELECT * FROM users WHERE id = ?", (cur.lastrowid,)).fetchone())


def create_user(w: Any, scope: Scope, email: str, name: str, role: str, password: str) -> User:
    scope.require_admin()
    return create_user_unchecked(w, email, name, role, password)


def list_users(db: Any, scope: Scope, limit: int, offset: int, role: str | None = None) -> tuple[list[User], int]:
    scope.require_admin()
    where, params = ("role = ?", (role,)) if role else ("1 = 1", ())
    total = db.execute(f"SELECT count(*) FROM users WHERE {where}", params).fetchone()[0]
    rows = db.execute(f"SELECT * FROM users WHERE {where} ORDER BY id LIMIT ? OFFSET ?",
                      (*params, limit, offset)).fetchall()
    return [User.from_row(r) for r in rows], total


def get_user(db: Any, scope: Scope, user_id: int) -> User:
    if user_id != scope.user.id:
        scope.require_admin()
    row = db.execute("SELECT * FROM users WHERE id = ?", (user_id,)).fetchone()
    if row is None:
        raise NotFound(f"user {user_id} not found")
    return User.from_row(row)


def update_user(w: Any, scope: Scope, user_id: int, *, name: str | None = None, role: str | None = None,
                active: bool | None = None, password: str | None = None) -> User:
    """Admin: change a user's name, role, active flag or password (a new password or deactivation ends
    their browser logins)."""
    scope.require_admin()
    get_user(w, scope, user_id)
    if user_id == scope.user.id and (role not in (None, "admin") or active is False):
        raise Invalid("an admin cannot demote or deactivate themselves (ask another admin)")
    if role is not None and role not in ROLES:
        raise Invalid(f"role must be one of {', '.join(ROLES)}")
    if name is not None:
        w.execute("UPDATE users SET name = ? WHERE id = ?", (name.strip(), user_id))
    if role is not None:
        w.execute("UPDATE users SET role = ? WHERE id = ?", (role, user_id))
    if active is not None:
        w.execute("UPDATE users SET active = ? WHERE id = ?", (int(active), user_id))
        if not active:
            w.execute("DELETE FROM auth_sessions WHERE user_id = ?", (user_id,))
    if password is not None:
        _check_password(password)
        w.execute("UPDATE users SET password_hash = ? WHERE id = ?", (auth.hash_password(password), user_id))
        w.execute("DELETE FROM auth_sessions WHERE user_id = ?", (user_id,))
    return get_user(w, scope, user_id)


def change_own_password(w: Any, scope: Scope, current: str, new: str, keep_session_token: str | None) -> None:
    """The user's own password; their other browser logins end (the current one, if any, stays)."""
    row = w.execute("SELECT * FROM users WHERE id = ?", (scope.user.id,)).fetchone()
    if not auth.verify_password(row["password_hash"], current):
        raise Unauthorized("the current password is wrong")
    _check_password(new)
    w.execute("UPDATE users SET password_hash = ? WHERE id = ?", (auth.hash_password(new), scope.user.id))
    keep = auth.token_hash(keep_session_token) if keep_session_token else ""
    w.execute("DELETE FROM auth_sessions WHERE user_id = ? AND token_hash != ?", (scope.user.id, keep))


def count_users(db: Any) -> int:
    return db.execute("SELECT count(*) FROM users").fetchone()[0]
