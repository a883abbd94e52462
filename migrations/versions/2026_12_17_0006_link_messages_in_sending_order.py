"""link_messages: an index of each run's messages in sending order

The messages list of a run reads a page in sending order (`sent_at`, then `id`). With only
an index on `run_id`, each page sorted all of the run's messages first, and a run page
polls its newest page, which for a long run is full and far from the start. The index on
(run_id, sent_at, id) gives the rows in that order; it also serves every lookup by run
alone, so it replaces the index on `run_id` (a write keeps as many indexes to update).

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-17 23:50:00
"""

from collections.abc import Sequence

from alembic import op

revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_index("ix_link_messages_run_id_sent_at", "link_messages", ["run_id", "sent_at", "id"])
    op.drop_index("ix_link_messages_run_id", table_name="link_messages")


def downgrade() -> None:
    op.create_index("ix_link_messages_run_id", "link_messages", ["run_id"])
    op.drop_index("ix_link_messages_run_id_sent_at", table_name="link_messages")
