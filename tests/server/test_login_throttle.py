"""Password guessing is stopped: after too many failed logins for an account (or from one address) within
the window, attempts answer 429 with Retry-After before the password is checked; other accounts are not
affected; a success clears the account's count; the window passes."""

from __future__ import annotations

import time

import httpx
import pytest

from throwlab.services.login_throttle import LoginThrottle, TooManyAttempts

from .conftest import ADMIN_EMAIL, ADMIN_PASSWORD, API, Api, ServerProcess, make_users


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def test_the_window_per_account_and_per_address():
    clock = Clock()
    th = LoginThrottle(max_failures=3, window_s=60.0, client_factor=2, clock=clock)
    for _ in range(3):
        th.check("Coach@Team", "10.0.0.1")
        th.failed("coach@team ", "10.0.0.1")
    with pytest.raises(TooManyAttempts) as e:
        th.check("coach@team", "10.0.0.2")            # the account, from anywhere, any spelling
    assert e.value.status_code == 429 and e.value.headers == {"Retry-After": "60"}
    th.check("other@team", "10.0.0.1")                # another account from the same address: 3 < 6
    for _ in range(3):
        th.failed("other@team", "10.0.0.1")
    with pytest.raises(TooManyAttempts, match="your address"):
        th.check("third@team", "10.0.0.1")            # the address: 6 failures
    th.check("third@team", "10.0.0.9")
    clock.t += 30
    with pytest.raises(TooManyAttempts) as e:
        th.check("coach@team", None)
    assert e.value.extra["retry_after_s"] == 30
    clock.t += 30.5                                   # the window has passed
    th.check("coach@team", "10.0.0.1")
    th.failed("x@team", None)
    th.succeeded("x@team")
    th.failed("x@team", None)
    th.failed("x@team", None)
    th.check("x@team", None)                          # 2 since the success


def test_a_real_server_stops_guessing(tmp_path):
    srv = ServerProcess(tmp_path, THROWLAB_LOGIN_MAX_FAILURES="4", THROWLAB_LOGIN_WINDOW_S="3").start()
    try:
        admin = Api(srv, ADMIN_EMAIL, ADMIN_PASSWORD)
        team = admin.ok("POST", "/teams", 201, json={"name": "guessing"})
        make_users(admin, team["id"], "g")
        login = lambda email, pw: httpx.post(srv.url + API + "/auth/login",  # noqa: E731
                                             json={"email": email, "password": pw}, timeout=30)
        for _ in range(4):
            assert login("g-coach@test", "guess-guess").status_code == 401
        r = login("g-coach@test", "player-password-1")  # even the right password: guessing is paused
        assert r.status_code == 429 and r.headers["Retry-After"] in {"1", "2", "3"}
        assert "too many failed logins" in r.json()["detail"]
        assert login("g-staff@test", "player-password-1").status_code == 200   # other accounts log in
        time.sleep(3.2)
        assert login("g-coach@test", "player-password-1").status_code == 200
    finally:
        srv.stop()
