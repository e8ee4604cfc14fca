"""Users and roles (admin), one's own account."""

from __future__ import annotations

from fastapi import APIRouter, Request, status

from throwlab.services import users as svc

from ..deps import ClientDep, CurrentUser, DbDep, PageDep, ScopeDep, ThrottleDep
from ..schemas import Page, PasswordChange, Role, SafeInt, UserCreate, UserPublic, UserUpdate

router = APIRouter(prefix="/users", tags=["users"])


def _pub(u) -> UserPublic:
    return UserPublic(**u.__dict__)


@router.get("", response_model=Page[UserPublic])
def list_users(scope: ScopeDep, db: DbDep, page: PageDep, role: Role | None = None) -> Page[UserPublic]:
    """Every user (admin only)."""
    with db.read() as r:
        users, total = svc.list_users(r, scope, page.limit, page.offset, role)
    return Page(items=[_pub(u) for u in users], total=total, limit=page.limit, offset=page.offset)


@router.post("", response_model=UserPublic, status_code=status.HTTP_201_CREATED)
def create_user(body: UserCreate, scope: ScopeDep, db: DbDep) -> UserPublic:
    """Create an account (admin only)."""
    with db.write() as w:
        return _pub(svc.create_user(w, scope, body.email, body.name, body.role, body.password))


@router.get("/me", response_model=UserPublic)
def me(user: CurrentUser) -> UserPublic:
    return _pub(user)


@router.post("/me/password", status_code=status.HTTP_204_NO_CONTENT, responses={
    401: {"description": "the current password is wrong"},
    429: {"description": "too many wrong passwords: wait (`Retry-After`, s), as for logins"}})
def change_password(body: PasswordChange, request: Request, scope: ScopeDep, db: DbDep, throttle: ThrottleDep,
                    client: ClientDep) -> None:
    """Change your password. All your bearer tokens are revoked and your other browser logins end (this one
    stays). Wrong current passwords are throttled like logins."""

    def check() -> None:
        with db.read() as r:
            svc.check_current_password(r, scope, body.current_password)

    throttle.attempt(scope.user.email, client, check)
    with db.write() as w:
        svc.set_own_password(w, scope, body.new_password, getattr(request.state, "session_token", None))


@router.get("/{user_id}", response_model=UserPublic)
def get_user(user_id: SafeInt, scope: ScopeDep, db: DbDep) -> UserPublic:
    with db.read() as r:
        return _pub(svc.get_user(r, scope, user_id))


@router.patch("/{user_id}", response_model=UserPublic)
def update_user(user_id: SafeInt, body: UserUpdate, request: Request, scope: ScopeDep, db: DbDep) -> UserPublic:
    """Change name, role, active, or set a new password (admin only). A new password or deactivation revokes
    the user's bearer tokens and ends their browser logins."""
    with db.write() as w:
        return _pub(svc.update_user(w, scope, user_id, name=body.name, role=body.role, active=body.active,
                                    password=body.password,
                                    keep_session_token=getattr(request.state, "session_token", None)))
