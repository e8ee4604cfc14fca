"""Live sessions (docs/live_api.md): create, list, end; server-sent events; a server-side serial port; the
websocket stream. Thin: access rules in :mod:`throwlab.services.live`, streaming in :mod:`throwlab.api.live_hub`."""

from __future__ import annotations

import asyncio
import json
import logging
from typing import Any

from fastapi import APIRouter, Request, WebSocket, status
from fastapi.responses import StreamingResponse
from starlette.websockets import WebSocketDisconnect, WebSocketState

from throwlab.api.live_hub import StreamClosed
from throwlab.services import live as svc
from throwlab.services.errors import Invalid, ServiceError
from throwlab.services.scope import Scope, User

from ..deps import DbDep, ScopeDep, SettingsDep, websocket_user
from ..schemas import (
    JobPublic,
    LiveCreate,
    LiveEnded,
    LiveList,
    LiveSession,
    SafeInt,
    SerialPort,
    SerialStart,
    SessionPublic,
)

log = logging.getLogger("throwlab.live")

WEBSOCKET_DOC = """\
Live sessions: samples streamed while they are recorded (docs/live_api.md, line protocol docs/live_protocol.md).
Create one with `POST /api/v1/live`, stream into it, end it with `POST /api/v1/live/{id}/end`.

**The websocket `/api/v1/live/{id}`** (not listed below: OpenAPI has no websockets)

- *Auth*: `Authorization: Bearer <token>`, or the browser's session cookie with an `Origin` header naming this
  server. The user needs upload rights for the session's athlete. Refusals: the server accepts, sends
  `{"type": "error", "status": 401|403|404|409|410, "detail": "…"}` and closes with 4401 (not logged in),
  4403 (no upload rights, or a foreign Origin), 4404 (no such live session for this user), 4409 (another
  source is attached), 4410 (the session has ended).
- *Client → server*: **binary** frames carry protocol bytes, chunked any way (a line may span frames).
  **Text** frames are JSON control messages: `{"type": "device", "state": "connected" | "disconnected",
  "detail": "…"}` (a forwarding client's device came back / went away: on "disconnected" the server appends
  the line `\\n# throwlab: device disconnected\\n` to the stream, which counts in its bytes) and
  `{"type": "end"}` (end the session, as `POST /live/{id}/end`).
- *Server → client* (text, JSON): `{"type": "hello", "session_id": 7, "received_bytes": 0}` first — the stored
  stream's size: a client resuming after a break sends from this offset —; `{"type": "stats", …Stats}` at
  most every 0.5 s while data flows (`received_bytes` = bytes durably stored: the acknowledgement);
  `{"type": "throw", "throw": ThrowPublic}` when a throw is stored; `{"type": "ended", "job_id": 12}` (then
  the server closes with 1000); `{"type": "error", "detail": "…"}` for a bad control message (the stream
  goes on). At server shutdown the server closes with 1012; the session stays live and can be resumed.
"""

router = APIRouter(prefix="/live", tags=["live"])

#: Websocket close codes by the refusal's HTTP status.
CLOSE_CODES = {401: 4401, 403: 4403, 404: 4404, 409: 4409, 410: 4410, 422: 4422, 503: 4503}
STATS_EVERY_S = 0.5
SSE_KEEPALIVE_S = 15.0
HELLO_TIMEOUT_S = 120.0


def _hub(request: Request | WebSocket) -> Any:
    return request.app.state.live


def _describe(request: Request, row: Any) -> LiveSession:
    return LiveSession.model_validate(_hub(request).describe(row))


# ------------------------------------------------------------------------------------------------ routes


