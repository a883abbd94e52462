from __future__ import annotations

from server.core.errors import Conflict, NotFound


class RunNotFound(NotFound):
    default_detail = "Run not found"


class RunNotActive(Conflict):
    default_detail = "The run has already ended"


class MissionHasNoRover(Conflict):
    default_detail = "The mission has no rover; a teacher must give it one"


class RunRecordTooLarge(Conflict):
    default_detail = "The run's record is too large to read at once"


class PictureNotFound(NotFound):
    default_detail = "Picture not found"
