"""The durable delay lines: one row per command or event that crossed (or is crossing) a link.

Telemetry and camera frames pass the same lines in memory only (they may be thinned). Every
time is absolute, so a restart resumes from the table alone: `queued` rows are re-scheduled at
their `due_at`, and those overdue are delivered at once and marked `late`.
"""

from __future__ import annotations

import datetime as dt
import enum

from sqlalchemy import Boolean, Enum, ForeignKey, Index, Integer, String, Text, UniqueConstraint
from sqlalchemy.orm import Mapped, mapped_column

from server.core.database import Base, UTCDateTime
from server.link.topics import Direction, Priority


class MessageStatus(enum.StrEnum):
    queued = "queued"  # on the line, or due and waiting for its receiver (store and forward)
    delivered = "delivered"
    late = "late"  # delivered, but later than due (the server was down, the receiver away)
    expired = "expired"  # could not arrive within its time-to-live (reported to the sender)


class LinkMessage(Base):
    __tablename__ = "link_messages"
    __table_args__ = (
        UniqueConstraint("run_id", "direction", "seq", name="uq_link_messages_run_id"),
        Index("ix_link_messages_status_due_at", "status", "due_at"),
        # a run's messages in sending order (the messages list reads its pages in this
        # order, never sorting the run's rows); it serves lookups by run alone too
        Index("ix_link_messages_run_id_sent_at", "run_id", "sent_at", "id"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"))
    direction: Mapped[Direction] = mapped_column(Enum(Direction, native_enum=False, length=8))
    # 1, 2, 3, ... per run and direction: the order of the line
    seq: Mapped[int] = mapped_column(Integer)
    op: Mapped[str] = mapped_column(String(32))
    # a topic, or a service name for call_service / service_response
    topic: Mapped[str] = mapped_column(String(256))
    priority: Mapped[Priority] = mapped_column(Enum(Priority, native_enum=False, length=16))
    # the id the sender gave the frame (echoed in status replies), and who sent it
    client_id: Mapped[str | None] = mapped_column(String(256), nullable=True)
    user_id: Mapped[int | None] = mapped_column(
        ForeignKey("users.id", ondelete="SET NULL"), nullable=True, index=True
    )
    # the rosbridge frame the receiver gets, as JSON text
    payload: Mapped[str] = mapped_column(Text)
    size_bytes: Mapped[int] = mapped_column(Integer)
    status: Mapped[MessageStatus] = mapped_column(
        Enum(MessageStatus, native_enum=False, length=16), default=MessageStatus.queued
    )
    # the teacher's emergency stop: no delay, no window
    bypass: Mapped[bool] = mapped_column(Boolean, default=False)
    sent_at: Mapped[dt.datetime] = mapped_column(UTCDateTime)
    departed_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime, nullable=True)
    due_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime, nullable=True)
    # the line is busy sending this message until then (bandwidth), for restarts
    busy_until: Mapped[dt.datetime | None] = mapped_column(UTCDateTime, nullable=True)
    expires_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime, nullable=True)
    delivered_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime, nullable=True)
    note: Mapped[str] = mapped_column(String(200), default="")
