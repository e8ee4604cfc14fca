"""Teams, their coaches and staff, their flag rules."""

from __future__ import annotations

from fastapi import APIRouter, status

from throwlab.services import teams as svc

from ..deps import DbDep, PageDep, ScopeDep
from ..schemas import Page, SafeInt, TeamCreate, TeamPublic, TeamUpdate, UserPublic

router = APIRouter(prefix="/teams", tags=["teams"])


@router.get("", response_model=Page[TeamPublic])
def list_teams(scope: ScopeDep, db: DbDep, page: PageDep) -> Page[TeamPublic]:
    """Your teams (all of them for an admin)."""
    with db.read() as r:
        rows, total = svc.list_teams(r, scope, page.limit, page.offset)
    return Page(items=[TeamPublic.of(t) for t in rows], total=total, limit=page.limit, offset=page.offset)


@router.post("", response_model=TeamPublic, status_code=status.HTTP_201_CREATED)
def create_team(body: TeamCreate, scope: ScopeDep, db: DbDep) -> TeamPublic:
    """A new team with its flag rules (admin only)."""
    with db.write() as w:
        return TeamPublic.of(svc.create_team(w, scope, body.name, body.model_dump(exclude={"name"})))


@router.get("/{team_id}", response_model=TeamPublic)
def get_team(team_id: SafeInt, scope: ScopeDep, db: DbDep) -> TeamPublic:
    with db.read() as r:
        return TeamPublic.of(svc.get_team(r, scope, team_id))


@router.patch("/{team_id}", response_model=TeamPublic)
def update_team(team_id: SafeInt, body: TeamUpdate, scope: ScopeDep, db: DbDep) -> TeamPublic:
    """Rename, or change the flag rules (the team's coaches, admins); a rule sent as null is switched off."""
    with db.write() as w:
        return TeamPublic.of(svc.update_team(w, scope, team_id, body.model_dump(exclude_unset=True)))


@router.get("/{team_id}/members", response_model=list[UserPublic])
def list_members(team_id: SafeInt, scope: ScopeDep, db: DbDep) -> list[UserPublic]:
    """The team's coaches and staff (a team has few; not paginated)."""
    with db.read() as r:
        return [UserPublic(**u.__dict__) for u in svc.list_members(r, scope, team_id)]


@router.put("/{team_id}/members/{user_id}", status_code=status.HTTP_204_NO_CONTENT)
def add_member(team_id: SafeInt, user_id: SafeInt, scope: ScopeDep, db: DbDep) -> None:
    """Make a coach or staff member part of the team (admin only)."""
    with db.write() as w:
        svc.add_member(w, scope, team_id, user_id)


@router.delete("/{team_id}/members/{user_id}", status_code=status.HTTP_204_NO_CONTENT)
def remove_member(team_id: SafeInt, user_id: SafeInt, scope: ScopeDep, db: DbDep) -> None:
    with db.write() as w:
        svc.remove_member(w, scope, team_id, user_id)
