"""Security audit (issue 12, item 5): security headers, and /docs without a CDN.

Before: no Content-Security-Policy, no frame protection (clickjacking), no nosniff, no Referrer-Policy, no
``Cache-Control: no-store`` on API data and raw downloads; ``/docs`` loaded Swagger UI from a CDN (a blank page
offline, an outside origin in the page). Now (api/headers.py): every answer carries them — by path: the API
loads nothing and is never framed or stored, the dashboard runs only this server's scripts, viser's client may
be framed by this server's pages only — and /docs uses the files of the ``fastapi-offline`` package (/redoc
redirects there). A real Chromium walks the dashboard (roster → athlete → session → throw with its 3-D replay) and /docs:
no CSP violation, no request to another origin.
"""

from __future__ import annotations

import base64
import hashlib
import re
from urllib.parse import urlsplit

import httpx
import pytest

from tests.browser.conftest import browser  # noqa: F401  (the browser tests' fixture: Debian's chromium)

from .conftest import API, PASSWORD, Api, make_users, zip_bytes

COMMON = {"x-content-type-options": "nosniff", "referrer-policy": "no-referrer"}


@pytest.fixture(scope="module")
def ctx(server, admin, bundles):
    team = admin.ok("POST", "/teams", 201, json={"name": "Headers"})
    ids = make_users(admin, team["id"], "hdr")
    coach = Api(server, "hdr-coach@test", PASSWORD)
    up = coach.upload_zip(ids["athlete"], zip_bytes(bundles(250.0, 1, 71)))
    assert up.status_code == 202, up.text
    assert coach.wait_job(up.json()["job"]["id"])["status"] == "done"
    sid = up.json()["session"]["id"]
    throw = coach.ok("GET", "/throws", params={"session_id": sid})["items"][0]
    return {"server": server, "coach": coach, "session": sid, "throw": throw["id"], "athlete": ids["athlete"]}


def _csp(r: httpx.Response) -> dict[str, str]:
    out = {}
    for part in r.headers["content-security-policy"].split(";"):
        name, _, value = part.strip().partition(" ")
        out[name] = value
    return out


def _check_common(r: httpx.Response) -> None:
    for k, v in COMMON.items():
        assert r.headers.get(k) == v, (str(r.url), k, r.headers)
    assert "content-security-policy" in r.headers and "x-frame-options" in r.headers, (str(r.url), r.headers)


def test_api_answers_load_nothing_are_never_framed_nor_stored(ctx):
    c, sid, tid = ctx["coach"], ctx["session"], ctx["throw"]
    name = c.ok("GET", f"/sessions/{sid}")["files"][0]["name"]
    answers = [c.get("/auth/me"), c.get(f"/sessions/{sid}"), c.get(f"/sessions/{sid}/files/{name}"),
               c.get(f"/dashboard/throws/{tid}"), c.get(f"/dashboard/throws/{tid}/scene.viser"),
               c.get("/throws/999999999"), httpx.get(ctx["server"].url + API + "/auth/me"),
               c.post("/sessions", content=b"x" * (9 * 1024 * 1024), headers={"Content-Type": "application/zip"}),
               c.post("/teams", json={"name": ""}), c.get("/no/such/route")]
    assert [r.status_code for r in answers] == [200, 200, 200, 200, 200, 404, 401, 413, 422, 404]
    for r in answers:
        _check_common(r)
        assert r.headers["cache-control"] == "no-store", (str(r.url), r.headers)
        assert r.headers["x-frame-options"] == "DENY"
        csp = _csp(r)
        assert csp["default-src"] == "'none'" and csp["frame-ancestors"] == "'none'", csp


