"""Throws: the list (filters, sort, pages) and one throw with its full result."""

from __future__ import annotations

import json
from typing import Annotated

from fastapi import APIRouter, Query, Response

from throwlab.services import flags as flags_svc
from throwlab.services import throws as svc

from ..deps import DbDep, ScopeDep
from ..schemas import FlagPublic, Page, SafeInt, ThrowDetail, ThrowPublic, ThrowQuery

router = APIRouter(prefix="/throws", tags=["throws"])


@router.get("", response_model=Page[ThrowPublic])
def list_throws(q: Annotated[ThrowQuery, Query()], scope: ScopeDep, db: DbDep) -> Page[ThrowPublic]:
    """Throws you can see, with their metrics. Filter by athlete, team, session, date range, quality, open
    flags and any metric's bounds (``min_<metric>`` / ``max_<metric>``); sort by date or any metric."""
    lo, hi = q.bounds()
    f = svc.ThrowFilter(athlete_ids=tuple(q.athlete_id), team_id=q.team_id, session_id=q.session_id,
                        date_from=q.date_from, date_to=q.date_to, quality=tuple(q.quality), flagged=q.flagged,
                        minimum=lo, maximum=hi)
    with db.read() as r:
        rows, total = svc.list_throws(r, scope, f, q.sort, q.limit, q.offset)
    return Page(items=[ThrowPublic.of(t) for t in rows], total=total, limit=q.limit, offset=q.offset)


@router.get("/{throw_id}", response_model=ThrowDetail)
def get_throw(throw_id: SafeInt, scope: ScopeDep, db: DbDep) -> Response:
    """The throw's metrics, its flags, and ``result``: the whole throw in the output contract (time series,
    timing, trajectory, kinetics, quality), exactly as the analysis wrote it."""
    with db.read() as r:
        row, result = svc.throw_result_json(r, scope, throw_id)
        flags, _ = flags_svc.list_flags(r, scope, 500, 0, throw_id=throw_id)
    head = ThrowPublic.of(row).model_dump_json()
    flag_json = json.dumps([FlagPublic.of(f).model_dump(mode="json") for f in flags])
    body = b'{"throw":' + head.encode() + b',"flags":' + flag_json.encode() + b',"result":' + result + b"}"
    return Response(body, media_type="application/json")
