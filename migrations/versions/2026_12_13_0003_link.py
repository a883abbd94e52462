"""link: the durable delay-line messages

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-13 10:45:36.644231
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

import server.core.database

revision: str = "0003"
down_revision: str | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "link_messages",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("run_id", sa.Integer(), nullable=False),
        sa.Column(
            "direction",
            sa.Enum("up", "down", name="direction", native_enum=False, length=8),
            nullable=False,
        ),
        sa.Column("seq", sa.Integer(), nullable=False),
        sa.Column("op", sa.String(length=32), nullable=False),
        sa.Column("topic", sa.String(length=256), nullable=False),
        sa.Column(
            "priority",
            sa.Enum("command", "event", "telemetry", name="priority", native_enum=False, length=16),
            nullable=False,
        ),
        sa.Column("client_id", sa.String(length=256), nullable=True),
        sa.Column("user_id", sa.Integer(), nullable=True),
        sa.Column("payload", sa.Text(), nullable=False),
        sa.Column("size_bytes", sa.Integer(), nullable=False),
        sa.Column(
            "status",
            sa.Enum(
                "queued",
                "delivered",
                "late",
                "expired",
                name="messagestatus",
                native_enum=False,
                length=16,
            ),
            nullable=False,
        ),
        sa.Column("bypass", sa.Boolean(), nullable=False),
        sa.Column("sent_at", server.core.database.UTCDateTime(timezone=True), nullable=False),
        sa.Column("departed_at", server.core.database.UTCDateTime(timezone=True), nullable=True),
        sa.Column("due_at", server.core.database.UTCDateTime(timezone=True), nullable=True),
        sa.Column("busy_until", server.core.database.UTCDateTime(timezone=True), nullable=True),
        sa.Column("expires_at", server.core.database.UTCDateTime(timezone=True), nullable=True),
        sa.Column("delivered_at", server.core.database.UTCDateTime(timezone=True), nullable=True),
        sa.Column("note", sa.String(length=200), nullable=False),
        sa.ForeignKeyConstraint(
            ["run_id"], ["runs.id"], name=op.f("fk_link_messages_run_id_runs"), ondelete="CASCADE"
        ),
        sa.ForeignKeyConstraint(
            ["user_id"],
            ["users.id"],
            name=op.f("fk_link_messages_user_id_users"),
            ondelete="SET NULL",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_link_messages")),
        sa.UniqueConstraint("run_id", "direction", "seq", name="uq_link_messages_run_id"),
    )
    with op.batch_alter_table("link_messages", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_link_messages_run_id"), ["run_id"], unique=False)
        batch_op.create_index("ix_link_messages_status_due_at", ["status", "due_at"], unique=False)
        batch_op.create_index(batch_op.f("ix_link_messages_user_id"), ["user_id"], unique=False)


def downgrade() -> None:
    with op.batch_alter_table("link_messages", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_link_messages_user_id"))
        batch_op.drop_index("ix_link_messages_status_due_at")
        batch_op.drop_index(batch_op.f("ix_link_messages_run_id"))

    op.drop_table("link_messages")
