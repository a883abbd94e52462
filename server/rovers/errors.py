from __future__ import annotations

from server.core.errors import Conflict, NotFound, Unauthorized


class RoverNotFound(NotFound):
    default_detail = "Rover not found"


class RoverNameTaken(Conflict):
    default_detail = "A rover with this name already exists in this school"


class RoverBusy(Conflict):
    default_detail = "The rover is driven by another run"


class BadRoverToken(Unauthorized):
    default_detail = "Unknown rover token"
