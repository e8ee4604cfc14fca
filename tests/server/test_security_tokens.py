"""Security audit (issue 12, item 4): tokens outlived password changes and never expired.

Before: a password change by the user or a reset by an admin left every bearer token valid, and a token made
without ``expires_days`` (or with ``1e308``) never expired. Now: a new password — or a deactivation — revokes
all of the user's bearer tokens (``revoked_reason`` says why) and ends their browser logins, except the
browser login of a user changing their own password; every token expires (``THROWLAB_TOKEN_DAYS``, 90 by
default, at most ``THROWLAB_TOKEN_MAX_DAYS``), and absurd lifetimes answer 422. Migration 0004 gives the
tokens made before it an expiry.
"""

from __future__ import annotations

import shutil
import sqlite3
import time

import httpx
import pytest

from throwlab.store.migrate import MIGRATIONS_DIR, migrate

from .conftest import ADMIN_EMAIL, ADMIN_PASSWORD, API, PASSWORD, Api, ServerProcess

DAY_S = 86400.0


def _user(admin: Api, email: str, role: str = "coach") -> int:
    return admin.ok("POST", "/users", 201, json={"email": email, "role": role, "password": PASSWORD})["id"]


def _token(server, email: str, password: str = PASSWORD, **body) -> tuple[str, dict]:
    c = httpx.Client(base_url=server.url + API, timeout=30)
    r = c.post("/auth/login", json={"email": email, "password": password})
    assert r.status_code == 200, r.text
    t = c.post("/auth/tokens", json={"name": "script", **body}, headers={"X-CSRF-Token": r.json()["csrf_token"]})
    assert t.status_code == 201, t.text
    return t.json()["token"], t.json()


def _browser(server, email: str, password: str = PASSWORD) -> httpx.Client:
    c = httpx.Client(base_url=server.url + API, timeout=30)
    r = c.post("/auth/login", json={"email": email, "password": password})
    assert r.status_code == 200, r.text
    c.headers["X-CSRF-Token"] = r.json()["csrf_token"]
    return c


def _me(server, token: str) -> int:
    return httpx.get(server.url + API + "/auth/me", headers={"Authorization": f"Bearer {token}"}).status_code


def test_a_password_change_revokes_every_token_and_the_other_logins(server, admin):
    _user(admin, "tok-change@test")
    t1, _ = _token(server, "tok-change@test")
    t2, _ = _token(server, "tok-change@test")
    here, elsewhere = _browser(server, "tok-change@test"), _browser(server, "tok-change@test")
    assert _me(server, t1) == _me(server, t2) == 200
    r = here.post("/users/me/password", json={"current_password": PASSWORD, "new_password": "a curveball at dusk"})
    assert r.status_code == 204, r.text
    assert _me(server, t1) == _me(server, t2) == 401          # every bearer token is revoked …
    assert elsewhere.get("/auth/me").status_code == 401        # … and every other browser login ends,
    assert here.get("/auth/me").status_code == 200             # but the login that made the change stays
    reasons = {t["revoked_reason"] for t in here.get("/auth/tokens").json()["items"]}
    assert reasons == {"password changed"}
    fresh, _ = _token(server, "tok-change@test", "a curveball at dusk")
    assert _me(server, fresh) == 200                           # new tokens work


def test_a_password_change_through_a_token_revokes_that_token_too(server, admin):
    _user(admin, "tok-script@test")
    token, _ = _token(server, "tok-script@test")
    r = httpx.post(server.url + API + "/users/me/password", headers={"Authorization": f"Bearer {token}"},
                   json={"current_password": PASSWORD, "new_password": "slider in the rain"})
    assert r.status_code == 204, r.text
    assert _me(server, token) == 401


def test_an_admin_reset_or_deactivation_revokes_every_token_and_login(server, admin):
    uid = _user(admin, "tok-reset@test")
    token, _ = _token(server, "tok-reset@test")
    browser = _browser(server, "tok-reset@test")
    admin.ok("PATCH", f"/users/{uid}", json={"password": "reset by the admin 1"})
    assert _me(server, token) == 401 and browser.get("/auth/me").status_code == 401
    items = admin.ok("GET", "/auth/tokens")["items"]   # (an admin lists their own tokens only)
    assert all(t["revoked_reason"] is None for t in items)
    token2, _ = _token(server, "tok-reset@test", "reset by the admin 1")
    admin.ok("PATCH", f"/users/{uid}", json={"active": False})
    admin.ok("PATCH", f"/users/{uid}", json={"active": True})
    assert _me(server, token2) == 401                  # reactivating does not bring the old token back
    c = _browser(server, "tok-reset@test", "reset by the admin 1")
    assert {t["revoked_reason"] for t in c.get("/auth/tokens").json()["items"]} == {"password reset", "deactivated"}


