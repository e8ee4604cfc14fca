"""The app factory: ``create_app(settings)``; ``create_app_from_env()`` for ``uvicorn --factory``.

Start-up (the lifespan): create the data folder, take its server lock, apply the migrations, create the first
admin if there are no users, open the store, start the job runner (worker processes, dispatcher) — which
first requeues jobs a dead server left running — and the live hub (``app.state.live``: live sessions'
streams, :mod:`throwlab.api.live_hub`); it also clears upload staging left by a crash, keeps a small disk
reserve (given back when the disk fills, so a failure can still be recorded) and runs the raw-file collector
periodically (docs/architecture.md). Shut-down reverses it: live streams are written and closed (the sessions
stay live and resume later), running jobs go back to the queue without an attempt counted.

Once started, the objects made so far (modules, the app, settings) are frozen out of the garbage collector
(``gc.freeze``): a full collection — which the ~1 MB of lists of a 1 kHz throw's result readily triggers — then
scans only what came later, instead of pausing a live throw's storing for tens of milliseconds.

Run it with one uvicorn process (the default): the server process is the database's single writer, and a
second one on the same data folder refuses to start.
"""

from __future__ import annotations

import gc
import logging
import secrets
import sys
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import RedirectResponse

import throwlab
from throwlab.jobs.queue import SQLiteJobQueue
from throwlab.jobs.runner import JobRunner
from throwlab.api.live_hub import HubSettings, LiveHub
from throwlab.services import users as users_svc
from throwlab.services.errors import Invalid
from throwlab.services.results import store_job_results
from throwlab.services.sessions import analysis_inputs
from throwlab.settings import ServerSettings
from throwlab.store.db import Database, connect
from throwlab.store.lock import ServerLock
from throwlab.store.migrate import migrate
from throwlab.store.raw import LocalRawStore

from . import errors as api_errors
from .headers import SecurityHeaders, add_offline_docs
from .limits import BodySizeLimit, StrictJsonBody
from .routes import (athletes, auth, dashboard, flags, jobs, live, live_view, metrics, sensors, sessions, teams, throws,
                     users)

API_PREFIX = "/api/v1"
log = logging.getLogger("throwlab.server")


def _frontend_dir(settings: ServerSettings) -> Path | None:
    """The dashboard's pages: ``THROWLAB_FRONTEND_DIR``, else the installed package's copy (``throwlab/_frontend``,
    put there by the wheel's build: setup.py), else the checkout's top-level ``frontend/``."""
    if settings.frontend_dir is not None:
        return settings.frontend_dir if (settings.frontend_dir / "index.html").is_file() else None
    here = Path(throwlab.__file__).resolve().parent
    for folder in (here / "_frontend", here.parents[1] / "frontend"):
        if (folder / "index.html").is_file():
            return folder
    return None


def ensure_first_admin(db: Database, settings: ServerSettings) -> str | None:
    """Create the first admin when there are no users; returns a generated password (None if given or not
    needed)."""
    with db.write() as w:
        if users_svc.count_users(w):
            return None
        given = settings.admin_password.get_secret_value() if settings.admin_password else None
        password = given or secrets.token_urlsafe(12)
        try:
            users_svc.create_user_unchecked(w, settings.admin_email, "Administrator", "admin", password)
        except Invalid as exc:
            raise RuntimeError(f"cannot create the first admin {settings.admin_email}: {exc.detail} "
                               f"(THROWLAB_ADMIN_EMAIL / THROWLAB_ADMIN_PASSWORD)") from None
    return None if given else password


