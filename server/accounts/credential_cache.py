"""Recently resolved credentials, so that a read need not look its caller up again.

Every request names its caller by a token or cookie; resolving it is a database query, the
dearest part of a small request. For reads (GET, HEAD) this cache answers instead, and only
while `Revocations` says the user has not changed since the rows were read: every change to a
user's credentials in this process (logout, role, password, deactivation, deletion) notifies
it after its commit and before its response, so this process never serves a read on
credentials it has revoked. Changes made elsewhere (another server, the command line) show
within `ttl_s` (see `server.core.lifetimes`), or twice that while the entry is being
refreshed. Requests that change state always read the rows afresh.

Entries hold the rows' column values; each hit builds its own detached ORM objects, so no two
requests share an instance.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Any, TypeVar

from sqlalchemy import inspect
from sqlalchemy.orm import make_transient_to_detached
from sqlalchemy.orm.attributes import instance_state
from sqlalchemy.orm.instrumentation import manager_of_class

from server.accounts.models import ApiToken, BrowserSession, User
from server.core.bounded import BoundedDict
from server.core.database import Base
from server.core.errors import AppError
from server.core.lifetimes import Lifetime
from server.core.revocations import Revocations
from server.core.single_flight import SingleFlight

Credential = BrowserSession | ApiToken
log = logging.getLogger(__name__)
ModelT = TypeVar("ModelT", bound=Base)


def _columns(row: Base) -> dict[str, Any]:
    return {attr.key: getattr(row, attr.key) for attr in inspect(type(row)).column_attrs}


def _detached(model: type[ModelT], values: dict[str, Any]) -> ModelT:
    """A detached object with `values` as loaded state, as a query would have left it: no
    constructor, no change history (a third of the cost of `model(**values)`)."""
    row: ModelT = manager_of_class(model).new_instance()
    instance_state(row).dict.update(values)
    make_transient_to_detached(row)
    return row


@dataclass(frozen=True, slots=True)
class _Entry:
    user: dict[str, Any]
    credential: dict[str, Any]
    kind: type[BrowserSession] | type[ApiToken]
    mark: int  # Revocations.mark() taken before the rows were read
    lifetime: Lifetime


class CredentialCache:
    def __init__(self, revocations: Revocations, ttl_s: float, max_entries: int = 10_000) -> None:
        self._revocations = revocations
        self._ttl_s = ttl_s
        self._entries: BoundedDict[str, _Entry] = BoundedDict(max_entries)
        self._flights: SingleFlight[tuple[User, Any]] = SingleFlight()

    @property
    def enabled(self) -> bool:
        return self._ttl_s > 0

    def mark(self) -> int:
        """Take before reading the rows that `put` will store."""
        return self._revocations.mark()

    async def lookup(
        self,
        digest: str,
        kind: type[ModelT],
        holds: Callable[[User, ModelT], bool],
        read: Callable[[], Awaitable[tuple[User, ModelT]]],
    ) -> tuple[User, ModelT]:
        """The user and credential stored under `digest`, as fresh detached objects, while
        they hold; else `read()`, shared by the requests that miss at once unless a credential
        changed since that read began. An entry past its lifetime is still answered with
        while a read refreshes it behind the request; one past twice that is not."""
        found = self.lookup_cached(digest, kind, holds, read)
        if found is None:
            found = await self._flights.run((digest, self.mark()), read)
        return found[0], found[1]

    def lookup_cached(
        self,
        digest: str,
        kind: type[ModelT],
        holds: Callable[[User, ModelT], bool],
        read: Callable[[], Awaitable[tuple[User, ModelT]]],
    ) -> tuple[User, ModelT] | None:
        """`lookup` from the cache alone: what it would answer without waiting (refreshing
        an entry past its lifetime behind the caller), else None."""
        cached = self._cached(digest, kind)
        if cached is None:
            return None
        user, credential, stale = cached
        if not holds(user, credential):
            return None
        if stale:
            self._flights.start((digest, self.mark()), lambda: self._refresh(digest, read))
        return user, credential

    def _cached(self, digest: str, kind: type[ModelT]) -> tuple[User, ModelT, bool] | None:
        entry = self._entries.get(digest)
        if entry is None or entry.kind is not kind:
            return None
        now = time.monotonic()
        if now > entry.lifetime.expires_at or self._revocations.changed_since(
            entry.user["id"], entry.mark
        ):
            del self._entries[digest]
            return None
        user, credential = _detached(User, entry.user), _detached(kind, entry.credential)
        return user, credential, now > entry.lifetime.stale_at

    async def _refresh(
        self, digest: str, read: Callable[[], Awaitable[tuple[User, ModelT]]]
    ) -> tuple[User, ModelT]:
        try:
            return await read()
        except Exception as exc:
            self._entries.pop(digest, None)  # revoked elsewhere, or the database failed
            if not isinstance(exc, AppError):
                log.warning("refreshing a cached credential failed", exc_info=True)
            raise

    def put(self, digest: str, user: User, credential: Credential, mark: int) -> None:
        if not self.enabled or self._revocations.changed_since(user.id, mark):
            return
        self._entries.store(
            digest,
            _Entry(
                _columns(user),
                _columns(credential),
                type(credential),
                mark,
                Lifetime.starting(time.monotonic(), self._ttl_s),
            ),
        )

    def clear(self) -> None:
        self._entries.clear()

    async def aclose(self) -> None:
        """Stops the reads still going (refreshes behind requests): the app is stopping."""
        await self._flights.aclose()

    def __len__(self) -> int:
        return len(self._entries)