@router.post("", response_model=LiveSession, status_code=status.HTTP_201_CREATED)
def create_live(body: LiveCreate, request: Request, scope: ScopeDep, db: DbDep,
                settings: SettingsDep) -> LiveSession:
    """Create a live session (status `live`) and its empty raw stream file; then attach a source (the
    websocket, or a serial port of the server). Needs upload rights for the athlete; a player may leave
    `athlete_id` out (themselves)."""
    with db.write() as w:
        row = svc.create_live(w, scope, settings.data_path, settings.live_path, athlete_id=body.athlete_id,
                              setup_id=body.setup_id, recorded_at=body.recorded_at, notes=body.notes,
                              ball_mass_kg=body.ball_mass_kg)
    return _describe(request, row)


@router.get("", response_model=LiveList)
def list_live(request: Request, scope: ScopeDep, db: DbDep) -> LiveList:
    """The live sessions you can see whose stream is still open, newest first."""
    with db.read() as r:
        rows = svc.list_live(r, scope)
    return LiveList(items=[_describe(request, row) for row in rows])


@router.get("/ports", response_model=list[SerialPort])
def serial_ports(scope: ScopeDep) -> list[SerialPort]:
    """Serial ports of the server's machine (admins, coaches, staff)."""
    from serial.tools import list_ports

    svc.require_serial_role(scope)
    return [SerialPort(device=p.device, description=p.description or "", hwid=p.hwid or "")
            for p in sorted(list_ports.comports(), key=lambda p: p.device)]


@router.get("/{session_id}", response_model=LiveSession)
def get_live(session_id: SafeInt, request: Request, scope: ScopeDep, db: DbDep) -> LiveSession:
    """A live session: state, source, device, the online analysis, throws stored, stream stats. 404 when not
    yours to see or not recorded live."""
    with db.read() as r:
        row = svc.get_live(r, scope, session_id)
    return _describe(request, row)


@router.post("/{session_id}/end", response_model=LiveEnded, status_code=status.HTTP_202_ACCEPTED)
async def end_live(session_id: SafeInt, request: Request, scope: ScopeDep, db: DbDep) -> LiveEnded:
    """Stop the source, keep the raw stream as the session's file `live_stream.txt` and queue the same
    analysis an upload gets; its results replace the live throws (poll the job). 410 once ended."""
    await asyncio.to_thread(_read, db, svc.require_end, scope, session_id)
    job_id = await _hub(request).end(session_id, scope.user.id)
    return await asyncio.to_thread(_ended, db, scope, session_id, job_id)


@router.post("/{session_id}/serial", response_model=LiveSession)
async def start_serial(session_id: SafeInt, body: SerialStart, request: Request, scope: ScopeDep,
                       db: DbDep, settings: SettingsDep) -> LiveSession:
    """Stream from a serial port of the server's machine (admins, coaches, staff); it reconnects by itself
    after an unplug, and a restarted server opens it again until it is stopped. 409 if a source is attached.
    The port must match THROWLAB_LIVE_SERIAL_PORTS."""
    await asyncio.to_thread(_read, db, svc.require_serial, scope, session_id)
    svc.check_serial_port(body.port, settings.live_serial_patterns)
    await _hub(request).start_serial(session_id, body.port, body.baudrate)
    row = await asyncio.to_thread(_read, db, svc.get_live, scope, session_id)
    return _describe(request, row)


@router.delete("/{session_id}/serial", response_model=LiveSession)
async def stop_serial(session_id: SafeInt, request: Request, scope: ScopeDep, db: DbDep) -> LiveSession:
    """Stop the server-side serial source (the session stays live: idle; a restarted server leaves it
    stopped)."""
    await asyncio.to_thread(_read, db, svc.require_serial, scope, session_id)
    if not await _hub(request).stop_serial(session_id):
        raise Invalid(f"live session {session_id} has no serial source running")
    row = await asyncio.to_thread(_read, db, svc.get_live, scope, session_id)
    return _describe(request, row)


@router.get("/{session_id}/events", response_class=StreamingResponse,
            responses={200: {"content": {"text/event-stream": {}}}})
