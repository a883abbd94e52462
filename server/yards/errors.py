from __future__ import annotations

from server.core.errors import Conflict, NotFound


class YardNotFound(NotFound):
    default_detail = "Yard not found"


class YardNameTaken(Conflict):
    default_detail = "A yard with this name already exists"
