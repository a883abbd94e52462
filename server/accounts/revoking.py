"""A commit that changes who a user is, or revokes one of their credentials, tells
`Revocations` (whose listeners, the open sockets, re-check their credential at once).

Recorded where the change is stored (`Database.on_commit`), so every path that changes a user
tells it, whether a router, the bulk import or a service, without a handler having to
remember. Requests need no telling: each one reads its credential and user afresh, in its own
session (`server.deps.get_principal`), so a change is refused or seen by the next request.
Changes made by another process (the command line, another server) reach this process's
sockets by their own re-check timers.
"""

from __future__ import annotations

from collections.abc import Iterable

from server.accounts.models import ApiToken, BrowserSession, User
from server.core.changes import ChangedRow
from server.core.database import Database
from server.core.revocations import Revocations

# what a credential rests on: a change to any of these may end what it allows
USER_KEYS = frozenset({"role", "is_active", "auth_version", "school_id"})
CREDENTIAL_KEYS = frozenset({"revoked_at", "expires_at", "auth_version", "user_id"})


def revoked_users(rows: Iterable[ChangedRow]) -> set[int]:
    """The ids of the users whose credentials `rows` may have changed or ended (a row just
    created ends nothing: nobody holds it yet)."""
    users: set[int] = set()
    for changed in rows:
        row = changed.row
        if isinstance(row, User) and (changed.deleted or changed.keys & USER_KEYS):
            users.add(row.id)
        elif isinstance(row, BrowserSession | ApiToken) and (
            changed.deleted or changed.keys & CREDENTIAL_KEYS
        ):
            users.add(row.user_id)
    return users


def watch_credentials(db: Database, revocations: Revocations) -> None:
    def on_commit(rows: list[ChangedRow]) -> None:
        for user_id in sorted(revoked_users(rows)):
            revocations.notify(user_id)

    db.on_commit(on_commit)
