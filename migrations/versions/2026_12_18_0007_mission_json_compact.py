"""missions: every `params` and `objectives` stored as compact JSON, as orjson writes it

The missions list answers each mission's params and objectives with their stored text as it
is (no parse, no second writing), which is the schema's JSON only if the text is JSON as
orjson writes it. Every write since the engine's JSON serializer became orjson stores that;
a row stored before (Python's `json`, a space after each `:` and `,`) is rewritten here, as
0005 did for the yards' documents. The content is unchanged, so nothing is undone.

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-18 06:00:00
"""

from collections.abc import Sequence

import orjson
import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

COLUMNS = ("params", "objectives")


def upgrade() -> None:
    bind = op.get_bind()
    # (SQLite keeps JSON as text; PostgreSQL takes text into a json column by a cast)
    cast = "CAST(:{0} AS JSON)" if bind.dialect.name == "postgresql" else ":{0}"
    for column in COLUMNS:
        stored = bind.execute(sa.text(f"SELECT id, CAST({column} AS TEXT) FROM missions")).all()
        update = sa.text(f"UPDATE missions SET {column} = {cast.format(column)} WHERE id = :id")
        for mission_id, text in stored:
            compact = orjson.dumps(orjson.loads(text)).decode()
            if compact != text:
                bind.execute(update, {column: compact, "id": mission_id})


def downgrade() -> None:
    """Nothing to undo: the same values, written compactly, suit every revision."""
