"""Security audit (issue 12, item 8): login throttling.

Before: from loopback an ``X-Forwarded-For`` header picked the client address the per-address limit counted
(uvicorn trusts it from 127.0.0.1 by default), so one machine could spray guesses as "many clients"; ten
wrong passwords locked the account for everyone, the owner with the right password included, and one shared
address could lock everyone out; the current-password check of a password change was not throttled at all.

Now (services/login_throttle.py): ``throwlab serve`` believes proxy headers only from
``THROWLAB_FORWARDED_ALLOW_IPS`` (none by default); waits double per wrong password past a few, per account
and address, and only past many per address; the owner elsewhere is never slowed; a password change's
current-password check counts like a login. Every test runs ``throwlab serve`` — the real way the server is
started — on loopback, with clients on two loopback addresses (127.0.0.1 and 127.0.0.2).
"""

from __future__ import annotations

import os
import subprocess
import sys

import httpx
import pytest

from .conftest import (ADMIN_EMAIL, ADMIN_PASSWORD, API, PASSWORD, Api, ServerProcess, free_port, make_users,
                       wait_healthy)


class Serve(ServerProcess):
    """``throwlab serve`` (python -m throwlab.cli_server serve) instead of a bare uvicorn command."""

    def start(self, timeout: float = 60.0) -> "Serve":
        self.port = free_port()
        env = {**os.environ, "THROWLAB_DB": str(self.db), "THROWLAB_ADMIN_EMAIL": ADMIN_EMAIL,
               "THROWLAB_ADMIN_PASSWORD": ADMIN_PASSWORD, "THROWLAB_WORKERS": "1", **self.extra_env}
        with open(self.log, "ab") as log:
            self.proc = subprocess.Popen([sys.executable, "-m", "throwlab.cli_server", "serve", "--host", "127.0.0.1",
                                          "--port", str(self.port)], env=env, stdout=log, stderr=subprocess.STDOUT,
                                         start_new_session=True)
        try:
            wait_healthy(self.url, self.proc, timeout, "the server")
        except AssertionError as e:
            self.kill()
            raise AssertionError(f"{e}:\n{self.log.read_text()}") from None
        return self


def _client(srv: ServerProcess, source: str = "127.0.0.1") -> httpx.Client:
    """A client whose connections come from the loopback address ``source``."""
    return httpx.Client(base_url=srv.url + API, timeout=30, transport=httpx.HTTPTransport(local_address=source))


def _login(c: httpx.Client, email: str, password: str, **headers) -> httpx.Response:
    return c.post("/auth/login", json={"email": email, "password": password}, headers=headers)


@pytest.fixture(scope="module")
def serve(tmp_path_factory):
    """``throwlab serve`` with quick waits: 3 free wrong passwords per account + address, 6 per address."""
    srv = Serve(tmp_path_factory.mktemp("serve"), THROWLAB_LOGIN_MAX_FAILURES="3", THROWLAB_LOGIN_DELAY_S="30",
                THROWLAB_LOGIN_ADDRESS_FAILURES="6").start()
    admin = Api(srv, ADMIN_EMAIL, ADMIN_PASSWORD)
    team = admin.ok("POST", "/teams", 201, json={"name": "throttle"})
    make_users(admin, team["id"], "th")
    yield srv
    srv.stop()


def test_x_forwarded_for_from_loopback_does_not_pick_the_address(serve):
    with _client(serve, "127.0.0.3") as c:
        codes = [_login(c, f"nobody-{i}@test", "guess-guess-1", **{"X-Forwarded-For": f"203.0.113.{i}"}).status_code
                 for i in range(9)]
    assert codes[:7] == [401] * 7, codes     # six free wrong passwords from 127.0.0.3 (and the 7th starts a wait),
    assert codes[7:] == [429, 429], codes    # whatever the header says: it did not make new clients


def test_proxy_headers_count_from_a_configured_proxy(tmp_path):
    srv = Serve(tmp_path, THROWLAB_LOGIN_MAX_FAILURES="1", THROWLAB_LOGIN_DELAY_S="30",
                THROWLAB_FORWARDED_ALLOW_IPS="127.0.0.1").start()
    try:
        Api(srv, ADMIN_EMAIL, ADMIN_PASSWORD)
        with _client(srv) as proxy:
            for _ in range(2):
                assert _login(proxy, ADMIN_EMAIL, "guess-guess-1", **{"X-Forwarded-For": "198.51.100.7"}
                              ).status_code == 401
            r = _login(proxy, ADMIN_EMAIL, ADMIN_PASSWORD, **{"X-Forwarded-For": "198.51.100.7"})
            assert r.status_code == 429, r.text      # that client waits …
            r = _login(proxy, ADMIN_EMAIL, ADMIN_PASSWORD, **{"X-Forwarded-For": "198.51.100.8"})
            assert r.status_code == 200, r.text      # … another one behind the same proxy does not
    finally:
        srv.stop()


def test_guessing_from_one_address_does_not_lock_the_owner_out(serve):
    with _client(serve, "127.0.0.4") as attacker, _client(serve, "127.0.0.5") as owner:
        codes = [_login(attacker, "th-coach@test", f"guess-{i}-guess").status_code for i in range(12)]
        assert codes[:4] == [401] * 4 and set(codes[4:]) == {429}, codes
        assert _login(attacker, "th-coach@test", PASSWORD).status_code == 429   # the attacker waits …
        r = _login(owner, "th-coach@test", PASSWORD)
        assert r.status_code == 200, r.text                                     # … the owner logs in at once


def test_a_shared_address_is_not_locked_by_failures_on_other_accounts(tmp_path):
    srv = Serve(tmp_path).start()             # the default settings: 100 free wrong passwords per address
    try:
        admin = Api(srv, ADMIN_EMAIL, ADMIN_PASSWORD)
        team = admin.ok("POST", "/teams", 201, json={"name": "clubhouse"})
        make_users(admin, team["id"], "club")
        with _client(srv, "127.0.0.6") as clubhouse:
            for i in range(60):   # a clubhouse NAT: many people mistyping, or someone spraying made-up emails
                assert _login(clubhouse, f"typo-{i}@test", "guess-guess-1").status_code == 401
            r = _login(clubhouse, "club-staff@test", PASSWORD)
            assert r.status_code == 200, r.text   # (before: 50 failures from an address locked it for 15 min)
    finally:
        srv.stop()


def test_the_current_password_check_of_a_password_change_is_throttled(serve):
    with _client(serve, "127.0.0.7") as c:
        assert _login(c, "th-player@test", PASSWORD).status_code == 200
        c.headers["X-CSRF-Token"] = c.cookies["throwlab_csrf"]
        change = lambda current: c.post("/users/me/password", json={  # noqa: E731
            "current_password": current, "new_password": "a new pitching plan"})
        codes = [change(f"guess-{i}-guess").status_code for i in range(4)]
        assert codes == [401, 401, 401, 401], codes
        r = change(PASSWORD)                          # right, but the guessing has to wait first
        assert r.status_code == 429 and int(r.headers["Retry-After"]) > 20, r.text
        assert "too many wrong passwords" in r.json()["detail"]
        assert _login(c, "th-player@test", PASSWORD).status_code == 429    # the same count as logins
    with _client(serve, "127.0.0.8") as other:
        assert _login(other, "th-player@test", PASSWORD).status_code == 200   # unchanged, and not locked
