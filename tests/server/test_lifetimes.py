"""Cached entries stored together go stale at different times, never later than their
lifetime, and expire at twice it."""

from __future__ import annotations

from server.core.lifetimes import STAGGER, Lifetime


def test_a_lifetime_is_cut_short_by_at_most_a_fifth() -> None:
    for _ in range(1000):
        lifetime = Lifetime.starting(100.0, 10.0)
        assert 100.0 + 10.0 * (1 - STAGGER) <= lifetime.stale_at <= 110.0
        assert lifetime.expires_at == 120.0


def test_entries_stored_at_once_are_not_all_refreshed_at_once() -> None:
    stale_at = sorted(Lifetime.starting(0.0, 5.0).stale_at for _ in range(50))
    # spread over the last fifth of the lifetime (one second of five), not bunched in it
    assert stale_at[-1] - stale_at[0] > 0.5
    assert len(set(stale_at)) == 50
