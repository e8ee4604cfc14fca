"""The dashboard's read models (one request per page) and the 3-D replay of a throw.

The replay is a viser recording (``.viser``) built from the stored result on first request and kept in a small
in-memory cache under the result's digest, so a re-analysis (a new result) makes a new scene; the scene is
derived data (~0.4 s to rebuild), not something to store beside the raw files. The
viser web client that plays it is the one bundled in the ``viser`` wheel, served at ``/viewer/``; plotly's
JavaScript is served from the ``plotly`` wheel at ``/vendor/plotly.min.js``.
"""

from __future__ import annotations

import hashlib
import json
import threading
from collections import OrderedDict
from pathlib import Path

from fastapi import APIRouter, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse

from throwlab.services import dashboard as svc
from throwlab.services import flags as flags_svc

from ..deps import DbDep, ScopeDep
from ..schemas import FlagPublic, SafeInt, ThrowPublic

router = APIRouter(prefix="/dashboard", tags=["dashboard"])
assets = APIRouter(include_in_schema=False)


@router.get("/roster")
def roster(scope: ScopeDep, db: DbDep) -> list[dict]:
    """Athletes you can see: last session, throws in the last 7 days, latest and highest peak elbow varus
    torque (N·m), open flags."""
    with db.read() as r:
        return svc.roster(r, scope)


@router.get("/sessions/{session_id}/throws")
def session_throws(session_id: SafeInt, scope: ScopeDep, db: DbDep) -> list[dict]:
    """A session's throws in order: metrics, quality, open flag, and each rotation's timing lobe."""
    with db.read() as r:
        return svc.session_throws(r, scope, session_id)


@router.get("/flags")
def flag_queue(scope: ScopeDep, db: DbDep) -> list[dict]:
    """Open flags across your teams, newest first, with athlete, peak elbow varus torque and who."""
    with db.read() as r:
        return svc.flag_queue(r, scope)


@router.get("/throws/{throw_id}", response_class=Response, responses={
    200: {"description": "the throw page's data", "content": {"application/json": {"schema": {"type": "object"}}}}})
def throw_page(throw_id: SafeInt, scope: ScopeDep, db: DbDep) -> Response:
    """The throw page's data: metrics, flags, the full result (output contract) and the 3-D viewer's URL."""
    from throwlab.viewer.scene import plan_throw_scene, viewer_query

    with db.read() as r:
        row, result, athlete_name = svc.throw_detail(r, scope, throw_id)
        flags, _ = flags_svc.list_flags(r, scope, 500, 0, throw_id=throw_id)
    plan = plan_throw_scene(json.loads(result))
    url = f"/viewer/?{viewer_query(plan, f'/api/v1/dashboard/throws/{throw_id}/scene.viser')}"
    head = ThrowPublic.of(row).model_dump_json()
    extra = json.dumps({"viewer_url": url, "athlete_name": athlete_name,
                        "flags": [FlagPublic.of(f).model_dump(mode="json") for f in flags]})
    body = b'{"throw":' + head.encode() + b',"result":' + result + b"," + extra[1:].encode()
    return Response(body, media_type="application/json")


_SCENES: OrderedDict[str, bytes] = OrderedDict()
_SCENES_MAX = 64
_SCENES_LOCK = threading.Lock()


def _scene(result: bytes) -> bytes:
    from throwlab.viewer.scene import record_throw_scene

    key = hashlib.sha256(result).hexdigest()
    with _SCENES_LOCK:
        if key in _SCENES:
            _SCENES.move_to_end(key)
            return _SCENES[key]
    data = record_throw_scene(json.loads(result))
    with _SCENES_LOCK:
        _SCENES[key] = data
        while len(_SCENES) > _SCENES_MAX:
            _SCENES.popitem(last=False)
    return data


@router.get("/throws/{throw_id}/scene.viser", response_class=Response, responses={
    200: {"description": "a viser recording", "content": {"application/octet-stream": {}}}})
async def throw_scene(throw_id: SafeInt, scope: ScopeDep, db: DbDep) -> Response:
    """The throw's 3-D replay as a viser recording (built once per result, then cached)."""
    with db.read() as r:
        _, result, _ = svc.throw_detail(r, scope, throw_id)
    data = await run_in_threadpool(_scene, result)
    return Response(data, media_type="application/octet-stream")  # no-store, as all API data (api/headers.py)


def _viser_client() -> Path:
    import viser

    return Path(viser.__file__).parent / "client" / "build" / "index.html"


def _plotly_js() -> Path:
    import plotly

    return Path(plotly.__file__).parent / "package_data" / "plotly.min.js"


@assets.get("/viewer/")
def viewer() -> FileResponse:
    return FileResponse(_viser_client(), media_type="text/html")


@assets.get("/vendor/plotly.min.js")
def plotly_js() -> FileResponse:
    return FileResponse(_plotly_js(), media_type="text/javascript", headers={"Cache-Control": "public, max-age=86400"})
