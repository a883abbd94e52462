from __future__ import annotations

from server.core.errors import Conflict, NotFound


class MissionNotFound(NotFound):
    default_detail = "Mission not found"


class MissionBusy(Conflict):
    default_detail = "The mission has an active run; end it first"
