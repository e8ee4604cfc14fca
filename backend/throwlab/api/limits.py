"""The upload limit as pure ASGI middleware: a request body larger than the limit gets a clear 413.

A declared ``Content-Length`` over the limit is refused before anything is read; a body that turns out larger
(chunked uploads) is cut off when it crosses the limit, whatever the route was doing with it. The rest of an
oversized body is read and dropped (up to :data:`DRAIN_LIMIT` bytes) so the client sees the answer instead of a
broken connection.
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
