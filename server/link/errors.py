"""Errors of the link domain."""

from __future__ import annotations

from server.core.errors import Conflict, Forbidden


class NotDriving(Forbidden):
    default_detail = "Only the run's driver or a teacher may send to the rover"


class TeachersOnly(Forbidden):
    default_detail = "Only a teacher (or admin) of the mission's school may stop a run"


class RunNotActive(Conflict):
    default_detail = "The run is not active"


class RunHasNoRover(Conflict):
    default_detail = "The run has no rover"