async def live_events(session_id: SafeInt, request: Request, scope: ScopeDep, db: DbDep) -> StreamingResponse:
    """Server-sent events: `status` (a LiveSession, on change, at most 2 per second; one at once), `throw`
    (ThrowPublic), `pose` (`{"t_s", "shoulder", "elbow", "wrist"}` m, global frame, at most 30 per second
    while the arm moves), `ended` (`{"job_id"}`, then the stream ends). A comment every 15 s keeps proxies
    from closing it."""
    hub = _hub(request)
    sub = hub.subscribe(session_id)
    try:
        row = await asyncio.to_thread(_read, db, svc.get_live, scope, session_id)
        first = hub.describe(row)
    except BaseException:
        sub.close()
        raise

    async def stream():
        try:
            yield _sse("status", first)
            if first["state"] == "ended":
                yield _sse("ended", {"job_id": first["session"]["job_id"]})
                return
            while True:
                try:
                    ev = await sub.next(SSE_KEEPALIVE_S)
                except StopAsyncIteration:
                    return
                if ev is None:
                    yield ": keep-alive\n\n"
                    continue
                kind = ev["type"]
                if kind == "error":  # storing failed: the next status says so (last_error)
                    continue
                data = {k: v for k, v in ev.items() if k not in ("type", "result")}
                yield _sse(kind, data)
                if kind == "ended":
                    return
        finally:
            sub.close()

    return StreamingResponse(stream(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})


def _sse(event: str, data: dict) -> str:
    return f"event: {event}\ndata: {json.dumps(data, separators=(',', ':'))}\n\n"


def _read(db: Any, fn, scope: Scope, session_id: int) -> Any:
    with db.read() as r:
        return fn(r, scope, session_id)


def _ended(db: Any, scope: Scope, session_id: int, job_id: int) -> LiveEnded:
    with db.read() as r:
        row = svc.get_live(r, scope, session_id)
        job = svc.job_row(r, job_id)
    return LiveEnded(session=SessionPublic.of(row), job=JobPublic.of(job))


# --------------------------------------------------------------------------------------------- websocket


async def _refuse(ws: WebSocket, exc: ServiceError) -> None:
    code = CLOSE_CODES.get(exc.status_code, 4400)
    try:
        await ws.send_json({"type": "error", "status": exc.status_code, "detail": exc.detail, **exc.extra})
        await ws.close(code)
    except (WebSocketDisconnect, RuntimeError):
        pass


@router.websocket("/{session_id}")
async def live_websocket(ws: WebSocket, session_id: SafeInt) -> None:
    await ws.accept()
    hub = ws.app.state.live
    db = ws.app.state.db
    try:
        user = await asyncio.to_thread(websocket_user, ws)
        scope = Scope(user)
        await asyncio.to_thread(_read, db, svc.require_stream, scope, session_id)
    except ServiceError as exc:
        await _refuse(ws, exc)
        return
    sub = hub.subscribe(session_id)
    run = None
    try:
        try:
            run = await hub.attach(session_id)
            received = await asyncio.wait_for(hub.stored_bytes(run), HELLO_TIMEOUT_S)
        except ServiceError as exc:
            await _refuse(ws, exc)
            return
        await ws.send_json({"type": "hello", "session_id": session_id, "received_bytes": received})
        reader = asyncio.create_task(_read_frames(ws, hub, run, user))
        writer = asyncio.create_task(_write_events(ws, hub, run, sub))
        done, _ = await asyncio.wait({reader, writer}, return_when=asyncio.FIRST_COMPLETED)
        if reader in done and reader.exception() is None and reader.result() == "ending":
            await asyncio.wait({writer}, timeout=30.0)  # the ended message is on its way
        for t in (reader, writer):
            t.cancel()
        for t in (reader, writer):
            try:
                await t
            except (asyncio.CancelledError, WebSocketDisconnect):
                pass
            except Exception:
                log.exception("live session %s: websocket task failed", session_id)
        if ws.client_state == WebSocketState.CONNECTED and ws.application_state == WebSocketState.CONNECTED:
            code = writer.result() if writer.done() and not writer.cancelled() and writer.exception() is None \
                else 1011 if run.storage_error else 1000
            try:
                await ws.close(code)
            except (WebSocketDisconnect, RuntimeError):
                pass
    finally:
        sub.close()
        if run is not None:
            hub.detach(run)


