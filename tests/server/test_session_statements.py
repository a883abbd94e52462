"""The sessions of `Database` (`KeptGreenletSession`): each statement the ORM way (`execute`,
`scalars`, `scalar`, `get`, `flush`, `run_sync`) on a greenlet kept for the next, with what
`AsyncSession` answers: rows, objects, errors, and a unit of work that still commits or rolls
back whole."""

from __future__ import annotations

import pytest
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from server.accounts.models import School
from server.core.database import Database
from server.core.unit_of_work import KeptGreenletSession


async def test_each_statement_answers_as_the_orm_does(units_db: Database) -> None:
    async with units_db.transaction() as session:
        assert isinstance(session, KeptGreenletSession)
        session.add_all([School(name="North"), School(name="South")])
        await session.flush()
        names = list(await session.scalars(select(School.name).order_by(School.name)))
        assert names == ["North", "South"]
        count = await session.scalar(select(func.count()).select_from(School))
        assert count == 2
        rows = (await session.execute(select(School.id, School.name).order_by(School.id))).all()
        north = await session.get(School, rows[0][0])
        assert north is not None and north.name == "North"
        assert north is await session.get(School, rows[0][0])  # (the identity map's own)

        def renamed(sync: Session, school_id: int) -> str:
            school = sync.get(School, school_id)
            assert school is not None
            school.name = "East"
            sync.flush()
            return school.name

        assert await session.run_sync(renamed, rows[1][0]) == "East"
    async with units_db.transaction() as session:  # committed, all of it
        assert list(await session.scalars(select(School.name).order_by(School.name))) == [
            "East",
            "North",
        ]


async def test_a_failing_flush_raises_and_its_unit_of_work_rolls_back_whole(
    units_db: Database,
) -> None:
    with pytest.raises(IntegrityError):
        async with units_db.transaction() as session:
            session.add(School(name="West"))
            await session.flush()
            session.add(School(name="West"))  # (names are unique)
            await session.flush()
    async with units_db.transaction() as session:
        assert await session.scalar(select(func.count()).select_from(School)) == 0
        session.add(School(name="West"))  # the next unit of work runs as well
    async with units_db.transaction() as session:
        assert await session.scalar(select(School.name)) == "West"
