"""Domain errors that carry their HTTP status, and the one handler that renders them."""

from __future__ import annotations

from typing import Any, ClassVar

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse
from pydantic import BaseModel


class AppError(Exception):
    """Base of every error a service raises on purpose. Rendered as `{"detail": ...}`."""

    status_code: ClassVar[int] = 400
    default_detail: ClassVar[str] = "Bad request"
    # the request's unit of work commits instead of rolling back (e.g. a failed login counts)
    keeps_changes: ClassVar[bool] = False

    def __init__(self, detail: Any = None, *, headers: dict[str, str] | None = None) -> None:
        self.detail = self.default_detail if detail is None else detail
        self.headers = headers
        super().__init__(str(self.detail))


class BadRequest(AppError):
    status_code = 400


class Unauthorized(AppError):
    status_code = 401
    default_detail = "Not authenticated"

    def __init__(self, detail: Any = None, *, headers: dict[str, str] | None = None) -> None:
        super().__init__(detail, headers=headers or {"WWW-Authenticate": "Bearer"})


class Forbidden(AppError):
    status_code = 403
    default_detail = "Not allowed"


class NotFound(AppError):
    """Also what a resource outside the caller's scope answers, so it does not leak."""

    status_code = 404
    default_detail = "Not found"


class Conflict(AppError):
    status_code = 409
    default_detail = "Conflict"


class Unprocessable(AppError):
    status_code = 422
    default_detail = "Unprocessable"


class TooManyRequests(AppError):
    status_code = 429
    default_detail = "Too many requests"


def install_error_handlers(app: FastAPI) -> None:
    async def handle_app_error(request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, AppError)
        return JSONResponse(
            status_code=exc.status_code, content={"detail": exc.detail}, headers=exc.headers
        )

    app.add_exception_handler(AppError, handle_app_error)


class ErrorOut(BaseModel):
    """Every error body: a message, or for 422 a list naming each field (`loc`) and problem."""

    detail: str | list[dict[str, Any]] | dict[str, Any]


ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    401: {"model": ErrorOut, "description": "Not authenticated, or the session expired"},
    403: {"model": ErrorOut, "description": "Visible, but not yours to change"},
    404: {"model": ErrorOut, "description": "Not found, or outside your scope"},
    409: {"model": ErrorOut, "description": "Conflicts with the current state"},
    422: {"model": ErrorOut, "description": "Invalid input; `detail` names each field"},
    429: {"model": ErrorOut, "description": "Throttled; see Retry-After"},
}
