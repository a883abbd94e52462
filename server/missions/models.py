"""Missions: a yard, a rover, the link's delays and windows, and the classes that take part."""

from __future__ import annotations

import datetime as dt
import enum
from typing import Any

from sqlalchemy import JSON, Boolean, Enum, Float, ForeignKey, Index, String, Text
from sqlalchemy.orm import Mapped, mapped_column, relationship

from server.core.database import Base, UTCDateTime, utcnow


class MissionKind(enum.StrEnum):
    teleop = "teleop"
    script = "script"
    teamsim = "teamsim"


class Mission(Base):
    __tablename__ = "missions"

    id: Mapped[int] = mapped_column(primary_key=True)
    school_id: Mapped[int] = mapped_column(ForeignKey("schools.id"), index=True)
    created_by_id: Mapped[int | None] = mapped_column(
        ForeignKey("users.id", ondelete="SET NULL"), nullable=True, index=True
    )
    title: Mapped[str] = mapped_column(String(200))
    description: Mapped[str] = mapped_column(Text, default="")
    kind: Mapped[MissionKind] = mapped_column(Enum(MissionKind, native_enum=False, length=16))
    yard_id: Mapped[int] = mapped_column(ForeignKey("yards.id"), index=True)
    # None only for teamsim; a deleted rover leaves its missions without one
    rover_id: Mapped[int | None] = mapped_column(
        ForeignKey("rovers.id", ondelete="SET NULL"), nullable=True, index=True
    )
    # one-way delays [s], 0..86400
    uplink_delay_s: Mapped[float] = mapped_column(Float)
    downlink_delay_s: Mapped[float] = mapped_column(Float)
    # {"up": W | None, "down": W | None}; None: always open (see missions.windows)
    windows: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    uplink_bandwidth_bps: Mapped[float | None] = mapped_column(Float, nullable=True)
    downlink_bandwidth_bps: Mapped[float | None] = mapped_column(Float, nullable=True)
    message_ttl_s: Mapped[float | None] = mapped_column(Float, nullable=True)
    params: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    # what the server checks of each run (server.objectives.language), as JSON objects
    objectives: Mapped[list[dict[str, Any]]] = mapped_column(JSON, default=list)
    # the shipped template it was made from (server.objectives.templates), if any
    template: Mapped[str | None] = mapped_column(String(64), nullable=True)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utcnow)
    updated_at: Mapped[dt.datetime] = mapped_column(UTCDateTime, default=utcnow, onupdate=utcnow)

    class_links: Mapped[list[MissionClass]] = relationship(
        lazy="raise", cascade="all, delete-orphan", passive_deletes=True
    )

    @property
    def class_ids(self) -> list[int]:
        return sorted(link.class_id for link in self.class_links if not link.observer)

    @property
    def observer_class_ids(self) -> list[int]:
        return sorted(link.class_id for link in self.class_links if link.observer)


# a mission's link parameters as columns, in the order of `LinkParameters` (what the link
# reads of a run's mission with the run's own row)
LINK_COLUMNS = (
    Mission.uplink_delay_s,
    Mission.downlink_delay_s,
    Mission.windows,
    Mission.uplink_bandwidth_bps,
    Mission.downlink_bandwidth_bps,
    Mission.message_ttl_s,
)


class MissionClass(Base):
    """A class assigned to a mission: its members drive, or only watch when `observer`."""

    __tablename__ = "mission_classes"
    __table_args__ = (
        # a class's missions, observer links apart, read from the index alone: who sees a
        # run or a mission asks for the missions of the asker's classes (observer ones, for
        # most askers), on every list of runs, messages and missions
        Index("ix_mission_classes_class_id_observer", "class_id", "observer", "mission_id"),
    )

    mission_id: Mapped[int] = mapped_column(
        ForeignKey("missions.id", ondelete="CASCADE"), primary_key=True
    )
    class_id: Mapped[int] = mapped_column(
        ForeignKey("classes.id", ondelete="CASCADE"), primary_key=True
    )
    observer: Mapped[bool] = mapped_column(Boolean, default=False)
