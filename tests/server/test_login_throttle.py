"""Password guessing is slowed: past a few wrong passwords for an account from one address, each further one
doubles the wait before the next try (429 + Retry-After, before the password is checked), up to a cap; other
accounts and other addresses are not affected; a success clears the account's count; counts are forgotten.
(tests/server/test_security_throttle.py: the audit's findings — X-Forwarded-For, no lock-out, password changes.)"""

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


def _waits(th: LoginThrottle, account: str, client: str | None) -> int | None:
    """Retry-After of a try now, or None when it may go ahead."""
    try:
        th.check(account, client)
    except TooManyAttempts as e:
        assert e.status_code == 429 and e.headers == {"Retry-After": str(e.extra["retry_after_s"])}
        return e.extra["retry_after_s"]
    return None


def test_each_failure_past_the_free_ones_doubles_the_wait_up_to_the_cap():
    clock = Clock()
    th = LoginThrottle(3, 3600.0, base_delay_s=2.0, max_delay_s=20.0, address_free_failures=1000, clock=clock)
    for _ in range(3):
        assert _waits(th, "Coach@Team", "10.0.0.1") is None
        th.failed("coach@team ", "10.0.0.1")               # any spelling of the account
    assert _waits(th, "coach@team", "10.0.0.1") is None    # three free failures: no wait yet
    waits = []
    for _ in range(6):
        th.failed("coach@team", "10.0.0.1")
        waits.append(_waits(th, "COACH@team", "10.0.0.1"))
        clock.t += waits[-1]                                 # wait it out
        assert _waits(th, "coach@team", "10.0.0.1") is None
    assert waits == [2, 4, 8, 16, 20, 20]
    assert _waits(th, "coach@team", "10.0.0.2") is None    # the same account from elsewhere: no wait
    assert _waits(th, "other@team", "10.0.0.1") is None    # another account from the same address: no wait


def test_a_success_clears_the_account_and_counts_are_forgotten():
    clock = Clock()
    th = LoginThrottle(1, 100.0, base_delay_s=5.0, clock=clock)
    th.failed("x@team", "10.0.0.1")
    th.failed("x@team", "10.0.0.1")
    assert _waits(th, "x@team", "10.0.0.1") == 5
    clock.t += 5
    th.succeeded("x@team", "10.0.0.1")
    th.failed("x@team", "10.0.0.1")
    assert _waits(th, "x@team", "10.0.0.1") is None        # one free failure again after the success
    th.failed("x@team", "10.0.0.1")
    assert _waits(th, "x@team", "10.0.0.1") == 5
    clock.t += 101                                          # forgotten 100 s after the last failure
    th.failed("x@team", "10.0.0.1")
    assert _waits(th, "x@team", "10.0.0.1") is None


def test_attempt_counts_only_wrong_passwords():
    from throwlab.services.errors import Forbidden, Unauthorized

    th = LoginThrottle(0, 100.0, base_delay_s=30.0, clock=Clock())

    def wrong():
        raise Unauthorized("wrong email or password")

    def refused():
        raise Forbidden("not a password problem")

    with pytest.raises(Forbidden):
        th.attempt("a@t", "10.0.0.1", refused)
    assert th.attempt("a@t", "10.0.0.1", lambda: "row") == "row"
    with pytest.raises(Unauthorized):
        th.attempt("a@t", "10.0.0.1", wrong)
    with pytest.raises(TooManyAttempts, match="wait 30 s"):
        th.attempt("a@t", "10.0.0.1", lambda: "row")       # refused before the check runs


def test_a_real_server_slows_guessing(tmp_path):
    srv = ServerProcess(tmp_path, THROWLAB_LOGIN_MAX_FAILURES="3", THROWLAB_LOGIN_DELAY_S="2").start()
    try:
        admin = Api(srv, ADMIN_EMAIL, ADMIN_PASSWORD)
        team = admin.ok("POST", "/teams", 201, json={"name": "guessing"})
        make_users(admin, team["id"], "g")
        login = lambda email, pw: httpx.post(srv.url + API + "/auth/login",  # noqa: E731
                                             json={"email": email, "password": pw}, timeout=30)
        for _ in range(4):
            assert login("g-coach@test", "guess-guess").status_code == 401
        r = login("g-coach@test", "player-password-1")  # right password, same address: wait first
        assert r.status_code == 429 and r.headers["Retry-After"] in {"1", "2"}, r.text
        assert "too many wrong passwords" in r.json()["detail"] and r.json()["retry_after_s"] >= 1
        assert login("g-staff@test", "player-password-1").status_code == 200   # other accounts log in
        time.sleep(2.2)
        assert login("g-coach@test", "player-password-1").status_code == 200
    finally:
        srv.stop()
