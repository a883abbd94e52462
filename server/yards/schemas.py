from __future__ import annotations

import datetime as dt
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from server.core.pagination import Page


class YardPublic(BaseModel):
    """A yard and its map: the yard document of `localization.yard` (metres, degrees)."""

    model_config = ConfigDict(from_attributes=True)
    id: int
    name: str
    kind: str = Field(description="physical or virtual")
    title: str
    school_id: int | None = Field(description="None: shared by every school")
    map: dict[str, Any] = Field(validation_alias="document")
    created_at: dt.datetime


YardList = Page[YardPublic]
