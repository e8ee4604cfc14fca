"""One error shape for the whole API (docs/api_errors.md), and the OpenAPI document saying so.

Every error answer — a service's refusal (:class:`~throwlab.services.errors.ServiceError`), a request that
does not fit the schema (FastAPI's ``RequestValidationError``), an unknown path or method, a body too large —
is a JSON object :class:`~throwlab.api.schemas.ErrorBody`::

    {"detail": "what went wrong, for people",
     "errors": [{"loc": ["body", "new_password"], "msg": "...", "type": "string_too_long"}],   # 422 only
     ...}                                                                                     # extra keys

``detail`` is always a string; ``errors`` lists each field's problem when the request did not fit the schema
(FastAPI's default put that list in ``detail``, which the OpenAPI document declared while the services' 422s
sent a string: clients could rely on neither). Inputs are never echoed back (a password field's value would
be). Extra keys carry what the service knows (``retry_after_s``, ``file``, ``line``, ``field``, ``session_id``,
``limit_bytes``).

:func:`install` registers the handlers and rewrites the OpenAPI document: every operation's 4xx answers
(a ``4XX`` entry included, so 401/403/404/409/413/… are declared everywhere) use ``ErrorBody``, and FastAPI's
``HTTPValidationError`` is gone.
"""

from __future__ import annotations

import errno
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from throwlab.services.errors import ServiceError

from .schemas import ErrorBody

_REF = "#/components/schemas/ErrorBody"
_SHOWN = 5  # field problems spelled out in ``detail``


def _where(loc: list[str | int]) -> str:
    src, rest = (str(loc[0]), loc[1:]) if loc else ("body", [])
    name = ".".join(str(p) for p in rest) or src
    return name if src == "body" else f"{name} ({src})"


def validation_body(errors: list[dict[str, Any]]) -> dict:
    """The error body of a request that does not fit the schema: ``detail`` spells out the first few."""
    items = [{"loc": [p if isinstance(p, int) else str(p) for p in e.get("loc", ())], "msg": str(e.get("msg", "")),
              "type": str(e.get("type", "value_error"))} for e in errors]
    words = "; ".join(f"{_where(e['loc'])}: {e['msg']}" for e in items[:_SHOWN])
    if len(items) > _SHOWN:
        words += f"; and {len(items) - _SHOWN} more (see errors)"
    return {"detail": f"the request does not fit the API: {words}" if words else "the request does not fit the API",
            "errors": items}


def install(app: FastAPI) -> None:
    """Register the error handlers and the OpenAPI rewrite on ``app``."""

    @app.exception_handler(ServiceError)
    async def service_error(request: Request, exc: ServiceError) -> JSONResponse:
        headers = {"WWW-Authenticate": "Bearer"} if exc.status_code == 401 else getattr(exc, "headers", None)
        return JSONResponse({"detail": exc.detail, **exc.extra}, status_code=exc.status_code, headers=headers)

    @app.exception_handler(RequestValidationError)
    async def request_invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        return JSONResponse(validation_body(list(exc.errors())), status_code=422)

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        cause = exc.__cause__
        if isinstance(cause, OSError) and cause.errno == errno.ENOSPC:
            # FastAPI's "error parsing the body": the request itself (an upload spooled to a temporary file)
            # met a full disk; nothing of it was stored
            return JSONResponse({"detail": "the server's disk is full, so the request could not be received; "
                                           "nothing of it was stored. Free some disk space on the server (or ask "
                                           "its administrator to) and send it again"}, status_code=507)
        detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
        return JSONResponse({"detail": detail}, status_code=exc.status_code, headers=getattr(exc, "headers", None))

    generate = app.openapi

    def openapi() -> dict:
        if getattr(app.state, "openapi_errors_done", False):
            return app.openapi_schema
        schema = generate()
        rewrite_openapi(schema)
        app.openapi_schema = schema
        app.state.openapi_errors_done = True
        return schema

    app.openapi = openapi  # type: ignore[method-assign]


def rewrite_openapi(schema: dict) -> None:
    """Declare :class:`ErrorBody` for every error answer of every operation (in place)."""
    components = schema.setdefault("components", {}).setdefault("schemas", {})
    body = ErrorBody.model_json_schema(ref_template="#/components/schemas/{model}")
    for name, sub in body.pop("$defs", {}).items():
        components[name] = sub
    components["ErrorBody"] = body
    for name in ("HTTPValidationError", "ValidationError"):
        components.pop(name, None)
    error_content = {"application/json": {"schema": {"$ref": _REF}}}
    for ops in schema.get("paths", {}).values():
        for method, op in ops.items():
            if not isinstance(op, dict) or "responses" not in op:
                continue
            responses = op["responses"]
            for code, answer in responses.items():
                if code[:1] in ("4", "5"):
                    answer["content"] = dict(error_content)
                    if code == "422" and answer.get("description") == "Validation Error":
                        answer["description"] = "the request does not fit the schema (`errors` says where), or a " \
                                                "service refused its values (`detail` says why)"
            if op.get("parameters") or op.get("requestBody"):
                responses.setdefault("422", {"description": "the request does not fit the schema (`errors` says "
                                                            "where), or a service refused its values",
                                             "content": dict(error_content)})
            responses.setdefault("4XX", {"description": "an error: not logged in (401), not allowed (403), not "
                                                        "found or outside your scope (404), a conflict (409), too "
                                                        "large (413), … (docs/api_errors.md)",
                                         "content": dict(error_content)})
