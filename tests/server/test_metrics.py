"""``GET /api/v1/metrics`` (issue 13.3): Prometheus text from the database — what the API reports, in numbers;
admin only; nothing personal in it."""

from __future__ import annotations

import re

import httpx

from .conftest import PASSWORD, Api, make_users, zip_bytes

LINE = re.compile(r'^([a-z_]+)(\{[^}]*\})? (-?[0-9.e+]+|\+Inf)$')


def _parse(text: str) -> dict[str, float]:
    out = {}
    for line in text.splitlines():
        if line.startswith("#") or not line:
            continue
        m = LINE.match(line)
        assert m, line
        out[m.group(1) + (m.group(2) or "")] = float(m.group(3))
    return out


def test_metrics_count_what_the_api_holds_and_only_admins_see_them(server, admin, bundles):
    team = admin.ok("POST", "/teams", 201, json={"name": "Metrics"})
    ids = make_users(admin, team["id"], "met")
    coach = Api(server, "met-coach@test", PASSWORD)
    files = bundles(250.0, 1, 401)
    up = coach.upload_zip(ids["athlete"], zip_bytes(files))
    assert up.status_code == 202, up.text
    assert coach.wait_job(up.json()["job"]["id"], 120)["status"] == "done"
    r = admin.get("/metrics")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/plain; version=0.0.4")
    m = _parse(r.text)
    jobs = admin.ok("GET", "/jobs", params={"limit": 1})["total"]
    assert sum(v for k, v in m.items() if k.startswith("throwlab_jobs{")) == jobs
    assert m["throwlab_sessions"] == admin.ok("GET", "/sessions", params={"limit": 1})["total"]
    hist = "throwlab_analysis_duration_seconds"
    assert m[hist + "_bucket{le=\"+Inf\"}"] == m[hist + "_count"] >= 1
    assert m["throwlab_upload_bytes_count"] >= 1 and m["throwlab_upload_bytes_sum"] >= sum(map(len, files.values()))
    assert m['throwlab_jobs{status="done"}'] >= 1 and m["throwlab_live_sessions"] >= 0
    assert "met-coach" not in r.text and "@" not in r.text
    assert coach.get("/metrics").status_code == 403
    assert httpx.get(f"{server.url}/api/v1/metrics", timeout=10).status_code == 401
