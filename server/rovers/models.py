"""Rovers: each belongs to a school and a yard and authenticates with its own token."""

from __future__ import annotations

import datetime as dt

from sqlalchemy import ForeignKey, String, UniqueConstraint
from sqlalchemy.orm import Mapped, mapped_column

from server.core.database import Base, UTCDateTime, utcnow


class Rover(Base):
    """A rover; only the SHA-256 of its token is stored. Names are unique per school."""

    __tablename__ = "rovers"
    __table_args__ = (UniqueConstraint("school_id", "name", name="uq_rovers_school_id_name"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(64))
    yard_id: Mapped[int] = mapped_column(ForeignKey("yards.id"), index=True)
    school_id: Mapped[int] = mapped_column(ForeignKey("schools.id"), index=True)
    owner_id: Mapped[int | None] = mapped_column(
        ForeignKey("users.id", ondelete="SET NULL"), nullable=True, index=True
    )
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utcnow)
    last_seen_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime, nullable=True)
