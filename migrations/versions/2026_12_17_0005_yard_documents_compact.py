"""yards: every document stored as compact JSON, as orjson writes it

The yards list answers each map with its document's stored text as it is (no parse, no
second writing), which is the schema's JSON only if the text is JSON as orjson writes it.
Every write since the engine's JSON serializer became orjson stores that; a row stored
before (Python's `json`, a space after each `:` and `,`) is rewritten here. The content is
unchanged, so nothing is undone.

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-17 23:50:00
"""

from collections.abc import Sequence

import orjson
import sqlalchemy as sa
from alembic import op

revision: str = "0005"
down_revision: str | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    bind = op.get_bind()
    stored = bind.execute(sa.text("SELECT id, CAST(document AS TEXT) FROM yards")).all()
    # (SQLite keeps JSON as text; PostgreSQL takes text into a json column by a cast)
    value = "CAST(:document AS JSON)" if bind.dialect.name == "postgresql" else ":document"
    update = sa.text(f"UPDATE yards SET document = {value} WHERE id = :id")
    for yard_id, text in stored:
        compact = orjson.dumps(orjson.loads(text)).decode()
        if compact != text:
            bind.execute(update, {"document": compact, "id": yard_id})


def downgrade() -> None:
    """Nothing to undo: the same documents, written compactly, suit every revision."""