def create_app(settings: ServerSettings | None = None) -> FastAPI:
    """The throwlab server as an ASGI app (nothing is opened until the lifespan starts)."""
    settings = settings or ServerSettings()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        import asyncio

        from throwlab.services import sessions as sessions_svc
        from throwlab.store.db import DiskReserve
        from throwlab.store.lock import make_private_dir

        s = settings.prepare()
        lock = ServerLock(s.data_path).acquire()
        try:
            conn = connect(s.db)
            try:
                applied = migrate(conn)
            finally:
                conn.close()
            if applied:
                log.info("database %s: applied migrations %s", s.db, applied)
            db = Database(s.db)
            generated = ensure_first_admin(db, s)
            if generated:
                print(f"throwlab: created the first admin: {s.admin_email} / {generated} (change it under "
                      f"/api/v1/users/me/password)", file=sys.stderr, flush=True)
            raw = LocalRawStore(s.data_path / "raw")
            # what crashes left (upload staging folders, unreferenced files), before anything new comes in
            await asyncio.to_thread(sessions_svc.collect_raw_garbage, db, raw, s.raw_gc_grace_s, True)
            make_private_dir(s.live_path)
            reserve = DiskReserve.beside(s.db, s.data_path)  # given back by the runner when the disk is full
            if reserve is not None:
                await asyncio.to_thread(reserve.ensure)
            queue = SQLiteJobQueue(db, max_attempts=s.job_max_attempts)
            runner = JobRunner(queue, raw.config, workers=s.workers, lease_s=s.job_lease_s,
                               store_results=store_job_results,
                               load_inputs=lambda job: analysis_inputs(db, job.session_id),
                               stage_delay_s=s.test_worker_stage_delay_s, reserve=reserve)
            app.state.settings, app.state.db, app.state.raw = s, db, raw
            app.state.queue, app.state.runner = queue, runner
            hub = LiveHub(db, raw, runner, s.data_path, s.live_path,
                          HubSettings(max_pending_bytes=int(s.live_buffer_mb * 1024 * 1024),
                                      serial_ports=s.live_serial_patterns))
            app.state.live = hub
            await runner.start()
            raw_gc = asyncio.create_task(sessions_svc.raw_garbage_loop(db, raw, s.raw_gc_grace_s,
                                                                        s.raw_gc_interval_s), name="throwlab-raw-gc")
            try:
                await hub.start()
                gc.collect()
                gc.freeze()
                try:
                    yield
                finally:
                    views = getattr(app.state, "live_views", None)  # made on first use (routes/live_view.py)
                    if views is not None:
                        await views.close()
                    await hub.stop()
            finally:
                raw_gc.cancel()
                await asyncio.gather(raw_gc, return_exceptions=True)
                await runner.stop()
                db.close()
        finally:
            lock.release()

    app = FastAPI(title="throwlab", version=throwlab.__version__, lifespan=lifespan, docs_url=None, redoc_url=None,
                  description="Self-hosted analysis of overhead throws from two IMUs: upload sessions, follow "
                              "their analysis jobs, list and filter throws, flag them. Log in with "
                              "`POST /api/v1/auth/login` (cookie + CSRF token) or use a bearer token "
                              "(`POST /api/v1/auth/tokens`).",
                  openapi_tags=[{"name": "live", "description": live.WEBSOCKET_DOC}])
    app.add_middleware(StrictJsonBody, max_bytes=settings.max_upload_bytes)  # inside the size limit
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_upload_bytes)
    app.add_middleware(SecurityHeaders, hsts=settings.cookie_secure)  # outermost: on every answer, 413s too
    api_errors.install(app)  # one error shape (docs/api_errors.md), declared in the OpenAPI document

    for module in (auth, users, teams, athletes, sensors, sessions, jobs, throws, flags, dashboard, metrics):
        app.include_router(module.router, prefix=API_PREFIX)
    app.include_router(live_view.router, prefix=API_PREFIX)  # the live 3-D view (viser, proxied)
    app.include_router(live.router, prefix=API_PREFIX)
    app.include_router(dashboard.assets)  # /viewer/ (viser's client) and /vendor/plotly.min.js

    @app.get(f"{API_PREFIX}/health", tags=["meta"])
    def health() -> dict:
        """No login needed: the server is up (and which version)."""
        return {"status": "ok", "version": throwlab.__version__}

    add_offline_docs(app)  # /docs and /redoc from the fastapi-offline package: no CDN
    front = _frontend_dir(settings)
    if front is not None:
        from fastapi.staticfiles import StaticFiles

        app.mount("/", StaticFiles(directory=front, html=True), name="frontend")
    else:
        @app.get("/", include_in_schema=False)
        def root() -> RedirectResponse:
            return RedirectResponse("/docs")

    return app


def create_app_from_env() -> FastAPI:
    """``uvicorn --factory throwlab.api.main:create_app_from_env``: settings from the environment."""
    return create_app(ServerSettings())
