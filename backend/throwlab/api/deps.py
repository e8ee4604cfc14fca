"""Dependencies as ``Annotated`` aliases: the database, the current user (and their :class:`Scope`), role
requirements, the job runner, pagination.

Authentication, in this order: ``Authorization: Bearer <token>`` (scripts), else the ``throwlab_session``
cookie (browsers) — for which unsafe methods also need ``X-CSRF-Token`` (see :mod:`throwlab.services.auth`).
"""

from __future__ import annotations

import threading
import time
from datetime import datetime, timezone
from typing import Annotated, Callable

from urllib.parse import urlsplit

from fastapi import Depends, Query, Request, WebSocket
from pydantic import BaseModel, Field

from throwlab.jobs.queue import SQLiteJobQueue
from throwlab.jobs.runner import JobRunner
from throwlab.services import auth
from throwlab.services.errors import Forbidden, Unauthorized
from throwlab.services.login_throttle import LoginThrottle
from throwlab.services.scope import Scope, User
from throwlab.settings import ServerSettings
from throwlab.store.db import Database
from throwlab.store.raw import RawStore

from .schemas import MAX_PAGE, SafeInt

SESSION_COOKIE = "throwlab_session"
CSRF_COOKIE = "throwlab_csrf"
CSRF_HEADER = "X-CSRF-Token"
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
TOKEN_TOUCH_S = 300  # a bearer token's last_used_at is written at most this often


def get_db(request: Request) -> Database:
    return request.app.state.db


def get_settings(request: Request) -> ServerSettings:
    return request.app.state.settings


def get_runner(request: Request) -> JobRunner:
    return request.app.state.runner


def get_queue(request: Request) -> SQLiteJobQueue:
    return request.app.state.queue


def get_raw(request: Request) -> RawStore:
    return request.app.state.raw


_THROTTLE_LOCK = threading.Lock()


def get_login_throttle(request: Request) -> LoginThrottle:
    """The app's password-guessing throttle (``app.state.password_throttle``), made from the settings on
    first use."""
    state = request.app.state
    throttle = getattr(state, "password_throttle", None)
    if throttle is None:
        with _THROTTLE_LOCK:
            throttle = getattr(state, "password_throttle", None)
            if throttle is None:
                throttle = state.password_throttle = LoginThrottle.from_settings(state.settings.login_throttle)
    return throttle


def client_address(request: Request) -> str | None:
    """The client's address as the server sees it: the TCP peer, or — only when that peer is one of
    ``THROWLAB_FORWARDED_ALLOW_IPS`` — what it put in ``X-Forwarded-For`` (uvicorn's proxy headers)."""
    return request.client.host if request.client else None


DbDep = Annotated[Database, Depends(get_db)]
SettingsDep = Annotated[ServerSettings, Depends(get_settings)]
RunnerDep = Annotated[JobRunner, Depends(get_runner)]
QueueDep = Annotated[SQLiteJobQueue, Depends(get_queue)]
RawDep = Annotated[RawStore, Depends(get_raw)]
ThrottleDep = Annotated[LoginThrottle, Depends(get_login_throttle)]
ClientDep = Annotated[str | None, Depends(client_address)]


def _bearer(headers) -> str | None:
    scheme, _, value = headers.get("authorization", "").partition(" ")
    if scheme.lower() == "bearer" and value.strip():
        return value.strip()
    return None


def _user_for_bearer(db: Database, token: str) -> User:
    with db.read() as r:
        found = auth.user_for_bearer(r, token)
    if found is None:
        raise Unauthorized("invalid, expired or revoked token")
    user, token_id, last_used = found
    if last_used is None or _age_s(last_used) > TOKEN_TOUCH_S:
        with db.write() as w:
            auth.touch_token(w, token_id)
    return user


def _user_for_cookie(db: Database, cookie: str) -> User:
    with db.read() as r:
        user = auth.user_for_session(r, cookie)
    if user is None:
        raise Unauthorized("your login has expired; log in again")
    return user


_LOG_IN = "log in first (POST /api/v1/auth/login), or send Authorization: Bearer <token>"


def get_current_user(request: Request, db: DbDep, settings: SettingsDep) -> User:
    token = _bearer(request.headers)
    if token is not None:
        request.state.auth = "bearer"
        return _user_for_bearer(db, token)
    cookie = request.cookies.get(SESSION_COOKIE)
    if cookie:
        user = _user_for_cookie(db, cookie)
        if request.method not in SAFE_METHODS:
            secret = settings.secret_key.get_secret_value()
            if not auth.csrf_ok(secret, cookie, request.headers.get(CSRF_HEADER), request.cookies.get(CSRF_COOKIE)):
                raise Forbidden(f"missing or wrong CSRF token: send the {CSRF_COOKIE} cookie's value as "
                                f"{CSRF_HEADER}")
        request.state.auth = "cookie"
        request.state.session_token = cookie
        return user
    raise Unauthorized(_LOG_IN)


def websocket_user(ws: WebSocket) -> User:
    """A websocket's user, found as :func:`get_current_user` finds it: a bearer token, else the session
    cookie — whose ``Origin`` header must name this server, in place of the CSRF token a browser websocket
    cannot send (so another site's page cannot open it with the user's cookie). Blocking: call it in a
    thread. Raises Unauthorized / Forbidden."""
    db: Database = ws.app.state.db
    token = _bearer(ws.headers)
    if token is not None:
        return _user_for_bearer(db, token)
    cookie = ws.cookies.get(SESSION_COOKIE)
    if not cookie:
        raise Unauthorized(_LOG_IN)
    user = _user_for_cookie(db, cookie)
    origin = ws.headers.get("origin")
    if not origin or urlsplit(origin).netloc.lower() != (ws.headers.get("host") or "").lower():
        raise Forbidden(f"a websocket using the login cookie must come from this server's own pages (Origin "
                        f"{origin or 'missing'}); scripts use a bearer token")
    return user


def _age_s(iso: str) -> float:
    try:
        t = datetime.strptime(iso, "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=timezone.utc).timestamp()
    except ValueError:
        return float("inf")
    return time.time() - t


CurrentUser = Annotated[User, Depends(get_current_user)]


def get_scope(user: CurrentUser) -> Scope:
    return Scope(user)


ScopeDep = Annotated[Scope, Depends(get_scope)]


def require_roles(*roles: str) -> Callable[[User], User]:
    """A dependency admitting only users with one of ``roles`` (403 otherwise)."""

    def check(user: CurrentUser) -> User:
        if user.role not in roles:
            raise Forbidden(f"this needs the role {' or '.join(roles)}")
        return user

    return check


AdminUser = Annotated[User, Depends(require_roles("admin"))]


class PageQuery(BaseModel):
    limit: int = Field(50, ge=1, le=MAX_PAGE)
    offset: SafeInt = Field(0, ge=0)


def page_params(limit: Annotated[int, Query(ge=1, le=MAX_PAGE)] = 50,
                offset: Annotated[SafeInt, Query(ge=0)] = 0) -> PageQuery:
    return PageQuery(limit=limit, offset=offset)


PageDep = Annotated[PageQuery, Depends(page_params)]
