"""How long a cached entry is served as it is: its lifetime, cut short by up to a fifth at
random, so that entries stored together (a class logging in at once) are not all refreshed
together, every lifetime, in one burst of reads that holds up everything else."""

from __future__ import annotations

import random
from dataclasses import dataclass

STAGGER = 0.2


@dataclass(frozen=True, slots=True)
class Lifetime:
    """Monotonic times: served as it is until `stale_at`; past it, served while a read
    refreshes it; past `expires_at` (twice the lifetime), not served at all."""

    stale_at: float
    expires_at: float

    @classmethod
    def starting(cls, now: float, ttl_s: float) -> Lifetime:
        return cls(now + ttl_s * (1 - STAGGER * random.random()), now + 2 * ttl_s)
