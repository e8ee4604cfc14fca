"""Passwords, browser logins, CSRF tokens and bearer tokens.

- Passwords: argon2id (argon2-cffi's defaults), re-hashed on login when the parameters change. An unknown
  email is checked against a dummy hash, so both cases take the same time.
- Browser: ``POST /auth/login`` creates a random session token; the cookie (HttpOnly, SameSite=Lax) holds
  it, the database only its SHA-256 and an expiry. Unsafe methods (POST, PUT, PATCH, DELETE) authenticated
  by that cookie need the CSRF token in ``X-CSRF-Token``: a double-submit token, sent as a readable cookie
  and in the login response, equal to HMAC-SHA256(secret key, session token hash) — bound to the login and
  unforgeable without the server's secret.
- Scripts: ``Authorization: Bearer tl_…`` tokens, created and revoked through the API, stored as SHA-256.
  Every token expires (``THROWLAB_TOKEN_DAYS`` by default, at most ``THROWLAB_TOKEN_MAX_DAYS``). No CSRF
  check: a browser never adds that header by itself.
- A new password (changed by the user, reset by an admin) or a deactivation ends the user's credentials:
  every bearer token is revoked (``revoked_reason`` says why) and every browser login ends — except, for a
  user changing their own password in the browser, the login doing it (they just proved the old password).
"""

from __future__ import annotations

import hashlib
import hmac
import math
import secrets
import time
from typing import Any

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError, VerifyMismatchError

from throwlab.store.db import utc_now_iso

from .errors import Invalid, NotFound, Unauthorized
from .passwords import MAX_LOGIN_CHARS, MIN_CHARS
from .scope import User

_hasher = PasswordHasher()
_DUMMY_HASH = _hasher.hash("throwlab: a password nobody has")
TOKEN_PREFIX = "tl_"
MIN_PASSWORD_LENGTH = MIN_CHARS
#: Why a token was revoked (``api_tokens.revoked_reason``, migration 0004).
REVOKED, PASSWORD_CHANGED, PASSWORD_RESET, DEACTIVATED = "revoked", "password changed", "password reset", "deactivated"


def hash_password(password: str) -> str:
    return _hasher.hash(password)


def verify_password(password_hash: str, password: str) -> bool:
    try:
        return _hasher.verify(password_hash, password)
    except (VerifyMismatchError, VerificationError, InvalidHashError):
        return False


def needs_rehash(password_hash: str) -> bool:
    return _hasher.check_needs_rehash(password_hash)


