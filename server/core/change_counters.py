"""Counters the database ticks itself, by triggers, when the rows a cache rests on change.

A cache in one process cannot see a change made by the command line or by another server
process: neither reaches its session hooks (`server.core.changes`), and on the embedded
default the command line reaches no bus. The database sees every change, so a trigger on
each watched table ticks a named counter (migration 0009 makes them), and a reader compares
the counter with the one its cache was filled at: one small read instead of the rows.

A database whose tables were made without the migrations (`Base.metadata.create_all`) has
the table but no counter rows: nothing of theirs may be kept.
"""

from __future__ import annotations

from sqlalchemy import BigInteger, String, select
from sqlalchemy.ext.asyncio import AsyncSession
from sqlalchemy.orm import Mapped, mapped_column

from server.core.database import Base
from server.core.unit_of_work import has_written, read_values

CREDENTIALS = "credentials"  # users, bearer tokens, browser sessions (see migration 0009)
MISSIONS = "missions"  # missions, their class links, their rovers' names
MEMBERS = "members"  # class memberships, and the members' names and roles

Counters = dict[str, int]
_READ_KEY = "marsyard.change_counters"  # a unit of work's info: its reading of the counters


class ChangeCounter(Base):
    __tablename__ = "change_counters"

    name: Mapped[str] = mapped_column(String(32), primary_key=True)
    counter: Mapped[int] = mapped_column(BigInteger)


_COUNTERS = select(ChangeCounter.name, ChangeCounter.counter)


async def read_counters(session: AsyncSession) -> Counters | None:
    """Every counter as `session`'s unit of work sees them, read once a unit (one statement
    for all its readers). None once the unit has written anything: it may have ticked a
    counter, and its own rows are not yet anyone's to keep."""
    if has_written(session):
        return None
    info = session.info
    counters: Counters | None = info.get(_READ_KEY)
    if counters is None:
        counters = info[_READ_KEY] = dict(await read_values(session, _COUNTERS))
    return counters
