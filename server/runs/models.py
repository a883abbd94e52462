"""Runs: one user driving (or watching the simulation of) a mission, from start to end."""

from __future__ import annotations

import datetime as dt
import enum
from dataclasses import dataclass
from typing import Any

from sqlalchemy import Enum, ForeignKey, Index, literal_column, text
from sqlalchemy.orm import Mapped, mapped_column, relationship
from sqlalchemy.sql.elements import ColumnClause

from server.core.database import Base, UTCDateTime, utcnow
from server.missions.models import Mission


class RunStatus(enum.StrEnum):
    active = "active"
    ended = "ended"
    taken_over = "taken_over"  # a teacher started a run on the same rover
    stopped = "stopped"  # a teacher's emergency stop


# "a run that drives its rover" in a statement: SQL text, never a bound parameter. The partial
# index below makes SQLite prepare a statement on `runs` again at every execution whose
# `status = ?` it cannot see the value of (measured: a run start's statement took 7 times
# as long with the status bound as with it written out).
IS_ACTIVE: ColumnClause[Any] = literal_column(f"'{RunStatus.active.name}'")


class Run(Base):
    __tablename__ = "runs"
    __table_args__ = (
        # one driving run per rover, enforced by the database too (two racing starts)
        Index(
            "uq_runs_active_rover",
            "rover_id",
            unique=True,
            sqlite_where=text("status = 'active'"),
            postgresql_where=text("status = 'active'"),
        ),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    mission_id: Mapped[int] = mapped_column(
        ForeignKey("missions.id", ondelete="CASCADE"), index=True
    )
    # the mission's rover when the run started (None for teamsim)
    rover_id: Mapped[int | None] = mapped_column(
        ForeignKey("rovers.id", ondelete="SET NULL"), nullable=True, index=True
    )
    # who started it: the driver
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), index=True)
    status: Mapped[RunStatus] = mapped_column(
        Enum(RunStatus, native_enum=False, length=16), default=RunStatus.active, index=True
    )
    started_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utcnow)
    ended_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime, nullable=True)

    mission: Mapped[Mission] = relationship(lazy="raise")

    @property
    def ws_path(self) -> str:
        return f"/ws/runs/{self.id}"


@dataclass(frozen=True, slots=True)
class StartedRun:
    """A run as its start has just written it, with the `Run` columns the answer and the
    link's hub read: a plain record, since an ORM `Run` that no session holds cost a start
    more to make than its INSERT."""

    id: int
    mission_id: int
    rover_id: int | None
    user_id: int
    started_at: dt.datetime
    status: RunStatus = RunStatus.active
    ended_at: dt.datetime | None = None
