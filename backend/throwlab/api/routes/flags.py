"""Flags: rule-raised and manual; resolving them."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, status

from throwlab.services import flags as svc

from ..deps import DbDep, PageDep, ScopeDep
from ..schemas import FlagCreate, FlagPublic, FlagUpdate, Page, SafeInt

router = APIRouter(prefix="/flags", tags=["flags"])


@router.get("", response_model=Page[FlagPublic])
def list_flags(scope: ScopeDep, db: DbDep, page: PageDep, athlete_id: SafeInt | None = None,
               throw_id: SafeInt | None = None, session_id: SafeInt | None = None,
               source: Literal["rule", "manual"] | None = None, resolved: bool | None = None) -> Page[FlagPublic]:
    """Newest first."""
    with db.read() as r:
        rows, total = svc.list_flags(r, scope, page.limit, page.offset, athlete_id=athlete_id, throw_id=throw_id,
                                     session_id=session_id, source=source, resolved=resolved)
    return Page(items=[FlagPublic.of(f) for f in rows], total=total, limit=page.limit, offset=page.offset)


@router.post("", response_model=FlagPublic, status_code=status.HTTP_201_CREATED)
def create_flag(body: FlagCreate, scope: ScopeDep, db: DbDep) -> FlagPublic:
    """Flag a throw by hand, with a note (staff, coaches, admins)."""
    with db.write() as w:
        return FlagPublic.of(svc.create_flag(w, scope, body.throw_id, body.note))


@router.get("/{flag_id}", response_model=FlagPublic)
def get_flag(flag_id: SafeInt, scope: ScopeDep, db: DbDep) -> FlagPublic:
    with db.read() as r:
        return FlagPublic.of(svc.get_flag(r, scope, flag_id))


@router.patch("/{flag_id}", response_model=FlagPublic)
def update_flag(flag_id: SafeInt, body: FlagUpdate, scope: ScopeDep, db: DbDep) -> FlagPublic:
    """Resolve (or reopen) a flag, with an optional note (staff, coaches, admins)."""
    with db.write() as w:
        return FlagPublic.of(svc.resolve_flag(w, scope, flag_id, body.resolved, body.note))
