"""Who may see and do what — the one place the access rules live.

=========  ==================================================  ==============================================
role       sees                                                may also
=========  ==================================================  ==============================================
admin      everything                                          manage users, teams and memberships, link
                                                               player accounts; everything a coach may do
coach      athletes (and their sessions, throws, jobs, flags,  create and edit athletes, sensors, setups;
           setups) of the teams they are a member of; those    upload; re-analyse; retry jobs; flag; edit
           teams' sensors                                      their teams' flag rules
staff      the same as a coach                                 flag throws and resolve flags (read-only
                                                               otherwise)
player     only the athlete(s) linked to their account, and    upload sessions and create setups for
           their own team's sensors                            themselves; retry their own jobs
=========  ==================================================  ==============================================

Anything outside what a user sees answers 404, exactly as if it did not exist (ids do not leak); a visible
object the user may not change answers 403. Every service query on athletes' data adds
:meth:`Scope.athletes_sql` (or :meth:`Scope.teams_sql`) to its WHERE clause, so no route can forget it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .errors import Forbidden, NotFound

ROLES = ("admin", "coach", "staff", "player")


@dataclass(frozen=True)
class User:
    id: int
    email: str
    name: str
    role: str
    active: bool
    created_at: str

    @classmethod
    def from_row(cls, row: Any) -> "User":
        return cls(id=row["id"], email=row["email"], name=row["name"], role=row["role"],
                   active=bool(row["active"]), created_at=row["created_at"])


@dataclass(frozen=True)
class Scope:
    """The current user's reach. Build one per request (``Scope(user)``)."""

    user: User

    @property
    def is_admin(self) -> bool:
        return self.user.role == "admin"

    @property
    def can_flag(self) -> bool:
        return self.user.role in ("admin", "coach", "staff")

    @property
    def can_manage_athletes(self) -> bool:
        return self.user.role in ("admin", "coach")

    def athletes_sql(self, column: str = "athlete_id") -> tuple[str, tuple]:
        """A WHERE fragment limiting ``column`` (an athlete id) to the visible athletes, and its parameters."""
        role, uid = self.user.role, self.user.id
        if role == "admin":
            return "1 = 1", ()
        if role in ("coach", "staff"):
            return (f"{column} IN (SELECT sa.id FROM athletes sa JOIN team_members sm ON sm.team_id = sa.team_id "
                    f"WHERE sm.user_id = ?)", (uid,))
        return f"{column} IN (SELECT sa.id FROM athletes sa WHERE sa.user_id = ?)", (uid,)

    def teams_sql(self, column: str = "team_id") -> tuple[str, tuple]:
        """A WHERE fragment limiting ``column`` (a team id) to the user's teams."""
        role, uid = self.user.role, self.user.id
        if role == "admin":
            return "1 = 1", ()
        if role in ("coach", "staff"):
            return f"{column} IN (SELECT sm.team_id FROM team_members sm WHERE sm.user_id = ?)", (uid,)
        return f"{column} IN (SELECT sa.team_id FROM athletes sa WHERE sa.user_id = ?)", (uid,)

    # ------------------------------------------------------------------------------------------ lookups

    def visible_athlete_ids(self, db: Any) -> list[int]:
        where, params = self.athletes_sql("a.id")
        return [r[0] for r in db.execute(f"SELECT a.id FROM athletes a WHERE {where} ORDER BY a.id", params)]

    def athlete(self, db: Any, athlete_id: int) -> Any:
        """The athlete row if visible, else NotFound."""
        where, params = self.athletes_sql("a.id")
        row = db.execute(f"SELECT a.* FROM athletes a WHERE a.id = ? AND {where}", (athlete_id, *params)).fetchone()
        if row is None:
            raise NotFound(f"athlete {athlete_id} not found")
        return row

    def session(self, db: Any, session_id: int) -> Any:
        """The session row if visible (its athlete is), else NotFound."""
        where, params = self.athletes_sql("s.athlete_id")
        row = db.execute(f"SELECT s.* FROM sessions s WHERE s.id = ? AND {where}", (session_id, *params)).fetchone()
        if row is None:
            raise NotFound(f"session {session_id} not found")
        return row

    def team(self, db: Any, team_id: int) -> Any:
        where, params = self.teams_sql("t.id")
        row = db.execute(f"SELECT t.* FROM teams t WHERE t.id = ? AND {where}", (team_id, *params)).fetchone()
        if row is None:
            raise NotFound(f"team {team_id} not found")
        return row

    # ------------------------------------------------------------------------------------ write checks

    def require_upload(self, db: Any, athlete_id: int) -> Any:
        """The athlete, if the user may add sessions/setups for them: admin, a coach of the team, or the
        linked player. Staff see but may not upload (403); others get 404."""
        row = self.athlete(db, athlete_id)
        if self.user.role in ("admin", "coach"):
            return row
        if self.user.role == "player" and row["user_id"] == self.user.id:
            return row
        raise Forbidden("your role may look at this athlete's data but not add to it")

    def require_manage_athlete(self, db: Any, athlete_id: int) -> Any:
        row = self.athlete(db, athlete_id)
        if not self.can_manage_athletes:
            raise Forbidden("only a coach of the team or an admin may change this")
        return row

    def require_manage_team(self, db: Any, team_id: int) -> Any:
        """A team the user may edit (admin, or a coach member); visible otherwise → 403, else 404."""
        row = self.team(db, team_id)
        if self.user.role not in ("admin", "coach"):
            raise Forbidden("only the team's coaches or an admin may change the team")
        return row

    def require_flag(self) -> None:
        if not self.can_flag:
            raise Forbidden("only staff, coaches and admins may flag throws")

    def require_admin(self) -> None:
        if not self.is_admin:
            raise Forbidden("only an admin may do this")
