"""Bad uploads through the real server: a clear 4xx with the reader's message, and nothing stored — no session,
no job, no raw file. The server under test has an 8 MB upload limit."""

from __future__ import annotations

import pytest

from .conftest import PASSWORD, Api, make_users, raw_file_count, zip_bytes


@pytest.fixture(scope="module")
def ctx(server, admin, bundles):
    team = admin.ok("POST", "/teams", 201, json={"name": "Bad input"})
    ids = make_users(admin, team["id"], "bad")
    coach = Api(server, "bad-coach@test", PASSWORD)
    files = bundles(250.0, 1, 31)
    assert coach.upload_zip(ids["athlete"], zip_bytes(files)).status_code == 202  # the "already there" session
    return {"coach": coach, "athlete": ids["athlete"], "files": files}


def _edit_line(csv: bytes, line: int, column: int, value: str) -> bytes:
    lines = csv.decode().splitlines()
    parts = lines[line - 1].split(",")
    parts[column] = value
    lines[line - 1] = ",".join(parts)
    return ("\n".join(lines) + "\n").encode()


def _cases(files: dict[str, bytes]) -> dict[str, tuple[str, dict | bytes, int, list[str], dict]]:
    """name → (how: "zip"/"files"/"bundle-raw", payload, status, words in the message, fields of the answer)."""
    no_forearm = {n: c for n, c in files.items() if n != "forearm.csv"}
    # the forearm sensor stops after 8 s of a longer session (different row counts alone are accepted)
    stopped = dict(files, **{"forearm.csv": b"".join(files["forearm.csv"].splitlines(keepends=True)[:2002])})
    malformed = dict(files, **{"upper_arm.csv": _edit_line(files["upper_arm.csv"], 12, 2, "abc")})
    damaged = zip_bytes(files)[:5000]
    cases = {
        "wrong type (a picture as the bundle)": ("bundle-raw", b"\x89PNG\r\n\x1a\n" + b"\0" * 100, 415,
                                                 ["wrong file type", "not a .zip"], {}),
        "wrong type (a spreadsheet among the files)": ("files", {**files, "results.xlsx": b"PK\x03\x04zzz"}, 415,
                                                       ["results.xlsx"], {}),
        "malformed CSV": ("zip", malformed, 422, ["upper_arm.csv, line 12", "Gyroscope Y", "not a number"],
                          {"file": "upper_arm.csv", "line": 12, "field": "Gyroscope Y (deg/s)"}),
        "missing sensor file": ("files", no_forearm, 422, ["forearm.csv missing"], {}),
        "sensor stopped mid-session": ("zip", stopped, 422, ["forearm.csv, line 2002", "stops at 8.0 s",
                                                              "stopped mid-session"],
                                       {"file": "forearm.csv", "line": 2002}),
        "damaged zip": ("bundle-raw", damaged, 422, ["damaged"], {}),
        "zip member escaping the bundle": ("zip", {**files, "../../escape.txt": b"x"}, 422,
                                           ["../../escape.txt", "not an acceptable file name"], {}),
        "duplicate upload (same files in a folder of a zip)": ("zip-folder", files, 409, ["already uploaded"], {}),
    }
    assert list(cases) == CASE_NAMES
    return cases


CASE_NAMES = ["wrong type (a picture as the bundle)", "wrong type (a spreadsheet among the files)", "malformed CSV",
              "missing sensor file", "sensor stopped mid-session", "damaged zip", "zip member escaping the bundle",
              "duplicate upload (same files in a folder of a zip)"]


@pytest.mark.parametrize("case", CASE_NAMES)
def test_bad_uploads_get_the_readers_message_and_store_nothing(server, ctx, case):
    coach, aid = ctx["coach"], ctx["athlete"]
    how, payload, status, words, fields = _cases(ctx["files"])[case]
    sessions_before = coach.ok("GET", "/sessions", params={"athlete_id": aid})["total"]
    jobs_before = coach.ok("GET", "/jobs")["total"]
    raw_before = raw_file_count(server)
    if how == "zip":
        r = coach.upload_zip(aid, zip_bytes(payload))
    elif how == "zip-folder":
        r = coach.upload_zip(aid, zip_bytes(payload, folder="my session/"))
    elif how == "bundle-raw":
        r = coach.upload_zip(aid, payload, name="upload.zip" if "zip" in case else "photo.png")
    else:
        r = coach.upload_files(aid, payload)
    assert r.status_code == status, r.text
    body = r.json()
    for w in words:
        assert w in body["detail"], body
    for k, v in fields.items():
        assert body[k] == v, body
    assert coach.ok("GET", "/sessions", params={"athlete_id": aid})["total"] == sessions_before
    assert coach.ok("GET", "/jobs")["total"] == jobs_before
    assert raw_file_count(server) == raw_before


def test_an_upload_over_the_limit_gets_413_with_or_without_a_content_length(server, ctx):
    coach, aid = ctx["coach"], ctx["athlete"]
    big = b"PK\x03\x04" + b"x" * (9 * 1024 * 1024)
    sessions_before = coach.ok("GET", "/sessions", params={"athlete_id": aid})["total"]
    r = coach.upload_zip(aid, big)
    assert r.status_code == 413 and "8 MB" in r.json()["detail"], r.text

    def chunks():
        boundary = b"--xyz\r\n"
        yield boundary + b'Content-Disposition: form-data; name="bundle"; filename="big.zip"\r\n' \
                         b"Content-Type: application/zip\r\n\r\n"
        for _ in range(9):
            yield b"x" * (1024 * 1024)
        yield b"\r\n--xyz--\r\n"

    r = coach.client.post("/sessions", content=chunks(), params={},
                          headers={"Content-Type": "multipart/form-data; boundary=xyz"})
    assert r.status_code == 413, r.text
    assert coach.ok("GET", "/sessions", params={"athlete_id": aid})["total"] == sessions_before
    assert coach.upload_zip(aid, b"PK\x03\x04" + b"x" * 1000).status_code == 422  # the server is fine after it


def test_wrong_shapes_of_an_upload(ctx):
    coach, aid = ctx["coach"], ctx["athlete"]
    r = coach.post("/sessions", data={"athlete_id": str(aid)})
    assert r.status_code == 422 and "no files" in r.json()["detail"]
    r = coach.post("/sessions", data={"athlete_id": str(aid)},
                   files=[("bundle", ("a.zip", zip_bytes(ctx["files"]), "application/zip")),
                          ("files", ("upper_arm.csv", ctx["files"]["upper_arm.csv"], "text/csv"))])
    assert r.status_code == 422 and "not both" in r.json()["detail"]
    r = coach.post("/sessions", files={"bundle": ("a.zip", zip_bytes(ctx["files"]), "application/zip")})
    assert r.status_code == 422 and "athlete_id" in r.json()["detail"]
    r = coach.upload_zip(aid, zip_bytes(ctx["files"]), setup_id="999999")
    assert r.status_code == 404


def test_files_with_different_rows_are_accepted(server, ctx):
    """Two sensors that lost samples independently are not bad input: the reader puts them on one clock."""
    files = ctx["files"]
    lines = files["forearm.csv"].splitlines(keepends=True)
    fewer = dict(files, **{"forearm.csv": b"".join(lines[:3000] + lines[3005:])})   # 5 forearm samples lost
    r = ctx["coach"].upload_zip(ctx["athlete"], zip_bytes(fewer))
    assert r.status_code == 202, r.text
