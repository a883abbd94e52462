"""Yards: the places rovers drive in, each described by its yard document."""

from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import JSON, ForeignKey, String
from sqlalchemy.orm import Mapped, mapped_column

from server.core.database import Base, UTCDateTime, utcnow


class Yard(Base):
    """A yard; `school_id` None means shared by every school (the shipped yards are)."""

    __tablename__ = "yards"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(64), unique=True)
    kind: Mapped[str] = mapped_column(String(16))  # physical | virtual
    title: Mapped[str] = mapped_column(String(200))
    school_id: Mapped[int | None] = mapped_column(
        ForeignKey("schools.id", ondelete="CASCADE"), nullable=True, index=True
    )
    # the yard document of `localization.yard` (metres and degrees)
    document: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utcnow)
