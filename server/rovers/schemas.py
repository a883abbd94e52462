from __future__ import annotations

import datetime as dt
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, StringConstraints

from server.classes.schemas import Id
from server.core.pagination import Page

# the daemon's --rover NAME: a word people can type
RoverName = Annotated[
    str, StringConstraints(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
]


class RoverCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: RoverName
    yard_id: Id


class RoverPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: int
    name: str
    yard_id: int
    school_id: int
    owner_id: int | None
    created_at: dt.datetime
    last_seen_at: dt.datetime | None
    online: bool = Field(default=False, description="its daemon is connected to this server now")


RoverList = Page[RoverPublic]


class RoverWithToken(RoverPublic):
    """Registration or rotation: the rover's token, shown this once (only its hash is kept)."""

    token: str = Field(description="Give it to the rover daemon (--token-file); not shown again")
