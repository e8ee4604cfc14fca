"""Logging set-up for every ``throwlab`` command and the server: the level from ``--log-level`` or
``THROWLAB_LOG_LEVEL`` (default warning), the format from ``THROWLAB_LOG_FORMAT``: ``text`` (default: time,
level, logger, message) or ``json`` (one object per line — ``time``, ``level``, ``logger``, ``message``, and
``exception`` when there is one — for log collectors). Messages never carry secrets: passwords and tokens are
not logged anywhere in throwlab."""

from __future__ import annotations

import json
import logging
import os
import time

LEVELS = ("debug", "info", "warning", "error", "critical")


class JsonFormatter(logging.Formatter):
    """One JSON object per record (UTC ISO time, millisecond precision)."""

    def format(self, record: logging.LogRecord) -> str:
        out = {"time": time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(record.created)) + f".{int(record.msecs):03d}Z",
               "level": record.levelname.lower(), "logger": record.name, "message": record.getMessage()}
        if record.exc_info:
            out["exception"] = self.formatException(record.exc_info)
        return json.dumps(out, ensure_ascii=False)


def configure_logging(level: str | None = None, fmt: str | None = None) -> int:
    """Configure the root logger once (a second call replaces the handler); returns the numeric level.
    ValueError names a level or format that does not exist."""
    name = (level or os.environ.get("THROWLAB_LOG_LEVEL") or "warning").strip().lower()
    if name not in LEVELS:
        raise ValueError(f"log level {name!r}: choose one of {', '.join(LEVELS)}")
    kind = (fmt or os.environ.get("THROWLAB_LOG_FORMAT") or "text").strip().lower()
    if kind not in ("text", "json"):
        raise ValueError(f"THROWLAB_LOG_FORMAT {kind!r}: choose text or json")
    handler = logging.StreamHandler()
    handler.setFormatter(JsonFormatter() if kind == "json" else
                         logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger()
    for h in list(root.handlers):
        if getattr(h, "_throwlab", False):
            root.removeHandler(h)
    handler._throwlab = True
    root.addHandler(handler)
    numeric = getattr(logging, name.upper())
    root.setLevel(numeric)
    return numeric
