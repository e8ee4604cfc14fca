"""A viser websocket client for tests: connects like viser's web client (subprotocol ``viser-v<version>``),
decodes its wire format and keeps the scene it describes.

Wire format (viser/client/src/WebsocketClientWorker.ts): each binary frame is [8-byte msgpack size, 8-byte
compressed size, zstd(msgpack {"messages": [...], "timestampSec": …}), padding, binary buffers]; array props
are placeholders pointing into the buffers (not decoded here).
"""

from __future__ import annotations

import threading
import time
from typing import Callable

import msgspec
import numpy as np
import viser
import zstandard

SUBPROTOCOL = f"viser-v{viser.__version__}"


def decode_frame(buf: bytes) -> list[dict]:
    """The messages of one websocket frame from a viser server."""
    n = int.from_bytes(buf[:8], "little")
    c = int.from_bytes(buf[8:16], "little")
    data = msgspec.msgpack.decode(zstandard.ZstdDecompressor().decompress(buf[16:16 + c], max_output_size=n))
    return list(data["messages"])


class ViserWatcher:
    """Connects to ``url`` in a background thread and applies every message to ``nodes`` (name → {"type",
    "position", "wxyz", "props"}), ``markdown`` (GUI uuid → text) and ``history`` (name → [(monotonic s,
    position)] of every SetPositionMessage). ``close_code`` once the server closed the connection."""

    def __init__(self, url: str, **connect_kw) -> None:
        from websockets.sync.client import connect

        self.ws = connect(url, subprotocols=[SUBPROTOCOL], max_size=None, open_timeout=20, **connect_kw)
        self.lock = threading.Lock()
        self.nodes: dict[str, dict] = {}
        self.markdown: dict[str, str] = {}
        self.history: dict[str, list[tuple[float, np.ndarray]]] = {}
        self.removed: list[str] = []
        self.frames = 0
        self.close_code: int | None = None
        self.close_reason = ""
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        from websockets.exceptions import ConnectionClosed

        try:
            for buf in self.ws:
                if isinstance(buf, str):
                    continue
                with self.lock:
                    self.frames += 1
                    for m in decode_frame(buf):
                        self._apply(m)
        except ConnectionClosed:
            pass
        finally:
            self.close_code = self.ws.close_code if self.ws.close_code is not None else 1006
            self.close_reason = self.ws.close_reason or ""

    def _apply(self, m: dict) -> None:
        kind, name = m.get("type"), m.get("name")
        if kind == "RemoveSceneNodeMessage":
            self.removed.append(name)
            for k in [k for k in self.nodes if k == name or k.startswith(name + "/")]:
                del self.nodes[k]
        elif kind == "SetPositionMessage" and name is not None:
            pos = np.asarray(m["position"], dtype=float)
            self.nodes.setdefault(name, {})["position"] = pos
            self.history.setdefault(name, []).append((time.monotonic(), pos))
        elif kind == "SetOrientationMessage" and name:
            self.nodes.setdefault(name, {})["wxyz"] = np.asarray(m["wxyz"], dtype=float)
        elif kind == "GuiMarkdownMessage":
            self.markdown[m["uuid"]] = m["props"].get("_markdown", "")
        elif kind == "GuiUpdateMessage" and "_markdown" in m.get("updates", {}):
            self.markdown[m["uuid"]] = m["updates"]["_markdown"]
        elif "props" in m and name is not None:
            node = self.nodes.setdefault(name, {})
            node["type"], node["props"] = kind, m["props"]
            node.setdefault("position", np.zeros(3))
            node.setdefault("wxyz", np.array([1.0, 0.0, 0.0, 0.0]))
        elif kind == "SceneNodeUpdateMessage" and name in self.nodes:
            self.nodes[name].setdefault("props", {}).update(m.get("updates", {}))

    def wait_for(self, what: Callable[["ViserWatcher"], object], timeout: float, label: str):
        deadline = time.monotonic() + timeout
        while True:
            with self.lock:
                value = what(self)
            if value:
                return value
            if time.monotonic() > deadline:
                with self.lock:
                    names = sorted(self.nodes)
                raise AssertionError(f"timed out after {timeout:.0f} s waiting for {label}; nodes: {names[:60]}")
            time.sleep(0.02)

    def labels(self) -> list[str]:
        with self.lock:
            return [n["props"].get("text", "") for n in self.nodes.values() if n.get("type") == "LabelMessage"]

    def close(self) -> None:
        self.ws.close()
        self._thread.join(timeout=5)
