"""Prometheus metrics (admin only: scrape with an admin's bearer token)."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import PlainTextResponse

from throwlab.services import metrics as svc

from ..deps import AdminUser, DbDep

router = APIRouter(tags=["operations"])


@router.get("/metrics", response_class=PlainTextResponse,
            responses={200: {"content": {"text/plain": {}}, "description": "Prometheus text format 0.0.4"}})
def metrics(user: AdminUser, db: DbDep) -> PlainTextResponse:
    """Jobs by status, analysis durations, upload sizes, live sessions, totals (services/metrics.py)."""
    with db.read() as r:
        text = svc.exposition(r)
    return PlainTextResponse(text, media_type="text/plain; version=0.0.4; charset=utf-8")
