"""Typed path and query parameters shared by every router."""

from __future__ import annotations

from typing import Annotated

from fastapi import Path

# database ids are positive 32-bit integers on every backend; anything else is a 422
EntityId = Annotated[int, Path(ge=1, le=2**31 - 1, description="a database id")]
