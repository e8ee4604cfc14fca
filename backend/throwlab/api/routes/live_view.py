"""The live 3-D view of a live session, for the dashboard (logic in :mod:`throwlab.viewer.live_view`).

``GET /live/{id}/view`` tells the dashboard where the view is: ``/viewer/`` (viser's bundled client) with its
``websocket`` search parameter pointing at ``WS /live/{id}/viser`` — a proxy to the session's viser server on
127.0.0.1, started when the first viewer connects. Both need a login and a session in the user's scope (any
role that sees the session); the websocket takes the browser's session cookie (its ``Origin`` must be this
server) or ``Authorization: Bearer``, and refuses with close code 4401 (not logged in), 4403 (a foreign
Origin), 4404 (no such live session for this user) or 4410 (ended).
"""

from __future__ import annotations

from urllib.parse import quote

from fastapi import APIRouter, Request, WebSocket
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, Field

from throwlab.services.errors import ServiceError
from throwlab.services.scope import Scope
from throwlab.viewer import live_view as lv

from ..deps import DbDep, ScopeDep, websocket_user
from ..schemas import SafeInt

router = APIRouter(prefix="/live", tags=["live"])


class LiveViewLink(BaseModel):
    viewer_url: str = Field(description="open in an iframe: viser's client connected to this session's view")
    websocket_path: str = Field(description="the view's websocket (the viewer URL's `websocket` parameter)")


def views(app) -> lv.LiveViewManager:
    """The app's :class:`LiveViewManager` (``app.state.live_views``), made on first use."""
    manager = getattr(app.state, "live_views", None)
    if manager is None:
        manager = lv.LiveViewManager(app.state.live, lv.DbThrows(app.state.db))
        app.state.live_views = manager
    return manager


def _ws_path(session_id: int) -> str:
    return f"/api/v1/live/{session_id}/viser"


@router.get("/{session_id}/view")
def live_view_link(session_id: SafeInt, request: Request, scope: ScopeDep, db: DbDep) -> LiveViewLink:
    """Where the live 3-D view of a live session is (404 outside your scope or not live, 410 once ended)."""
    lv.check_viewable(db, scope, session_id)
    ws_scheme = "wss" if request.url.scheme == "https" else "ws"
    ws_url = f"{ws_scheme}://{request.url.netloc}{_ws_path(session_id)}"
    return LiveViewLink(viewer_url=f"/viewer/?websocket={quote(ws_url, safe=':/')}",
                        websocket_path=_ws_path(session_id))


@router.websocket("/{session_id}/viser")
async def live_view_socket(websocket: WebSocket, session_id: SafeInt) -> None:
    """The live 3-D view's websocket: frames relayed to and from the session's viser server."""
    app = websocket.app
    manager = views(app)
    try:
        user = await run_in_threadpool(websocket_user, websocket)
        row = await run_in_threadpool(lv.check_viewable, app.state.db, Scope(user), session_id)
        view = await manager.acquire(session_id, app.state.live.describe(row))
    except ServiceError as e:
        await lv.reject(websocket, e)
        return
    try:
        await lv.proxy_viser(websocket, view)
    finally:
        manager.release(view)
