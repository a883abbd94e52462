"""school domains: classes, yards, rovers, missions, runs

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-13 10:38:23.340700
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

import server.core.database

revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "yards",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=64), nullable=False),
        sa.Column("kind", sa.String(length=16), nullable=False),
        sa.Column("title", sa.String(length=200), nullable=False),
        sa.Column("school_id", sa.Integer(), nullable=True),
        sa.Column("document", sa.JSON(), nullable=False),
        sa.Column("created_at", server.core.database.UTCDateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["school_id"],
            ["schools.id"],
            name=op.f("fk_yards_school_id_schools"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_yards")),
        sa.UniqueConstraint("name", name=op.f("uq_yards_name")),
    )
    with op.batch_alter_table("yards", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_yards_school_id"), ["school_id"], unique=False)

    op.create_table(
        "classes",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("school_id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=200), nullable=False),
        sa.Column("created_by_id", sa.Integer(), nullable=True),
        sa.Column("created_at", server.core.database.UTCDateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["created_by_id"],
            ["users.id"],
            name=op.f("fk_classes_created_by_id_users"),
            ondelete="SET NULL",
        ),
        sa.ForeignKeyConstraint(
            ["school_id"], ["schools.id"], name=op.f("fk_classes_school_id_schools")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_classes")),
        sa.UniqueConstraint("school_id", "name", name="uq_classes_school_id_name"),
    )
    with op.batch_alter_table("classes", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_classes_school_id"), ["school_id"], unique=False)

    op.create_table(
        "rovers",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=64), nullable=False),
        sa.Column("yard_id", sa.Integer(), nullable=False),
        sa.Column("school_id", sa.Integer(), nullable=False),
        sa.Column("owner_id", sa.Integer(), nullable=True),
        sa.Column("token_hash", sa.String(length=64), nullable=False),
        sa.Column("created_at", server.core.database.UTCDateTime(timezone=True), nullable=False),
        sa.Column("last_seen_at", server.core.database.UTCDateTime(timezone=True), nullable=True),
        sa.ForeignKeyConstraint(
            ["owner_id"], ["users.id"], name=op.f("fk_rovers_owner_id_users"), ondelete="SET NULL"
        ),
        sa.ForeignKeyConstraint(
            ["school_id"], ["schools.id"], name=op.f("fk_rovers_school_id_schools")
        ),
        sa.ForeignKeyConstraint(["yard_id"], ["yards.id"], name=op.f("fk_rovers_yard_id_yards")),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_rovers")),
        sa.UniqueConstraint("school_id", "name", name="uq_rovers_school_id_name"),
        sa.UniqueConstraint("token_hash", name=op.f("uq_rovers_token_hash")),
    )
    with op.batch_alter_table("rovers", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_rovers_owner_id"), ["owner_id"], unique=False)
        batch_op.create_index(batch_op.f("ix_rovers_school_id"), ["school_id"], unique=False)
        batch_op.create_index(batch_op.f("ix_rovers_yard_id"), ["yard_id"], unique=False)

    op.create_table(
        "class_members",
        sa.Column("class_id", sa.Integer(), nullable=False),
        sa.Column("user_id", sa.Integer(), nullable=False),
        sa.Column("added_at", server.core.database.UTCDateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["class_id"],
            ["classes.id"],
            name=op.f("fk_class_members_class_id_classes"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["user_id"],
            ["users.id"],
            name=op.f("fk_class_members_user_id_users"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("class_id", "user_id", name=op.f("pk_class_members")),
    )
    with op.batch_alter_table("class_members", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_class_members_user_id"), ["user_id"], unique=False)

    op.create_table(
        "missions",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("school_id", sa.Integer(), nullable=False),
        sa.Column("created_by_id", sa.Integer(), nullable=True),
        sa.Column("title", sa.String(length=200), nullable=False),
        sa.Column("description", sa.Text(), nullable=False),
        sa.Column(
            "kind",
            sa.Enum(
                "teleop", "script", "teamsim", name="missionkind", native_enum=False, length=16
            ),
            nullable=False,
        ),
        sa.Column("yard_id", sa.Integer(), nullable=False),
        sa.Column("rover_id", sa.Integer(), nullable=True),
        sa.Column("uplink_delay_s", sa.Float(), nullable=False),
        sa.Column("downlink_delay_s", sa.Float(), nullable=False),
        sa.Column("windows", sa.JSON(), nullable=True),
        sa.Column("uplink_bandwidth_bps", sa.Float(), nullable=True),
        sa.Column("downlink_bandwidth_bps", sa.Float(), nullable=True),
        sa.Column("message_ttl_s", sa.Float(), nullable=True),
        sa.Column("params", sa.JSON(), nullable=False),
        sa.Column("created_at", server.core.database.UTCDateTime(timezone=True), nullable=False),
        sa.Column("updated_at", server.core.database.UTCDateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["created_by_id"],
            ["users.id"],
            name=op.f("fk_missions_created_by_id_users"),
            ondelete="SET NULL",
        ),
        sa.ForeignKeyConstraint(
            ["rover_id"],
            ["rovers.id"],
            name=op.f("fk_missions_rover_id_rovers"),
            ondelete="SET NULL",
        ),
        sa.ForeignKeyConstraint(
            ["school_id"], ["schools.id"], name=op.f("fk_missions_school_id_schools")
        ),
        sa.ForeignKeyConstraint(["yard_id"], ["yards.id"], name=op.f("fk_missions_yard_id_yards")),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_missions")),
    )
    with op.batch_alter_table("missions", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_missions_created_by_id"), ["created_by_id"], unique=False
        )
        batch_op.create_index(batch_op.f("ix_missions_rover_id"), ["rover_id"], unique=False)
        batch_op.create_index(batch_op.f("ix_missions_school_id"), ["school_id"], unique=False)
        batch_op.create_index(batch_op.f("ix_missions_yard_id"), ["yard_id"], unique=False)

    op.create_table(
        "mission_classes",
        sa.Column("mission_id", sa.Integer(), nullable=False),
        sa.Column("class_id", sa.Integer(), nullable=False),
        sa.Column("observer", sa.Boolean(), nullable=False),
        sa.ForeignKeyConstraint(
            ["class_id"],
            ["classes.id"],
            name=op.f("fk_mission_classes_class_id_classes"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["mission_id"],
            ["missions.id"],
            name=op.f("fk_mission_classes_mission_id_missions"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("mission_id", "class_id", name=op.f("pk_mission_classes")),
    )
    with op.batch_alter_table("mission_classes", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_mission_classes_class_id"), ["class_id"], unique=False)

    op.create_table(
        "runs",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("mission_id", sa.Integer(), nullable=False),
        sa.Column("rover_id", sa.Integer(), nullable=True),
        sa.Column("user_id", sa.Integer(), nullable=False),
        sa.Column(
            "status",
            sa.Enum(
                "active",
                "ended",
                "taken_over",
                "stopped",
                name="runstatus",
                native_enum=False,
                length=16,
            ),
            nullable=False,
        ),
        sa.Column("started_at", server.core.database.UTCDateTime(timezone=True), nullable=False),
        sa.Column("ended_at", server.core.database.UTCDateTime(timezone=True), nullable=True),
        sa.ForeignKeyConstraint(
            ["mission_id"],
            ["missions.id"],
            name=op.f("fk_runs_mission_id_missions"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["rover_id"], ["rovers.id"], name=op.f("fk_runs_rover_id_rovers"), ondelete="SET NULL"
        ),
        sa.ForeignKeyConstraint(
            ["user_id"], ["users.id"], name=op.f("fk_runs_user_id_users"), ondelete="CASCADE"
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_runs")),
    )
    with op.batch_alter_table("runs", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_runs_mission_id"), ["mission_id"], unique=False)
        batch_op.create_index(batch_op.f("ix_runs_rover_id"), ["rover_id"], unique=False)
        batch_op.create_index(batch_op.f("ix_runs_status"), ["status"], unique=False)
        batch_op.create_index(batch_op.f("ix_runs_user_id"), ["user_id"], unique=False)
        batch_op.create_index(
            "uq_runs_active_rover",
            ["rover_id"],
            unique=True,
            sqlite_where=sa.text("status = 'active'"),
            postgresql_where=sa.text("status = 'active'"),
        )


def downgrade() -> None:
    with op.batch_alter_table("runs", schema=None) as batch_op:
        batch_op.drop_index(
            "uq_runs_active_rover",
            sqlite_where=sa.text("status = 'active'"),
            postgresql_where=sa.text("status = 'active'"),
        )
        batch_op.drop_index(batch_op.f("ix_runs_user_id"))
        batch_op.drop_index(batch_op.f("ix_runs_status"))
        batch_op.drop_index(batch_op.f("ix_runs_rover_id"))
        batch_op.drop_index(batch_op.f("ix_runs_mission_id"))

    op.drop_table("runs")
    with op.batch_alter_table("mission_classes", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_mission_classes_class_id"))

    op.drop_table("mission_classes")
    with op.batch_alter_table("missions", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_missions_yard_id"))
        batch_op.drop_index(batch_op.f("ix_missions_school_id"))
        batch_op.drop_index(batch_op.f("ix_missions_rover_id"))
        batch_op.drop_index(batch_op.f("ix_missions_created_by_id"))

    op.drop_table("missions")
    with op.batch_alter_table("class_members", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_class_members_user_id"))

    op.drop_table("class_members")
    with op.batch_alter_table("rovers", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_rovers_yard_id"))
        batch_op.drop_index(batch_op.f("ix_rovers_school_id"))
        batch_op.drop_index(batch_op.f("ix_rovers_owner_id"))

    op.drop_table("rovers")
    with op.batch_alter_table("classes", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_classes_school_id"))

    op.drop_table("classes")
    with op.batch_alter_table("yards", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_yards_school_id"))

    op.drop_table("yards")
