"""The change counters the read cache rests on (migration 0009): the database's triggers tick
them for every write that changes what a kept row answers, whoever writes (here: a plain
sqlite3 connection, as another process), and for no write that does not (a session's or a
rover's last-seen time, a new row) so that busy rows do not empty the cache."""

from __future__ import annotations

import shutil
import sqlite3
from contextlib import closing
from pathlib import Path

import pytest

from tests.server.domains.conftest import WorldTemplate

NOW = "2026-12-19 10:00:00.000000"
LATER = "2026-12-20 10:00:00.000000"
# (the write, its parameters' names in the world, the counters it ticks)
WRITES = [
    ("UPDATE users SET display_name = 'Ada' WHERE id = :student", {"credentials", "members"}),
    ("UPDATE users SET role = 'observer' WHERE id = :student", {"credentials", "members"}),
    ("UPDATE users SET is_active = 0 WHERE id = :student", {"credentials"}),
    ("UPDATE api_tokens SET revoked_at = :now WHERE user_id = :student", {"credentials"}),
    ("DELETE FROM api_tokens WHERE user_id = :student", {"credentials"}),
    ("UPDATE browser_sessions SET revoked_at = :now", {"credentials"}),
    ("UPDATE browser_sessions SET auth_version = auth_version + 1", {"credentials"}),
    ("DELETE FROM browser_sessions", {"credentials"}),
    ("UPDATE browser_sessions SET last_seen_at = :later", set()),
    (
        "INSERT INTO api_tokens (token_hash, user_id, auth_version, created_at, expires_at) "
        "VALUES ('new', :student, 1, :now, :later)",
        set(),
    ),
    ("UPDATE missions SET title = 'Renamed' WHERE id = :M2", {"missions"}),
    ("DELETE FROM missions WHERE id = :M_idle", {"missions"}),
    (
        "INSERT INTO mission_classes (mission_id, class_id, observer) VALUES (:M_idle, :B, 0)",
        {"missions"},
    ),
    ("UPDATE mission_classes SET observer = 1 WHERE mission_id = :M_idle", {"missions"}),
    ("DELETE FROM mission_classes WHERE mission_id = :M_idle", {"missions"}),
    ("UPDATE rovers SET name = 'Renamed' WHERE id = :R2", {"missions"}),
    ("UPDATE rovers SET last_seen_at = :now WHERE id = :R2", set()),
    # the foreign keys' own actions: the owner's mission loses its maker (SET NULL), the
    # class's links go with it (CASCADE)
    ("DELETE FROM users WHERE id = :owner", {"credentials", "missions", "members"}),
    ("DELETE FROM classes WHERE id = :B", {"missions", "members"}),
    ("DELETE FROM class_members WHERE user_id = :student2", {"members"}),
    ("UPDATE class_members SET added_at = :now WHERE user_id = :student2", {"members"}),
    ("INSERT INTO class_members (class_id, user_id, added_at) VALUES (:B, :student, :now)", set()),
]


@pytest.fixture
def world_file(world_template: WorldTemplate, tmp_path: Path) -> Path:
    path = tmp_path / "world.db"
    shutil.copy(world_template.database, path)
    with closing(sqlite3.connect(path)) as connection, connection:
        connection.execute(  # a browser session for the student, as a login makes one
            "INSERT INTO browser_sessions (token_hash, user_id, csrf_token, auth_version, "
            "created_at, last_seen_at) SELECT 'cookie', id, 'csrf', auth_version, ?, ? "
            "FROM users WHERE id = ?",
            (NOW, NOW, world_template.world.ids["student"]),
        )
    return path


def _counters(connection: sqlite3.Connection) -> dict[str, int]:
    return dict(connection.execute("SELECT name, counter FROM change_counters").fetchall())


@pytest.mark.parametrize(("sql", "ticks"), WRITES, ids=[sql[:60] for sql, _ in WRITES])
def test_a_write_ticks_the_counters_of_what_it_changes_and_no_other(
    world_file: Path, world_template: WorldTemplate, sql: str, ticks: set[str]
) -> None:
    params = dict(world_template.world.ids) | {"now": NOW, "later": LATER}
    with closing(sqlite3.connect(world_file)) as connection:
        connection.execute("PRAGMA foreign_keys = ON")
        before = _counters(connection)
        assert set(before) == {"credentials", "missions", "members"}
        with connection:
            changed = connection.execute(sql, params).rowcount
        assert changed > 0, sql  # (the write did change rows of the world)
        after = _counters(connection)
    assert {name for name in after if after[name] != before[name]} == ticks
