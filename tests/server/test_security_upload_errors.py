"""Security audit (issue 12, item 12, first part): an upload's error names the file as the user sent it.

The worker reads an uploaded zip from a temporary file; its messages named that file — the server's path
(``/tmp/throwlab-upload-…/session.zip``: a detail of the server's file system) instead of the user's file,
renamed (``export.data`` became ``export.data.zip``), and a 300-character name could not even be written (an
internal OSError). A member was named without the folder it has in the zip. Now ``detail`` and ``file`` name
the bundle by its name as sent and a member as it is named inside the zip, for every kind of refusal, and
nothing of the server's paths appears.
"""

from __future__ import annotations

import io
import zipfile

import pytest

from .conftest import PASSWORD, Api, make_users, raw_file_count, zip_bytes

SERVER_PATH_HINTS = ("/tmp", "throwlab-upload", "tmp/", "\\")


@pytest.fixture(scope="module")
def ctx(server, admin, bundles):
    team = admin.ok("POST", "/teams", 201, json={"name": "Names as sent"})
    ids = make_users(admin, team["id"], "sentnames")
    coach = Api(server, "sentnames-coach@test", PASSWORD)
    return {"coach": coach, "admin": admin, "athlete": ids["athlete"], "server": server,
            "files": bundles(250.0, 1, 83)}


def _refusal(c, r, bundle_name: str) -> dict:
    """A 422 that stored nothing and shows no server path; returns the body."""
    assert r.status_code == 422, r.text
    body = r.json()
    for hint in SERVER_PATH_HINTS:
        assert hint not in body["detail"] and hint not in str(body.get("file")), body
    assert bundle_name in body["detail"], body
    return body


def _counts(c) -> tuple[int, int, int]:
    a = c["admin"]
    return a.ok("GET", "/sessions", params={"limit": 1})["total"], a.ok("GET", "/jobs")["total"], \
        raw_file_count(c["server"])


def test_a_damaged_zip_is_named_as_sent_not_by_the_servers_temporary_path(ctx):
    before = _counts(ctx)
    damaged = b"PK\x03\x04" + b"\x00" * 200  # zip magic, then nothing a zip reader accepts
    body = _refusal(ctx, ctx["coach"].upload_zip(ctx["athlete"], damaged, name="my session.zip"), "my session.zip")
    assert body["file"] == "my session.zip"
    assert body["detail"].startswith("my session.zip: "), body
    assert "zip" in body["detail"] and ("damaged" in body["detail"] or "not a valid" in body["detail"])
    assert _counts(ctx) == before


def test_a_name_without_zip_suffix_is_kept_as_it_is(ctx):
    data = zip_bytes({"notes.txt": b"no sensor files\n"})
    body = _refusal(ctx, ctx["coach"].upload_zip(ctx["athlete"], data, name="export.data"), "export.data")
    assert body["file"] == "export.data"
    assert "export.data.zip" not in body["detail"]
    assert "upper_arm.csv and forearm.csv missing" in body["detail"], body


def test_a_very_long_name_is_refused_by_what_is_wrong_with_the_bundle_naming_it(ctx):
    """A 300-character name could not be the worker's temporary file name (ENAMETOOLONG: an internal error)."""
    name = "a" * 296 + ".zip"
    data = zip_bytes({"notes.txt": b"no sensor files\n"})
    body = _refusal(ctx, ctx["coach"].upload_zip(ctx["athlete"], data, name=name), name)
    assert body["file"] == name and "missing" in body["detail"], body


def test_a_member_inside_a_folder_is_named_with_its_folder_and_the_bundle(ctx):
    files = dict(ctx["files"])
    lines = files["upper_arm.csv"].decode().splitlines(keepends=True)
    lines[2] = "1.0,2.0\n"  # line 3: too few values
    files["upper_arm.csv"] = "".join(lines).encode()
    data = zip_bytes(files, folder="session_03/")
    body = _refusal(ctx, ctx["coach"].upload_zip(ctx["athlete"], data, name="week 2.zip"), "week 2.zip")
    assert (body["file"], body["line"]) == ("session_03/upper_arm.csv", 3), body
    assert body["detail"].startswith("week 2.zip: session_03/upper_arm.csv, line 3"), body


def test_a_member_at_the_top_keeps_its_plain_name_and_the_bundle_is_named_too(ctx):
    files = dict(ctx["files"])
    files["session.json"] = b"{not json"
    body = _refusal(ctx, ctx["coach"].upload_zip(ctx["athlete"], zip_bytes(files), name="tuesday.zip"), "tuesday.zip")
    assert body["file"] == "session.json", body
    assert body["detail"].startswith("tuesday.zip: session.json"), body


def test_a_refused_member_name_is_shown_as_it_is_in_the_zip(ctx):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, content in ctx["files"].items():
            zf.writestr(name, content)
        zf.writestr("../escape.txt", b"x")
    body = _refusal(ctx, ctx["coach"].upload_zip(ctx["athlete"], buf.getvalue(), name="odd.zip"), "odd.zip")
    assert "../escape.txt" in body["detail"] and body["file"] == "../escape.txt", body


def test_separate_files_are_named_as_sent(ctx):
    files = {"upper_arm.csv": b"Time (s)\nabc\n", "forearm.csv": ctx["files"]["forearm.csv"]}
    r = ctx["coach"].upload_files(ctx["athlete"], files)
    assert r.status_code == 422, r.text
    body = r.json()
    assert body["file"] == "upper_arm.csv" and body["detail"].startswith("upper_arm.csv"), body
    for hint in SERVER_PATH_HINTS:
        assert hint not in body["detail"], body
