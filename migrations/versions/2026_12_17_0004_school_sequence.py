"""schools: the id sequence follows the rows, on PostgreSQL

Databases migrated before 0001 let the sequence number the first school had school 1 inserted
with an explicit id, which PostgreSQL's sequence never saw: the next school created asked it
for 1 and failed with a duplicate key. This moves the sequence past the largest id. SQLite
numbers from the rows themselves and needs nothing.

Revision ID: 0004
Revises: i15curriculum
Create Date: 2026-12-17 10:00:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004"
down_revision: str | None = "i15curriculum"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    if op.get_bind().dialect.name != "postgresql":
        return
    op.execute(
        sa.text(
            "SELECT setval(pg_get_serial_sequence('schools', 'id'),"
            " (SELECT COALESCE(MAX(id), 1) FROM schools))"
        )
    )


def downgrade() -> None:
    """Nothing to undo: a sequence past the largest id is right for every revision."""
