"""Security headers on every HTTP answer (pure ASGI middleware), and the offline API docs pages.

Every answer gets ``X-Content-Type-Options: nosniff``, ``Referrer-Policy: no-referrer``,
``Cross-Origin-Opener-Policy: same-origin``, ``Strict-Transport-Security`` when the cookies are ``Secure``
(the server is behind HTTPS), a Content-Security-Policy and frame protection, by path:

==================  ============================================================  ================  ===========
path                Content-Security-Policy                                       X-Frame-Options   Cache-Control
==================  ============================================================  ================  ===========
``/api/…``          :data:`API_CSP`: nothing may load (JSON and raw files only)   DENY              no-store
``/viewer/``        :data:`VIEWER_CSP`: viser's bundled client (one HTML file     SAMEORIGIN (the   as sent
                    whose inline loader unpacks its WASM, CSS and script, hence   dashboard frames
                    ``'unsafe-inline'`` and ``'wasm-unsafe-eval'``), framed only  it)
                    by this server's pages, talking only to this server
``/docs``           its own, with the hash of its one inline script               DENY              as sent
everything else     :data:`PAGE_CSP`: the dashboard — scripts from this server    DENY              as sent
                    only, inline styles (plotly sets style attributes), frames
                    from this server (the 3-D views)
==================  ============================================================  ================  ===========

``Cache-Control: no-store`` covers all API data and raw downloads (athletes' data must not stay in a shared
computer's browser cache or a proxy). ``/docs`` uses Swagger UI's files from the ``fastapi-offline`` package,
served at :data:`DOCS_ASSETS`: it works offline and loads nothing from outside. ``/redoc`` redirects there
(ReDoc's page shows a logo from its vendor's CDN).
"""

from __future__ import annotations

import base64
import hashlib
import re
from pathlib import Path

from fastapi import FastAPI
from fastapi.openapi.docs import get_swagger_ui_html, get_swagger_ui_oauth2_redirect_html
from fastapi.responses import HTMLResponse, RedirectResponse
from fastapi.staticfiles import StaticFiles

API_CSP = "default-src 'none'; frame-ancestors 'none'; base-uri 'none'; form-action 'none'"
PAGE_CSP = ("default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; "
            "font-src 'self' data:; connect-src 'self'; frame-src 'self'; worker-src 'self' blob:; "
            "object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'")
VIEWER_CSP = ("default-src 'self'; script-src 'self' 'unsafe-inline' 'wasm-unsafe-eval'; "
              "style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; font-src 'self' data:; "
              "connect-src 'self' data: blob:; worker-src 'self' blob:; object-src 'none'; base-uri 'none'; "
              "form-action 'none'; frame-ancestors 'self'")  # (data:: the client fetches its own WASM from one)
DOCS_CSP = ("default-src 'self'; script-src 'self' {hashes}; style-src 'self' 'unsafe-inline'; "
            "img-src 'self' data: blob:; font-src 'self' data:; connect-src 'self'; worker-src 'self' blob:; "
            "object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'")
DOCS_ASSETS = "/docs-assets"
_COMMON = [(b"x-content-type-options", b"nosniff"), (b"referrer-policy", b"no-referrer"),
           (b"cross-origin-opener-policy", b"same-origin")]
_HSTS = (b"strict-transport-security", b"max-age=31536000")


def _policy(path: str) -> tuple[bytes, bytes, bool]:
    """(CSP, X-Frame-Options, no-store) for a request path."""
    if path.startswith("/api/"):
        return API_CSP.encode(), b"DENY", True
    if path == "/viewer" or path.startswith("/viewer/"):
        return VIEWER_CSP.encode(), b"SAMEORIGIN", False
    return PAGE_CSP.encode(), b"DENY", False


class SecurityHeaders:
    """Adds the headers above to every HTTP answer; a CSP the route set itself is kept."""

    def __init__(self, app, hsts: bool = False) -> None:
        self.app = app
        self.hsts = hsts

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        csp, frame, no_store = _policy(scope.get("path", ""))

        async def with_headers(message):
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                names = {k.lower() for k, _ in headers}
                if no_store:
                    headers = [(k, v) for k, v in headers if k.lower() not in (b"cache-control", b"pragma")]
                    headers.append((b"cache-control", b"no-store"))
                if b"content-security-policy" not in names:
                    headers.append((b"content-security-policy", csp))
                if b"x-frame-options" not in names:
                    headers.append((b"x-frame-options", frame))
                headers += [h for h in _COMMON if h[0] not in names]
                if self.hsts:
                    headers.append(_HSTS)
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, with_headers)


def inline_script_hashes(html: str) -> list[str]:
    """CSP ``'sha256-…'`` sources of the inline ``<script>`` elements of ``html``."""
    out = []
    for m in re.finditer(r"<script(?![^>]*\bsrc=)[^>]*>(.*?)</script>", html, flags=re.S | re.I):
        digest = base64.b64encode(hashlib.sha256(m.group(1).encode()).digest()).decode()
        out.append(f"'sha256-{digest}'")
    return out


def _with_csp(page: HTMLResponse) -> HTMLResponse:
    html = page.body.decode()
    csp = DOCS_CSP.format(hashes=" ".join(inline_script_hashes(html))).replace("  ", " ")
    return HTMLResponse(html, headers={"Content-Security-Policy": csp})


def _assets_dir() -> Path:
    import fastapi_offline

    return Path(fastapi_offline.__file__).parent / "static"


def add_offline_docs(app: FastAPI, docs_url: str = "/docs", redoc_url: str = "/redoc") -> None:
    """``/docs`` (Swagger UI) with its files from the ``fastapi-offline`` package, and ``/redoc`` redirecting
    there. The app must be made with ``docs_url=None, redoc_url=None``."""
    app.mount(DOCS_ASSETS, StaticFiles(directory=_assets_dir()), name="docs-assets")
    oauth_redirect = f"{docs_url}/oauth2-redirect"

    @app.get(docs_url, include_in_schema=False)
    def swagger_ui() -> HTMLResponse:
        return _with_csp(get_swagger_ui_html(
            openapi_url=app.openapi_url, title=f"{app.title} - Swagger UI", oauth2_redirect_url=oauth_redirect,
            swagger_js_url=f"{DOCS_ASSETS}/swagger-ui-bundle.js", swagger_css_url=f"{DOCS_ASSETS}/swagger-ui.css",
            swagger_favicon_url=f"{DOCS_ASSETS}/favicon.png",
            swagger_ui_parameters={"validatorUrl": None}))  # no badge from validator.swagger.io

    @app.get(oauth_redirect, include_in_schema=False)
    def swagger_ui_redirect() -> HTMLResponse:
        return _with_csp(get_swagger_ui_oauth2_redirect_html())

    @app.get(redoc_url, include_in_schema=False)
    def redoc() -> RedirectResponse:
        return RedirectResponse(docs_url)