def token_hash(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def csrf_token(secret_key: str, session_token: str) -> str:
    return hmac.new(secret_key.encode(), b"csrf:" + token_hash(session_token).encode(), hashlib.sha256).hexdigest()


def csrf_ok(secret_key: str, session_token: str, header: str | None, cookie: str | None) -> bool:
    """The double-submit check: header and cookie present, equal, and the token of this login."""
    if not header or not cookie:
        return False
    expected = csrf_token(secret_key, session_token)
    return hmac.compare_digest(header, cookie) and hmac.compare_digest(header, expected)


# ------------------------------------------------------------------------------------------ logging in


def authenticate(db: Any, email: str, password: str) -> Any:
    """The active user's row for these credentials, else Unauthorized (the same message either way)."""
    if len(password) > MAX_LOGIN_CHARS:  # never hashed: no password that long was ever accepted
        raise Unauthorized("wrong email or password")
    row = db.execute("SELECT * FROM users WHERE email = ?", (email.strip(),)).fetchone()
    ok = verify_password(row["password_hash"] if row else _DUMMY_HASH, password)
    if row is None or not ok or not row["active"]:
        raise Unauthorized("wrong email or password")
    return row


def create_login(w: Any, user_row: Any, password: str, hours: float) -> str:
    """A new browser session for the user (expired ones of theirs are dropped); returns the token."""
    token = secrets.token_urlsafe(32)
    now = time.time()
    w.execute("DELETE FROM auth_sessions WHERE user_id = ? AND expires_epoch < ?", (user_row["id"], now))
    w.execute("INSERT INTO auth_sessions (user_id, token_hash, created_at, expires_epoch) VALUES (?, ?, ?, ?)",
              (user_row["id"], token_hash(token), utc_now_iso(), now + hours * 3600))
    if needs_rehash(user_row["password_hash"]):
        w.execute("UPDATE users SET password_hash = ? WHERE id = ?", (hash_password(password), user_row["id"]))
    return token


def end_login(w: Any, session_token: str) -> None:
    w.execute("DELETE FROM auth_sessions WHERE token_hash = ?", (token_hash(session_token),))


def user_for_session(db: Any, session_token: str) -> User | None:
    row = db.execute("SELECT u.* FROM auth_sessions s JOIN users u ON u.id = s.user_id WHERE s.token_hash = ? "
                     "AND s.expires_epoch > ? AND u.active = 1", (token_hash(session_token), time.time())).fetchone()
    return User.from_row(row) if row else None


def user_for_bearer(db: Any, token: str) -> tuple[User, int, str | None] | None:
    """(user, token id, last_used_at) for a valid bearer token, else None."""
    row = db.execute("SELECT u.*, t.id AS token_id, t.last_used_at AS token_last_used FROM api_tokens t "
                     "JOIN users u ON u.id = t.user_id WHERE t.token_hash = ? AND t.revoked_at IS NULL "
                     "AND (t.expires_epoch IS NULL OR t.expires_epoch > ?) AND u.active = 1",
                     (token_hash(token), time.time())).fetchone()
    return (User.from_row(row), row["token_id"], row["token_last_used"]) if row else None


def touch_token(w: Any, token_id: int) -> None:
    w.execute("UPDATE api_tokens SET last_used_at = ? WHERE id = ?", (utc_now_iso(), token_id))


# ------------------------------------------------------------------------------------------ API tokens


def create_token(w: Any, user: User, name: str, expires_days: float | None, default_days: float,
                 max_days: float) -> tuple[Any, str]:
    """A new bearer token for ``user``: (its row, the token — shown this once). It expires after
    ``expires_days`` (``default_days`` when None); more than ``max_days``, or not a positive finite number,
    is refused (Invalid): a token never lives for ever."""
    days = default_days if expires_days is None else expires_days
    if not (isinstance(days, (int, float)) and math.isfinite(days) and 0 < days <= max_days):
        raise Invalid(f"a token may live at most {max_days:g} days (THROWLAB_TOKEN_MAX_DAYS); send expires_days "
                      f"between 0 and {max_days:g}, or leave it out for {default_days:g} days", field="expires_days")
    token = TOKEN_PREFIX + secrets.token_urlsafe(32)
    expires = time.time() + days * 86400
    cur = w.execute("INSERT INTO api_tokens (user_id, name, token_hash, created_at, expires_epoch) "
                    "VALUES (?, ?, ?, ?, ?)", (user.id, name, token_hash(token), utc_now_iso(), expires))
    return w.execute("SELECT * FROM api_tokens WHERE id = ?", (cur.lastrowid,)).fetchone(), token


def list_tokens(db: Any, user: User) -> list[Any]:
    return db.execute("SELECT * FROM api_tokens WHERE user_id = ? ORDER BY id", (user.id,)).fetchall()


def revoke_token(w: Any, user: User, token_id: int) -> Any:
    """Revoke one of the user's own tokens (an admin may revoke anyone's)."""
    row = w.execute("SELECT * FROM api_tokens WHERE id = ?", (token_id,)).fetchone()
    if row is None or (row["user_id"] != user.id and user.role != "admin"):
        raise NotFound(f"token {token_id} not found")
    if row["revoked_at"] is None:
        w.execute("UPDATE api_tokens SET revoked_at = ?, revoked_reason = ? WHERE id = ?",
                  (utc_now_iso(), REVOKED, token_id))
    return w.execute("SELECT * FROM api_tokens WHERE id = ?", (token_id,)).fetchone()


def end_credentials(w: Any, user_id: int, reason: str, keep_session_token: str | None = None) -> tuple[int, int]:
    """Revoke every valid bearer token of the user (with ``reason``) and end their browser logins but the one
    of ``keep_session_token``; returns (tokens revoked, logins ended)."""
    tokens = w.execute("UPDATE api_tokens SET revoked_at = ?, revoked_reason = ? WHERE user_id = ? AND revoked_at "
                       "IS NULL", (utc_now_iso(), reason, user_id)).rowcount
    keep = token_hash(keep_session_token) if keep_session_token else ""
    logins = w.execute("DELETE FROM auth_sessions WHERE user_id = ? AND token_hash != ?", (user_id, keep)).rowcount
    return tokens, logins
