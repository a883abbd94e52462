from __future__ import annotations

from server.core.errors import Conflict, NotFound, TooManyRequests, Unauthorized


class InvalidCredentials(Unauthorized):
    default_detail = "Incorrect username or password"
    keeps_changes = True  # the failure is recorded for throttling


class SessionExpired(Unauthorized):
    default_detail = "Session expired or revoked; log in again"
    keeps_changes = True  # an expired session is marked revoked


class LoginThrottled(TooManyRequests):
    default_detail = "Too many failed logins for this account; try again later"


class UsernameTaken(Conflict):
    default_detail = "Username already exists"


class SchoolNameTaken(Conflict):
    default_detail = "A school with this name already exists"


class UserNotFound(NotFound):
    default_detail = "User not found"


class SchoolNotFound(NotFound):
    default_detail = "School not found"
