"""change_counters: counters the database itself ticks when cached rows change

A server keeps rows it has read (`server.core.read_cache`: the credentials it found valid,
the missions as lists show them), and every request asks whether any of them changed since,
by whichever path: a router, the command line, another server process. Only the database
sees all of those, so triggers do the counting, one counter a kind of row:

- `credentials`: every update or deletion of a user or a bearer token, and of a browser
  session's fields other than its last-seen time (written every 30 s of use; it decides
  nothing a cached credential answers);
- `missions`: every update or deletion of a mission, every change to a mission's class
  links, and a rover's new name (a listed mission shows it);
- `members`: every update or deletion of a class membership, and a user's new name, display
  name or role, or their deletion (a class's member list shows them).

An insertion of a user, a token, a session, a mission or a membership needs no tick: a new
row is in no one's cache. The database's own foreign-key actions (a user's deletion nulling
the missions it made) fire the triggers of the rows they change, on SQLite and PostgreSQL
alike.

Revision ID: 0009
Revises: 0008
Create Date: 2026-12-19 09:00:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0009"
down_revision: str | None = "0008"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

COUNTERS = ("credentials", "missions", "members")
# (counter, table, its events that tick: an update of every column, or of those listed)
WATCHED = (
    ("credentials", "users", ("UPDATE", "DELETE")),
    ("credentials", "api_tokens", ("UPDATE", "DELETE")),
    (
        "credentials",
        "browser_sessions",
        (
            "UPDATE OF token_hash, user_id, csrf_token, auth_version, created_at, revoked_at",
            "DELETE",
        ),
    ),
    ("missions", "missions", ("UPDATE", "DELETE")),
    ("missions", "mission_classes", ("INSERT", "UPDATE", "DELETE")),
    ("missions", "rovers", ("UPDATE OF name",)),
    ("members", "class_members", ("UPDATE", "DELETE")),
    ("members", "users", ("UPDATE OF username, display_name, role", "DELETE")),
)


def _tick(counter: str) -> str:
    return f"UPDATE change_counters SET counter = counter + 1 WHERE name = '{counter}'"


def _trigger(counter: str, table: str, event: str) -> str:
    return f"{table}_{counter}_{event.split()[0].lower()}"


def upgrade() -> None:
    op.create_table(
        "change_counters",
        sa.Column("name", sa.String(32), primary_key=True),
        sa.Column("counter", sa.BigInteger(), nullable=False),
    )
    for counter in COUNTERS:
        op.execute(f"INSERT INTO change_counters (name, counter) VALUES ('{counter}', 0)")
    postgres = op.get_bind().dialect.name == "postgresql"
    if postgres:
        for counter in COUNTERS:
            op.execute(
                f"CREATE FUNCTION marsyard_{counter}_changed() RETURNS trigger "
                f"LANGUAGE plpgsql AS $$ BEGIN {_tick(counter)}; RETURN NULL; END $$"
            )
    for counter, table, events in WATCHED:
        for event in events:
            name = _trigger(counter, table, event)
            if postgres:  # once a statement, not a row: a bulk update ticks once
                op.execute(
                    f"CREATE TRIGGER {name} AFTER {event} ON {table} "
                    f"FOR EACH STATEMENT EXECUTE FUNCTION marsyard_{counter}_changed()"
                )
            else:
                op.execute(
                    f"CREATE TRIGGER {name} AFTER {event} ON {table} BEGIN {_tick(counter)}; END"
                )


def downgrade() -> None:
    postgres = op.get_bind().dialect.name == "postgresql"
    for counter, table, events in WATCHED:
        for event in events:
            name = _trigger(counter, table, event)
            op.execute(f"DROP TRIGGER {name} ON {table}" if postgres else f"DROP TRIGGER {name}")
    if postgres:
        for counter in COUNTERS:
            op.execute(f"DROP FUNCTION marsyard_{counter}_changed()")
    op.drop_table("change_counters")
