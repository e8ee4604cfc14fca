"""Security audit (issue 12, item 3): a session the server accepts can always be analysed again.

Before, the stored raw files were written back into a temporary folder for each re-analysis, so a member name
that no file system holds (a 300-character name; ``a.txt`` beside ``a.txt/b.txt``) uploaded with 202, was
analysed once from memory and then failed every re-analysis with an internal OSError. Now:

- such names are refused at upload, 422 naming the member, and nothing is stored;
- the names that are accepted (long but legal, nested, non-ASCII) upload, analyse, and re-analyse to the same
  throws: a re-analysis reads the raw files from memory, never through the file system.
"""

from __future__ import annotations

import pytest

from .conftest import PASSWORD, Api, make_users, raw_file_count, zip_bytes


@pytest.fixture(scope="module")
def ctx(server, admin, bundles):
    team = admin.ok("POST", "/teams", 201, json={"name": "Member names"})
    ids = make_users(admin, team["id"], "names")
    return {"coach": Api(server, "names-coach@test", PASSWORD), "athlete": ids["athlete"], "server": server,
            "files": bundles(250.0, 1, 71)}


def _counts(c) -> tuple[int, int, int]:
    coach = c["coach"]
    return (coach.ok("GET", "/sessions", params={"athlete_id": c["athlete"]})["total"],
            coach.ok("GET", "/jobs")["total"], raw_file_count(c["server"]))


LONG = "n" * 300 + ".txt"


@pytest.mark.parametrize("extra, named", [
    ({LONG: b"x"}, "nnnnnnnnnn"),                                      # a 304-byte name
    ({f"notes/{LONG}": b"x"}, "notes/nnnn"),                           # … as a part of a path
    ({"a.txt": b"file", "a.txt/b.txt": b"inside"}, "a.txt"),           # a file that is also a folder
    ({"deep/" + "d/" * 600 + "x.txt": b"x"}, "deep/d/d/"),             # longer than 1024 bytes in all
    ({"tab\there.txt": b"x"}, "tab"),                                  # a control character
])
def test_names_no_folder_can_hold_are_refused_at_upload_naming_the_member(ctx, extra, named):
    before = _counts(ctx)
    r = ctx["coach"].upload_zip(ctx["athlete"], zip_bytes(dict(ctx["files"], **extra)))
    assert r.status_code == 422, r.text
    body = r.json()
    assert named in body["file"] and named in body["detail"], body
    assert any(p in body["detail"] for p in ("not an acceptable file name", "both a file and the folder")), body
    assert _counts(ctx) == before


def test_a_300_character_file_name_among_separate_files_is_refused(ctx):
    before = _counts(ctx)
    r = ctx["coach"].upload_files(ctx["athlete"], dict(ctx["files"], **{LONG: b"x"}))
    assert r.status_code == 422, r.text
    assert "nnnnnnnn" in r.json()["detail"] and "bytes" in r.json()["detail"]
    assert _counts(ctx) == before


def test_accepted_names_upload_analyse_and_reanalyse(ctx):
    """Names at the limits that are accepted: a re-analysis loads them again and gives the same throws."""
    coach = ctx["coach"]
    extra = {"n" * 255: b"longest name part",                        # 255 bytes: the most a part may have
             "notes/" + "/".join(["folder"] * 100) + "/x.txt": b"deep",  # 100 levels, < 1024 bytes
             "zusätzliche Notizen – Übung 3.txt": "ä".encode(),
             "a.txt": b"a file", "a.txt.d/b.txt": b"beside, not inside"}
    files = dict(ctx["files"], **extra)
    r = coach.upload_zip(ctx["athlete"], zip_bytes(files))
    assert r.status_code == 202, r.text
    sid, job = r.json()["session"]["id"], r.json()["job"]["id"]
    assert coach.wait_job(job)["status"] == "done"
    first = coach.ok("GET", "/throws", params={"session_id": sid})
    assert first["total"] == 1
    stored = {f["name"] for f in coach.ok("GET", f"/sessions/{sid}")["files"]}
    assert stored == set(files)

    again = coach.ok("POST", f"/sessions/{sid}/reanalyze", 202)
    done = coach.wait_job(again["id"])
    assert done["status"] == "done", done
    second = coach.ok("GET", "/throws", params={"session_id": sid})
    assert [t["peak_elbow_varus_torque_nm"] for t in second["items"]] == \
           [t["peak_elbow_varus_torque_nm"] for t in first["items"]]
    for name, content in extra.items():
        assert coach.get(f"/sessions/{sid}/files/{name}").content == content


def test_a_session_stored_before_with_such_names_is_analysed_again(tmp_path, bundles):
    """Sessions accepted before names were checked (a 300-character name; a.txt beside a.txt/b.txt) re-analyse:
    the job's worker loads the raw files from memory (before: OSError writing them into a folder)."""
    from throwlab.jobs import worker
    from throwlab.store.raw import LocalRawStore

    raw = LocalRawStore(tmp_path / "raw")
    files = dict(bundles(250.0, 1, 71), **{LONG: b"long", "a.txt": b"file", "a.txt/b.txt": b"inside"})
    stored = {name: raw.put(content) for name, content in files.items()}
    out = worker.run_analysis(None, stored, None, raw_config=raw.config)
    assert len(out.throws) == 1
