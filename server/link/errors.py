"""Errors of the link domain."""

from __future__ import annotations

from server.core.errors import AppError, Conflict, Forbidden


class NotDriving(Forbidden):
    default_detail = "Only the run's driver or a teacher may send to the rover"


class TeachersOnly(Forbidden):
    default_detail = "Only a teacher (or admin) of the mission's school may stop a run"


class RunNotActive(Conflict):
    default_detail = "The run is not active"


class RunHasNoRover(Conflict):
    default_detail = "The run has no rover"


class LinkLimit(AppError):
    """A bound of the link was reached: the message was not sent (429 over REST, a status
    error on a websocket)."""

    status_code = 429
    default_detail = "A limit of the link was reached: not sent"


class LineSaturated(LinkLimit):
    default_detail = (
        "The line is saturated: at its bandwidth this message would arrive more than a year "
        "from now; not sent"
    )
