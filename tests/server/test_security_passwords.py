"""Security audit (issue 12, item 9): the password policy.

Before: any 8 characters passed ("password", "12345678", eight spaces, the account's own email), and there was
no maximum (a 10 MB password cost 0.8 s of argon2 per try). Now (services/passwords.py, NIST SP 800-63B):
8 to 256 characters, checked before hashing (a login may send 1024); not only spaces, one repeated character
or a run; not one of the 8,354 common passwords shipped as package data; not the email or name; no
composition rules. Each refusal is a 422 whose ``detail`` says why in plain words.
"""

from __future__ import annotations

import time

import httpx
import pytest

from throwlab.services import passwords

from .conftest import ADMIN_EMAIL, ADMIN_PASSWORD, API, PASSWORD, Api, ServerProcess

REFUSED = [
    ("password", "most common passwords"),
    ("12345678", "run like"),                # (and common)
    ("Baseball1", "most common passwords"),  # compared lower-cased
    ("iloveyou", "most common passwords"),
    ("        ", "only spaces"),
    ("\t\t\t\t  \n ", "only spaces"),
    ("aaaaaaaaaaaa", "repeated"),
    ("abcdefghij", "run like"),
    ("98765432", "run like"),
    ("short1!", "at least 8 characters"),
    ("x" * 200 + "y" * 57, "at most 256 characters"),
]


@pytest.mark.parametrize("password, words", REFUSED)
def test_the_policy_refuses(password, words):
    problem = passwords.password_problem(password, "coach.kimberly@club.example", "Kimberly Lee")
    assert problem is not None and words in problem, problem


@pytest.mark.parametrize("password", ["coach.kimberly@club.example", "COACH.KIMBERLY@club.example", "coach.kimberly",
                                      "Kimberly Lee", "kimberlylee", "throwlab"])
def test_the_account_itself_is_not_a_password(password):
    problem = passwords.password_problem(password, "coach.kimberly@club.example", "Kimberly Lee")
    assert problem is not None and ("email" in problem or "name" in problem), problem


@pytest.mark.parametrize("password", ["correct horse battery staple", "bullpen at six", "ПарольДляТренера",
                                      ("pitch " * 43)[:256], "bullpen 12 at 6", "          a", "pitcher!"])
def test_no_composition_rules(password):
    """Long lower-case phrases, any script, no digits or symbols required: fine."""
    assert passwords.password_problem(password, "coach.kimberly@club.example", "Kimberly Lee") is None


def test_the_common_list_is_the_documented_one():
    common = passwords.common_passwords()
    assert len(common) == 8354
    assert all(len(p) >= passwords.MIN_CHARS and p == p.lower() for p in common)
    assert {"password", "baseball", "qwertyuiop", "1q2w3e4r5t"} <= common
    lic = (passwords.COMMON_PASSWORDS_FILE.parent / "common-passwords.LICENSE").read_text()
    assert "Royce Williams" in lic and "Django Software Foundation" in lic


@pytest.fixture(scope="module")
def coach(server, admin) -> tuple[int, Api]:
    uid = admin.ok("POST", "/users", 201, json={"email": "pw-coach@test", "name": "Pat Walshe", "role": "coach",
                                                "password": PASSWORD})["id"]
    return uid, Api(server, "pw-coach@test", PASSWORD, mode="cookie")


@pytest.mark.parametrize("password, words", [
    ("password", "most common"), ("12345678", "run like"), ("        ", "only spaces"),
    ("{email}", "email"), ("Pat Walshe", "name"), ("x" * 257, "256 characters")])
def test_the_api_refuses_weak_new_passwords_with_a_clear_422(server, admin, coach, password, words):
    uid, c = coach
    r = admin.post("/users", json={"email": "pw-new@test", "name": "Pat Walshe", "role": "coach",
                                   "password": password.format(email="pw-new@test")})
    assert r.status_code == 422 and words in r.json()["detail"], r.text
    mine = password.format(email="pw-coach@test")
    r = admin.patch(f"/users/{uid}", json={"password": mine})          # an admin's reset
    assert r.status_code == 422 and words in r.json()["detail"], r.text
    r = c.post("/users/me/password", json={"current_password": PASSWORD, "new_password": mine})
    assert r.status_code == 422 and words in r.json()["detail"], r.text
    assert httpx.post(server.url + API + "/auth/login", json={"email": "pw-coach@test", "password": PASSWORD}
                      ).status_code == 200   # unchanged
    assert all(u["email"] != "pw-new@test" for u in admin.ok("GET", "/users", params={"limit": 500})["items"])


def test_a_good_password_is_taken(admin, coach):
    uid, c = coach
    r = c.post("/users/me/password", json={"current_password": PASSWORD, "new_password": "two seams, one grip"})
    assert r.status_code == 204, r.text
    admin.ok("PATCH", f"/users/{uid}", json={"password": PASSWORD})


def test_huge_passwords_are_refused_before_hashing(server):
    huge = "p" * (4 * 1024 * 1024)   # (the test server takes bodies up to 8 MB)
    t0 = time.perf_counter()
    r = httpx.post(server.url + API + "/auth/login", json={"email": ADMIN_EMAIL, "password": huge}, timeout=60)
    elapsed = time.perf_counter() - t0
    assert r.status_code == 422, r.text[:300]
    assert "1024 characters" in r.json()["detail"] and huge[:100] not in r.text   # the input is not echoed
    assert elapsed < 2.0, elapsed
    r = httpx.post(server.url + API + "/auth/login", json={"email": ADMIN_EMAIL, "password": "p" * 1025})
    assert r.status_code == 422
    assert httpx.post(server.url + API + "/auth/login", json={"email": ADMIN_EMAIL, "password": ADMIN_PASSWORD}
                      ).status_code == 200


def test_a_weak_first_admin_password_stops_the_start_with_the_reason(tmp_path):
    srv = ServerProcess(tmp_path, THROWLAB_ADMIN_PASSWORD="password1")
    with pytest.raises(AssertionError, match="most common passwords"):
        srv.start(timeout=30)
    srv.kill()
