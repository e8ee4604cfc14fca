"""Login and logout (browser cookie + CSRF token), bearer tokens for scripts."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response, status

from throwlab.services import auth as svc

from ..deps import CSRF_COOKIE, SESSION_COOKIE, ClientDep, CurrentUser, DbDep, PageDep, SettingsDep, ThrottleDep
from ..schemas import LoginRequest, LoginResponse, Page, SafeInt, TokenCreate, TokenCreated, TokenPublic, UserPublic

router = APIRouter(prefix="/auth", tags=["auth"])


@router.post("/login", response_model=LoginResponse, responses={
    401: {"description": "wrong email or password"},
    429: {"description": "wait before trying again (`Retry-After`, s): too many wrong passwords for this account "
                         "from this address, or from this address"}})
def login(body: LoginRequest, response: Response, db: DbDep, settings: SettingsDep, throttle: ThrottleDep,
          client: ClientDep) -> LoginResponse:
    """Check email and password; set the session cookie (HttpOnly) and the CSRF cookie, return the CSRF token.
    After ``THROWLAB_LOGIN_MAX_FAILURES`` wrong passwords for an account from one address, each further one
    makes the next try wait twice as long (429 + ``Retry-After`` until then; services/login_throttle.py)."""

    def check():
        with db.read() as r:
            return svc.authenticate(r, body.email, body.password)

    row = throttle.attempt(body.email, client, check)
    with db.write() as w:
        token = svc.create_login(w, row, body.password, settings.session_hours)
    csrf = svc.csrf_token(settings.secret_key.get_secret_value(), token)
    max_age = int(settings.session_hours * 3600)
    response.set_cookie(SESSION_COOKIE, token, max_age=max_age, httponly=True, samesite="lax",
                        secure=settings.cookie_secure, path="/")
    response.set_cookie(CSRF_COOKIE, csrf, max_age=max_age, httponly=False, samesite="lax",
                        secure=settings.cookie_secure, path="/")
    user = UserPublic(id=row["id"], email=row["email"], name=row["name"], role=row["role"],
                      active=bool(row["active"]), created_at=row["created_at"])
    return LoginResponse(user=user, csrf_token=csrf)


@router.post("/logout", status_code=status.HTTP_204_NO_CONTENT)
def logout(request: Request, user: CurrentUser, db: DbDep) -> Response:
    """End this browser login (a bearer token stays valid: revoke it under /auth/tokens)."""
    token = getattr(request.state, "session_token", None)
    if token:
        with db.write() as w:
            svc.end_login(w, token)
    response = Response(status_code=status.HTTP_204_NO_CONTENT)
    response.delete_cookie(SESSION_COOKIE, path="/")
    response.delete_cookie(CSRF_COOKIE, path="/")
    return response


@router.get("/me", response_model=UserPublic)
def me(user: CurrentUser) -> UserPublic:
    return UserPublic(**user.__dict__)


@router.post("/tokens", response_model=TokenCreated, status_code=status.HTTP_201_CREATED)
def create_token(body: TokenCreate, user: CurrentUser, db: DbDep, settings: SettingsDep) -> TokenCreated:
    """A bearer token for scripts (``Authorization: Bearer <token>``); the token is shown only in this answer.
    It expires after ``expires_days`` (default ``THROWLAB_TOKEN_DAYS``, at most ``THROWLAB_TOKEN_MAX_DAYS``),
    and is revoked when the user's password changes."""
    with db.write() as w:
        row, token = svc.create_token(w, user, body.name, body.expires_days, settings.token_days,
                                      settings.token_max_days)
    return TokenCreated(**TokenPublic.of(row).model_dump(), token=token)


@router.get("/tokens", response_model=Page[TokenPublic])
def list_tokens(user: CurrentUser, db: DbDep, page: PageDep) -> Page[TokenPublic]:
    with db.read() as r:
        rows = svc.list_tokens(r, user)
    items = [TokenPublic.of(t) for t in rows]
    return Page(items=items[page.offset:page.offset + page.limit], total=len(items), limit=page.limit,
                offset=page.offset)


@router.delete("/tokens/{token_id}", response_model=TokenPublic)
def revoke_token(token_id: SafeInt, user: CurrentUser, db: DbDep) -> TokenPublic:
    with db.write() as w:
        return TokenPublic.of(svc.revoke_token(w, user, token_id))
