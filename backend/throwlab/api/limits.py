"""Request-body guards as pure ASGI middleware.

:class:`BodySizeLimit`: a request body larger than the limit gets a clear 413. A declared ``Content-Length``
over the limit is refused before anything is read; a body that turns out larger (chunked uploads) is cut off
when it crosses the limit, whatever the route was doing with it. The rest of an oversized body is read and
dropped (up to :data:`DRAIN_LIMIT` bytes) so the client sees the answer instead of a broken connection.

:class:`StrictJsonBody`: a JSON body with ``NaN`` / ``Infinity`` (not JSON) gets 422, so none is ever stored.
"""

from __future__ import annotations

import json

DRAIN_LIMIT = 512 * 1024 * 1024


class BodySizeLimit:
    def __init__(self, app, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    def _message(self) -> bytes:
        mb = self.max_bytes / 1024 / 1024
        return json.dumps({"detail": f"the upload is larger than this server's limit of {mb:g} MB "
                                     f"(THROWLAB_MAX_UPLOAD_MB)", "limit_bytes": self.max_bytes}).encode()

    async def _send_413(self, send) -> None:
        body = self._message()
        await send({"type": "http.response.start", "status": 413,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                                (b"connection", b"close")]})
        await send({"type": "http.response.body", "body": body})

    async def _drain(self, receive, already: int) -> None:
        total = already
        while total < DRAIN_LIMIT:
            msg = await receive()
            if msg["type"] != "http.request":
                return
            total += len(msg.get("body", b""))
            if not msg.get("more_body", False):
                return

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        for name, value in scope.get("headers", []):
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = 0
                if declared > self.max_bytes:
                    if declared <= DRAIN_LIMIT:
                        await self._drain(receive, 0)
                    await self._send_413(send)
                    return
        state = {"received": 0, "too_large": False, "answered": False}

        async def limited_receive():
            if state["too_large"]:
                return {"type": "http.disconnect"}
            msg = await receive()
            if msg["type"] == "http.request":
                state["received"] += len(msg.get("body", b""))
                if state["received"] > self.max_bytes:
                    state["too_large"] = True
                    if msg.get("more_body", False):
                        await self._drain(receive, state["received"])
                    return {"type": "http.disconnect"}
            return msg

        async def guarded_send(message):
            if state["too_large"]:
                if not state["answered"]:
                    state["answered"] = True
                    await self._send_413(send)
                return
            await send(message)

        try:
            await self.app(scope, limited_receive, guarded_send)
        except Exception:
            if not state["too_large"]:
                raise
        if state["too_large"] and not state["answered"]:
            state["answered"] = True
            await self._send_413(send)


class _NonFinite(ValueError):
    pass


def _refuse_constant(name: str):
    raise _NonFinite(name)


def non_finite_token(body: bytes) -> str | None:
    """``"NaN"``, ``"Infinity"`` or ``"-Infinity"`` when the JSON text ``body`` holds that bare token (not JSON,
    RFC 8259, but Python's parser takes it), else None (also for text that is not JSON at all)."""
    if b"NaN" not in body and b"Infinity" not in body:
        return None
    try:
        json.loads(body, parse_constant=_refuse_constant)
    except _NonFinite as exc:
        return str(exc)
    except (ValueError, RecursionError):
        return None
    return None


class StrictJsonBody:
    """Pure ASGI middleware: a JSON request body holding ``NaN`` or ``±Infinity`` gets 422 before any route
    sees it. Python's parser (FastAPI's) accepts those tokens, and a NaN kept in the database (a team's flag
    rule, a setup's placement, a calibration's fit) would make every later answer that shows it invalid JSON
    (or a 500). Only ``application/json`` / ``*+json`` bodies up to ``max_bytes`` are looked at (the
    uploads are multipart); they are read, checked and handed on unchanged."""

    def __init__(self, app, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http" or not _is_json(scope):
            await self.app(scope, receive, send)
            return
        messages, body = [], bytearray()
        while True:
            msg = await receive()
            messages.append(msg)
            if msg["type"] != "http.request" or not msg.get("more_body", False):
                break
            body += msg.get("body", b"")
            if len(body) > self.max_bytes:  # not for us: the size limit answers it
                break
        if messages[-1]["type"] == "http.request" and not messages[-1].get("more_body", False):
            body += messages[-1].get("body", b"")
            token = non_finite_token(bytes(body))
            if token is not None:
                msg = f"{token} is not a JSON number (JSON has no NaN or infinity): send a finite number or null"
                answer = json.dumps({"detail": msg, "errors": [  # the API's one error shape (api/errors.py)
                    {"type": "json_invalid", "loc": ["body"], "msg": msg}]}).encode()
                await send({"type": "http.response.start", "status": 422,
                            "headers": [(b"content-type", b"application/json"),
                                        (b"content-length", str(len(answer)).encode())]})
                await send({"type": "http.response.body", "body": answer})
                return
        pending = list(messages)

        async def replay():
            if pending:
                return pending.pop(0)
            return await receive()

        await self.app(scope, replay, send)


def _is_json(scope) -> bool:
    if scope.get("method") in ("GET", "HEAD", "OPTIONS"):
        return False
    for name, value in scope.get("headers", []):
        if name == b"content-type":
            kind = value.split(b";", 1)[0].strip().lower()
            return kind == b"application/json" or kind.endswith(b"+json")
    return False
