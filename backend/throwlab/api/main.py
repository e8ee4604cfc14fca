"""The app factory: ``create_app(settings)``; ``create_app_from_env()`` for ``uvicorn --factory``.

Start-up (the lifespan): create the data folder, take its server lock, apply the migrations, create the first
admin if there are no users, open the store, start the job runner (worker processes, dispatcher) — which
first requeues jobs a dead server left running — and the live hub (``app.state.live``: live sessions'
streams, :mod:`throwlab.api.live_hub`). Shut-down reverses it: live streams are written and closed (the sessions
stay live and resume later), running jobs go back to the queue.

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

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse, RedirectResponse

import throwlab
from throwlab.jobs.queue import SQLiteJobQueue
from throwlab.jobs.runner import JobRunner
from throwlab.api.live_hub import HubSettings, LiveHub
from throwlab.services import users as users_svc
from throwlab.services.errors import ServiceError
from throwlab.services.login_throttle import LoginThrottle
from throwlab.services.results import store_job_results
from throwlab.services.sessions import analysis_inputs
from throwlab.settings import ServerSettings
from throwlab.store.db import Database, connect
from throwlab.store.lock import ServerLock
from throwlab.store.migrate import migrate
from throwlab.store.raw import LocalRawStore

from .limits import BodySizeLimit, StrictJsonBody
from .routes import athletes, auth, dashboard, flags, jobs, live, live_view, sensors, sessions, teams, throws, users

API_PREFIX = "/api/v1"
log = logging.getLogger("throwlab.server")


def _frontend_dir(settings: ServerSettings) -> Path | None:
    if settings.frontend_dir is not None:
        return settings.frontend_dir if (settings.frontend_dir / "index.html").is_file() else None
    repo = Path(throwlab.__file__).resolve().parents[2] / "frontend"
    return repo if (repo / "index.html").is_file() else None


def ensure_first_admin(db: Database, settings: ServerSettings) -> str | None:
    """Create the first admin when there are no users; returns a generated password (None if given or not
    needed)."""
    with db.write() as w:
        if users_svc.count_users(w):
            return None
        given = settings.admin_password.get_secret_value() if settings.admin_password else None
        password = given or secrets.token_urlsafe(12)
        users_svc.create_user_unchecked(w, settings.admin_email, "Administrator", "admin", password)
    return None if given else password


def create_app(settings: ServerSettings | None = None) -> FastAPI:
    """The throwlab server as an ASGI app (nothing is opened until the lifespan starts)."""
    settings = settings or ServerSettings()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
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
            queue = SQLiteJobQueue(db, max_attempts=s.job_max_attempts)
            runner = JobRunner(queue, raw.config, workers=s.workers, lease_s=s.job_lease_s,
                               store_results=store_job_results,
                               load_inputs=lambda job: analysis_inputs(db, job.session_id),
                               stage_delay_s=s.test_worker_stage_delay_s)
            app.state.settings, app.state.db, app.state.raw = s, db, raw
            app.state.queue, app.state.runner = queue, runner
            app.state.login_throttle = LoginThrottle(s.login_max_failures, s.login_window_s)
            hub = LiveHub(db, raw, runner, s.data_path, s.live_path,
                          HubSettings(max_pending_bytes=int(s.live_buffer_mb * 1024 * 1024),
                                      serial_ports=s.live_serial_patterns))
            app.state.live = hub
            await runner.start()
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
                await runner.stop()
                db.close()
        finally:
            lock.release()

    app = FastAPI(title="throwlab", version=throwlab.__version__, lifespan=lifespan,
                  description="Self-hosted analysis of overhead throws from two IMUs: upload sessions, follow "
                              "their analysis jobs, list and filter throws, flag them. Log in with "
                              "`POST /api/v1/auth/login` (cookie + CSRF token) or use a bearer token "
                              "(`POST /api/v1/auth/tokens`).",
                  openapi_tags=[{"name": "live", "description": live.WEBSOCKET_DOC}])
    app.add_middleware(StrictJsonBody, max_bytes=settings.max_upload_bytes)  # inside the size limit
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_upload_bytes)

    @app.exception_handler(ServiceError)
    async def service_error(request: Request, exc: ServiceError) -> JSONResponse:
        headers = {"WWW-Authenticate": "Bearer"} if exc.status_code == 401 else getattr(exc, "headers", None)
        return JSONResponse({"detail": exc.detail, **exc.extra}, status_code=exc.status_code, headers=headers)

    for module in (auth, users, teams, athletes, sensors, sessions, jobs, throws, flags, dashboard):
        app.include_router(module.router, prefix=API_PREFIX)
    app.include_router(live_view.router, prefix=API_PREFIX)  # the live 3-D view (viser, proxied)
    app.include_router(live.router, prefix=API_PREFIX)
    app.include_router(dashboard.assets)  # /viewer/ (viser's client) and /vendor/plotly.min.js

    @app.get(f"{API_PREFIX}/health", tags=["meta"])
    def health() -> dict:
        """No login needed: the server is up (and which version)."""
        return {"status": "ok", "version": throwlab.__version__}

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