def test_pages_get_a_csp_that_allows_this_server_only(ctx):
    base = ctx["server"].url
    for path in ("/", "/app.js", "/vendor/plotly.min.js"):
        r = httpx.get(base + path)
        assert r.status_code == 200, path
        _check_common(r)
        csp = _csp(r)
        assert csp["default-src"] == "'self'" and csp["script-src"] == "'self'" and csp["object-src"] == "'none'"
        assert csp["frame-ancestors"] == "'none'" and r.headers["x-frame-options"] == "DENY"
        assert csp["frame-src"] == "'self'"                 # the 3-D views
    r = httpx.get(base + "/viewer/")
    _check_common(r)
    csp = _csp(r)
    assert r.headers["x-frame-options"] == "SAMEORIGIN" and csp["frame-ancestors"] == "'self'"
    assert csp["connect-src"] == "'self' data: blob:" and "'wasm-unsafe-eval'" in csp["script-src"]


def test_docs_are_served_from_this_server(ctx):
    base = ctx["server"].url
    assert httpx.get(base + "/redoc").headers["location"] == "/docs"
    for page in ("/docs", "/docs/oauth2-redirect"):
        r = httpx.get(base + page)
        assert r.status_code == 200
        _check_common(r)
        html = r.text
        urls = re.findall(r"""(?:src|href)=["']([^"']+)["']""", html) + re.findall(r"url:\s*'([^']+)'", html)
        assert not [u for u in urls if urlsplit(u).netloc], urls      # nothing from another origin
        assert "cdn.jsdelivr" not in html and "fonts.googleapis" not in html and "tiangolo" not in html
        for u in urls:
            assert httpx.get(base + u).status_code == 200, u
        scripts = re.findall(r"<script>(.*?)</script>", html, flags=re.S)
        hashes = {"'sha256-" + base64.b64encode(hashlib.sha256(s.encode()).digest()).decode() + "'" for s in scripts}
        csp = _csp(r)
        assert hashes <= set(csp["script-src"].split()) and "'unsafe-inline'" not in csp["script-src"], csp



class Watch:
    """CSP violations (console) and requests to other origins of one page."""

    def __init__(self, page, origin: str) -> None:
        self.violations: list[str] = []
        self.foreign: list[str] = []
        page.on("console", lambda m: self.violations.append(m.text) if "Content Security Policy" in m.text else None)
        page.on("request", lambda r: self.foreign.append(r.url)
                if urlsplit(r.url).scheme in ("http", "https", "ws", "wss") and
                urlsplit(r.url).netloc != urlsplit(origin).netloc else None)

    def check(self) -> None:
        assert not self.violations, self.violations
        assert not self.foreign, self.foreign


def test_the_dashboard_and_its_3d_view_work_under_the_csp(ctx, browser):
    base = ctx["server"].url
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    watch = Watch(page, base)
    page.goto(f"{base}/#/login")
    page.fill("#email", "hdr-coach@test")
    page.fill("#password", PASSWORD)
    page.click("button[type=submit]")
    page.wait_for_selector("header.top:not([hidden])")
    page.wait_for_selector("table tbody tr.link")
    page.goto(f"{base}/#/athletes/{ctx['athlete']}")
    page.wait_for_selector(".js-plotly-plot .main-svg")
    page.goto(f"{base}/#/throws/{ctx['throw']}")
    page.wait_for_selector("#c-rot .main-svg")
    page.frame_locator("#viewer").locator("canvas").first.wait_for(timeout=60000)
    page.wait_for_timeout(3000)     # the recording loads and plays
    watch.check()
    page.close()


def test_swagger_ui_renders_offline_under_the_csp(ctx, browser):
    base = ctx["server"].url
    page = browser.new_page()
    watch = Watch(page, base)
    page.goto(f"{base}/docs")
    page.wait_for_selector(".swagger-ui .info .title", timeout=30000)
    assert "throwlab" in page.locator(".swagger-ui .info .title").inner_text()
    page.wait_for_selector(".opblock-tag-section", timeout=30000)
    page.locator(".opblock-tag-section").first.click()                 # an operation opens
    page.wait_for_selector(".opblock", timeout=30000)
    watch.check()
    page.close()
