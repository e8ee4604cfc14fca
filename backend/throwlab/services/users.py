"""Users and roles: an admin manages accounts; everyone sees themselves and may change their password.

New passwords follow :mod:`throwlab.services.passwords` (NIST SP 800-63B). A new password or a deactivation
revokes all of the user's bearer tokens and ends their browser logins (:func:`auth.end_credentials`), except
the browser login of a user changing their own password.
"""

from __future__ import annotations

import sqlite3
from typing import Any

from throwlab.store.db import utc_now_iso

from . import auth
from .errors import Conflict, Invalid, NotFound, Unauthorized
from .passwords import MAX_LOGIN_CHARS, check_new_password
from .scope import ROLES, Scope, User


def _check_email(email: str) -> str:
    email = email.strip()
    if "@" not in email or email.startswith("@") or email.endswith("@") or any(c.isspace() for c in email):
        raise Invalid(f"{email!r} is not an email address")
    return email


def create_user_unchecked(w: Any, email: str, name: str, role: str, password: str) -> User:
    """Create a user without an access check (first admin, demo seeding); see :func:`create_user`."""
    if role not in ROLES:
        raise Invalid(f"role must be one of {', '.join(ROLES)}")
    email = _check_email(email)
    check_new_password(password, email, name)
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
                active: bool | None = None, password: str | None = None,
                keep_session_token: str | None = None) -> User:
    """Admin: change a user's name, role, active flag or password. A new password or a deactivation revokes
    their bearer tokens and ends their browser logins (an admin resetting their own password keeps the login
    ``keep_session_token`` doing it)."""
    scope.require_admin()
    target = get_user(w, scope, user_id)
    if password is not None:
        check_new_password(password, target.email, target.name if name is None else name)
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
            auth.end_credentials(w, user_id, auth.DEACTIVATED)
    if password is not None:
        w.execute("UPDATE users SET password_hash = ? WHERE id = ?", (auth.hash_password(password), user_id))
        auth.end_credentials(w, user_id, auth.PASSWORD_RESET,
                             keep_session_token if user_id == scope.user.id else None)
    return get_user(w, scope, user_id)


def check_current_password(db: Any, scope: Scope, current: str) -> None:
    """Unauthorized unless ``current`` is the user's password (run it under the login throttle)."""
    row = db.execute("SELECT password_hash FROM users WHERE id = ?", (scope.user.id,)).fetchone()
    if len(current) > MAX_LOGIN_CHARS or not auth.verify_password(row["password_hash"], current):
        raise Unauthorized("the current password is wrong")


def set_own_password(w: Any, scope: Scope, new: str, keep_session_token: str | None) -> None:
    """The user's own new password (checked by :func:`check_current_password` first): every bearer token of
    theirs is revoked and every other browser login ends (the current one, if any, stays)."""
    check_new_password(new, scope.user.email, scope.user.name)
    w.execute("UPDATE users SET password_hash = ? WHERE id = ?", (auth.hash_password(new), scope.user.id))
    auth.end_credentials(w, scope.user.id, auth.PASSWORD_CHANGED, keep_session_token)


def count_users(db: Any) -> int:
    return db.execute("SELECT count(*) FROM users").fetchone()[0]
