"""mission_classes: an index of a class's missions by whether the class only observes them

Who sees a run (the runs list, a run's messages) or a mission asks which missions the asker's
classes observe: the links of those classes with `observer` true. With an index on
`class_id` alone, SQLite read every link of each class from the table to test `observer`
(90 links for a class with 90 missions, on every read by one of its students, even when
none of them is an observer link). The index on (class_id, observer, mission_id) answers
that from the index alone, and the links of a class whatever their kind too, so it replaces
the index on `class_id` (a write keeps as many indexes to update).

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-18 12:00:00
"""

from collections.abc import Sequence

from alembic import op

revision: str = "0008"
down_revision: str | None = "0007"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_index(
        "ix_mission_classes_class_id_observer",
        "mission_classes",
        ["class_id", "observer", "mission_id"],
    )
    op.drop_index("ix_mission_classes_class_id", table_name="mission_classes")


def downgrade() -> None:
    op.create_index("ix_mission_classes_class_id", "mission_classes", ["class_id"])
    op.drop_index("ix_mission_classes_class_id_observer", table_name="mission_classes")