async def _read_frames(ws: WebSocket, hub: Any, run: Any, user: User) -> str:
    """Client frames into the run until the client goes; returns why it stopped ("disconnect", "ending")."""
    while True:
        msg = await ws.receive()
        if msg["type"] == "websocket.disconnect":
            return "disconnect"
        data = msg.get("bytes")
        try:
            if data is not None:
                await run.put_async(data)
                continue
            reply = await _control(hub, run, user, msg.get("text") or "")
        except StreamClosed as exc:
            if run.ending:
                return "ending"
            try:  # storing failed (e.g. the disk is full): nothing more is acknowledged
                await ws.send_json({"type": "error", "status": exc.status_code, "detail": exc.detail})
                await ws.close(1011)
            except (WebSocketDisconnect, RuntimeError):
                pass
            return "refused"
        if reply == "ending":
            return "ending"
        if reply is not None:
            await ws.send_json({"type": "error", "detail": reply})


async def _control(hub: Any, run: Any, user: User, text: str) -> str | None:
    """Act on a text frame; an error message for the client (None when fine, "ending" after an end)."""
    try:
        msg = json.loads(text)
    except ValueError:
        return ("text frames are JSON control messages ({\"type\": \"device\", …} or {\"type\": \"end\"}); "
                "send the protocol lines as binary frames")
    kind = msg.get("type") if isinstance(msg, dict) else None
    if kind == "device":
        try:
            await asyncio.to_thread(run.device_message, msg.get("state"), str(msg.get("detail") or "") or None)
        except Invalid as exc:
            return exc.detail
        return None
    if kind == "end":
        try:
            await hub.end(run.session_id, user.id)
        except StreamClosed:
            raise
        except ServiceError as exc:
            return exc.detail
        return "ending"
    return f"unknown control message type {json.dumps(kind)}; expected \"device\" or \"end\""


async def _write_events(ws: WebSocket, hub: Any, run: Any, sub: Any) -> int:
    """Stats, throws and the end to the client; returns the close code: 1000 after ``ended``, 1012 when the
    server shuts down, 1011 when storing the stream failed."""
    sent_bytes, sent_stats, sent_at = -1, None, 0.0
    loop = asyncio.get_running_loop()

    async def send_stats(force: bool = False) -> None:
        nonlocal sent_bytes, sent_stats, sent_at
        if run.received_bytes == sent_bytes and run.stats is sent_stats and not force:
            return
        if not force and loop.time() - sent_at < STATS_EVERY_S:
            return
        sent_bytes, sent_stats, sent_at = run.received_bytes, run.stats, loop.time()
        await ws.send_json({"type": "stats", **_stats(run)})

    while True:
        try:
            ev = await sub.next(STATS_EVERY_S)
        except StopAsyncIteration:
            return 1012
        if ev is not None and ev["type"] == "error":
            await send_stats(force=True)
            await ws.send_json(ev)
            return 1011
        if ev is not None and ev["type"] == "throw":
            await ws.send_json({"type": "throw", "throw": {k: v for k, v in ev.items() if k not in ("type", "result")}})
        elif ev is not None and ev["type"] == "ended":
            await send_stats(force=True)
            await ws.send_json({"type": "ended", "job_id": ev["job_id"]})
            return 1000
        await send_stats()


def _stats(run: Any) -> dict:
    from throwlab.api.live_hub import stats_dict

    return stats_dict(run.stats, run.received_bytes, run.t_last_s)