def test_every_token_expires(server, admin):
    _user(admin, "tok-expiry@test")
    before = time.time()
    _, default = _token(server, "tok-expiry@test")
    assert default["expires_epoch"] is not None
    assert 90 * DAY_S - 60 < default["expires_epoch"] - before < 90 * DAY_S + 60
    _, year = _token(server, "tok-expiry@test", expires_days=365)
    assert 365 * DAY_S - 60 < year["expires_epoch"] - before < 365 * DAY_S + 60
    c = _browser(server, "tok-expiry@test")
    for days in (366, 3651, 1e308, 0, -1):
        r = c.post("/auth/tokens", json={"name": "forever", "expires_days": days})
        assert r.status_code == 422, (days, r.text)
        assert isinstance(r.json()["detail"], str)
    r = c.post("/auth/tokens", json={"name": "forever", "expires_days": 366})
    assert "at most 365 days" in r.json()["detail"]
    r = c.post("/auth/tokens", json={"name": "forever", "expires_days": None})   # null: the default, not never
    assert r.status_code == 201 and r.json()["expires_epoch"] < time.time() + 91 * DAY_S
    short, _ = _token(server, "tok-expiry@test", expires_days=1.5 / DAY_S)
    assert _me(server, short) == 200
    time.sleep(1.7)
    assert _me(server, short) == 401


def test_the_lifetimes_are_settings(tmp_path):
    srv = ServerProcess(tmp_path, THROWLAB_TOKEN_DAYS="7", THROWLAB_TOKEN_MAX_DAYS="30").start()
    try:
        before = time.time()
        _, t = _token(srv, ADMIN_EMAIL, ADMIN_PASSWORD)
        assert 7 * DAY_S - 60 < t["expires_epoch"] - before < 7 * DAY_S + 60
        c = _browser(srv, ADMIN_EMAIL, ADMIN_PASSWORD)
        assert c.post("/auth/tokens", json={"name": "n", "expires_days": 30}).status_code == 201
        r = c.post("/auth/tokens", json={"name": "n", "expires_days": 31})
        assert r.status_code == 422 and "at most 30 days" in r.json()["detail"], r.text
    finally:
        srv.stop()


def test_migration_0004_gives_old_tokens_an_expiry(tmp_path):
    upto3 = tmp_path / "m3"
    upto3.mkdir()
    for p in sorted(MIGRATIONS_DIR.glob("*.sql"))[:3]:
        shutil.copy(p, upto3 / p.name)
    db = tmp_path / "old.db"
    c = sqlite3.connect(db, isolation_level=None)
    c.row_factory = sqlite3.Row
    assert migrate(c, upto3) == [1, 2, 3]
    c.execute("INSERT INTO users (email, name, role, password_hash, created_at) VALUES ('o@t', 'O', 'coach', 'h', "
              "'2025-01-01T00:00:00Z')")
    for name, expires, revoked in (("forever", None, None), ("dated", 1.0e9, None),
                                   ("gone", None, "2025-02-01T00:00:00Z")):
        c.execute("INSERT INTO api_tokens (user_id, name, token_hash, created_at, expires_epoch, revoked_at) "
                  "VALUES (1, ?, ?, '2025-01-01T00:00:00Z', ?, ?)", (name, f"h-{name}", expires, revoked))
    c.commit()
    now = time.time()
    assert migrate(c)[0] == 4          # (and any later ones)
    rows = {r["name"]: r for r in c.execute("SELECT * FROM api_tokens")}
    assert abs(rows["forever"]["expires_epoch"] - (now + 90 * DAY_S)) < 120
    assert rows["dated"]["expires_epoch"] == 1.0e9
    assert rows["gone"]["revoked_reason"] == "revoked" and rows["forever"]["revoked_reason"] is None
    with pytest.raises(sqlite3.IntegrityError):
        c.execute("UPDATE api_tokens SET revoked_reason = 'because' WHERE name = 'gone'")
