"""Accounts endpoints: logins, sessions, tokens, schools and users."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Request, Response, status
from fastapi.security import OAuth2PasswordRequestForm

from server.accounts import bulk, service
from server.accounts.models import Role
from server.accounts.schemas import (
    BulkUserCreate,
    BulkUserCreated,
    LoginRequest,
    LoginResponse,
    SchoolCreate,
    SchoolList,
    SchoolPublic,
    TokenResponse,
    UserCreate,
    UserList,
    UserPublic,
    UserUpdate,
    UserWithPassword,
)
from server.core.metrics import Metrics
from server.core.pagination import PageDep, PlainPage
from server.core.params import EntityId
from server.deps import (
    SESSION_COOKIE,
    CurrentAdmin,
    CurrentPrincipal,
    CurrentUser,
    HasherDep,
    SessionDep,
    SettingsDep,
)
from server.runtime import runtime_of

router = APIRouter(prefix="/api", tags=["accounts"])
_USER_PAGE = PlainPage(UserPublic)


async def _metrics(request: Request) -> Metrics:
    return runtime_of(request).metrics


MetricsDep = Annotated[Metrics, Depends(_metrics)]


def _remote(request: Request) -> str:
    return request.client.host if request.client else ""


@router.post("/auth/token", response_model=TokenResponse)
async def issue_token(
    form: Annotated[OAuth2PasswordRequestForm, Depends()],
    request: Request,
    session: SessionDep,
    settings: SettingsDep,
    hasher: HasherDep,
    metrics: MetricsDep,
) -> TokenResponse:
    """OAuth2 password flow for programs: a bearer token for `Authorization: Bearer ...`."""
    with metrics.count_login("token"):
        user = await service.authenticate(
            session, hasher, settings, form.username, form.password, _remote(request)
        )
    return TokenResponse(access_token=await service.issue_api_token(session, settings, user))


@router.post("/auth/login", response_model=LoginResponse)
async def login(
    body: LoginRequest,
    request: Request,
    response: Response,
    session: SessionDep,
    settings: SettingsDep,
    hasher: HasherDep,
    metrics: MetricsDep,
) -> LoginResponse:
    """Browser login: sets the HttpOnly session cookie; send `csrf_token` as `X-CSRF-Token`."""
    with metrics.count_login("session"):
        user = await service.authenticate(
            session, hasher, settings, body.username, body.password, _remote(request)
        )
    raw, browser_session = await service.open_browser_session(session, user)
    response.set_cookie(
        SESSION_COOKIE,
        raw,
        max_age=settings.session_absolute_s,
        httponly=True,
        samesite="lax",
        secure=settings.secure_cookie,
        path="/",
    )
    return LoginResponse(
        user=UserPublic.model_validate(user), csrf_token=browser_session.csrf_token
    )


@router.post("/auth/logout", status_code=status.HTTP_204_NO_CONTENT)
async def logout(principal: CurrentPrincipal, session: SessionDep, response: Response) -> None:
    """Revokes the session (or the bearer token) that made this request; its sockets close
    (`server.accounts.revoking`)."""
    await service.revoke_credential(session, principal.credential)
    response.delete_cookie(SESSION_COOKIE, path="/")


@router.get("/me", response_model=UserPublic)
async def me(user: CurrentUser) -> UserPublic:
    return UserPublic.model_validate(user)


@router.post("/schools", response_model=SchoolPublic, status_code=status.HTTP_201_CREATED)
async def create_school(
    body: SchoolCreate, session: SessionDep, admin: CurrentAdmin
) -> SchoolPublic:
    return SchoolPublic.model_validate(await service.create_school(session, body))


@router.get("/schools", response_model=SchoolList)
async def list_schools(session: SessionDep, user: CurrentUser, page: PageDep) -> SchoolList:
    rows, total = await service.list_visible_schools(session, user, page.offset, page.limit)
    items = [SchoolPublic.model_validate(row) for row in rows]
    return SchoolList(items=items, total=total, offset=page.offset, limit=page.limit)


@router.get("/schools/{school_id}", response_model=SchoolPublic)
async def get_school(school_id: EntityId, session: SessionDep, user: CurrentUser) -> SchoolPublic:
    return SchoolPublic.model_validate(await service.get_visible_school(session, user, school_id))


@router.post("/users", response_model=UserPublic, status_code=status.HTTP_201_CREATED)
async def create_user(
    body: UserCreate, session: SessionDep, hasher: HasherDep, user: CurrentUser
) -> UserPublic:
    """Admins create anyone; teachers create students and observers of their own school."""
    return UserPublic.model_validate(await service.create_user(session, hasher, user, body))


@router.post("/users/bulk", response_model=BulkUserCreated, status_code=status.HTTP_201_CREATED)
async def create_users_in_bulk(
    body: BulkUserCreate, session: SessionDep, hasher: HasherDep, user: CurrentUser
) -> BulkUserCreated:
    """A class list at once, each with a generated password shown only in this answer; a
    taken or repeated username refuses the whole list (422, naming each)."""
    made = await bulk.create_many(session, hasher, user, body)
    return BulkUserCreated(
        items=[
            UserWithPassword(user=UserPublic.model_validate(person), password=password)
            for person, password in made
        ]
    )


@router.get("/users", response_model=UserList)
async def list_users(session: SessionDep, user: CurrentUser, page: PageDep) -> Response:
    rows, total = await service.list_visible_users(session, user, page.offset, page.limit)
    return _USER_PAGE.response(_USER_PAGE.items(rows), total, page)


@router.get("/users/{user_id}", response_model=UserPublic)
async def get_user(user_id: EntityId, session: SessionDep, user: CurrentUser) -> UserPublic:
    return UserPublic.model_validate(await service.get_visible_user(session, user, user_id))


@router.patch("/users/{user_id}", response_model=UserPublic)
async def update_user(
    user_id: EntityId,
    body: UserUpdate,
    session: SessionDep,
    hasher: HasherDep,
    user: CurrentUser,
) -> UserPublic:
    updated = await service.update_user(session, hasher, user, user_id, body)
    return UserPublic.model_validate(updated)


@router.post("/users/{user_id}/password", response_model=UserWithPassword)
async def reset_password(
    user_id: EntityId,
    session: SessionDep,
    hasher: HasherDep,
    user: CurrentUser,
) -> UserWithPassword:
    """A generated password, shown only in this answer; the user's sessions end."""
    target, password = await bulk.reset_password(session, hasher, user, user_id)
    return UserWithPassword(user=UserPublic.model_validate(target), password=password)


@router.delete("/users/{user_id}", status_code=status.HTTP_204_NO_CONTENT)
async def delete_user(
    user_id: EntityId,
    session: SessionDep,
    user: CurrentUser,
) -> None:
    """Deletes a user with nothing on record. One with runs or sent commands is deactivated
    instead (signed out, unable to log in, `is_active` false), and their runs are kept."""
    await service.delete_user(session, user, user_id)


__all__ = ["Role", "router"]
