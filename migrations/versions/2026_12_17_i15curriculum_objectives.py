"""objectives: mission objectives and templates, and the pose samples of runs

Revision ID: i15curriculum
Revises: 0003
Create Date: 2026-12-17 03:00:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "i15curriculum"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("missions") as batch:
        batch.add_column(sa.Column("objectives", sa.JSON(), nullable=False, server_default="[]"))
        batch.add_column(sa.Column("template", sa.String(length=64), nullable=True))
    op.create_table(
        "run_poses",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("run_id", sa.Integer(), nullable=False),
        sa.Column("t", sa.Float(), nullable=False),
        sa.Column("source", sa.String(length=8), nullable=False),
        sa.Column("x", sa.Float(), nullable=False),
        sa.Column("y", sa.Float(), nullable=False),
        sa.Column("theta", sa.Float(), nullable=False),
        sa.Column("sigma_xy", sa.Float(), nullable=False),
        sa.Column("sigma_theta", sa.Float(), nullable=False),
        sa.ForeignKeyConstraint(
            ["run_id"], ["runs.id"], name=op.f("fk_run_poses_run_id_runs"), ondelete="CASCADE"
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_run_poses")),
    )
    op.create_index("ix_run_poses_run_id_t", "run_poses", ["run_id", "t"], unique=False)


def downgrade() -> None:
    op.drop_index("ix_run_poses_run_id_t", table_name="run_poses")
    op.drop_table("run_poses")
    with op.batch_alter_table("missions") as batch:
        batch.drop_column("template")
        batch.drop_column("objectives")
