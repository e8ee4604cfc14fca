"""Athletes: body parameters, handedness, team, linked player account."""

from __future__ import annotations

from fastapi import APIRouter, status

from throwlab.services import athletes as svc

from ..deps import DbDep, PageDep, ScopeDep
from ..schemas import AthleteCreate, AthletePublic, AthleteUpdate, Page, SafeInt

router = APIRouter(prefix="/athletes", tags=["athletes"])


@router.get("", response_model=Page[AthletePublic])
def list_athletes(scope: ScopeDep, db: DbDep, page: PageDep, team_id: SafeInt | None = None) -> Page[AthletePublic]:
    """The athletes you can see (a player: themselves)."""
    with db.read() as r:
        rows, total = svc.list_athletes(r, scope, page.limit, page.offset, team_id)
    return Page(items=[AthletePublic.of(a) for a in rows], total=total, limit=page.limit, offset=page.offset)


@router.post("", response_model=AthletePublic, status_code=status.HTTP_201_CREATED)
def create_athlete(body: AthleteCreate, scope: ScopeDep, db: DbDep) -> AthletePublic:
    """A coach of the team or an admin; missing segment values follow from the body mass (seed Table 8)."""
    with db.write() as w:
        return AthletePublic.of(svc.create_athlete(w, scope, body.team_id, body.name, body.body(), body.user_id))


@router.get("/{athlete_id}", response_model=AthletePublic)
def get_athlete(athlete_id: SafeInt, scope: ScopeDep, db: DbDep) -> AthletePublic:
    with db.read() as r:
        return AthletePublic.of(svc.get_athlete(r, scope, athlete_id))


@router.patch("/{athlete_id}", response_model=AthletePublic)
def update_athlete(athlete_id: SafeInt, body: AthleteUpdate, scope: ScopeDep, db: DbDep) -> AthletePublic:
    with db.write() as w:
        return AthletePublic.of(svc.update_athlete(w, scope, athlete_id, body.changes()))
