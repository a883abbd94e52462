"""Password hashing parameters and the settings that refuse unsafe defaults."""

from __future__ import annotations

import pytest
from argon2 import extract_parameters
from argon2.low_level import Type
from pydantic import ValidationError

from server.admin import hasher_for
from server.core.security import token_digest
from server.core.settings import PLACEHOLDER_SECRET, Settings


def test_default_hash_is_argon2id_19mib_t2_p1() -> None:
    hasher = hasher_for(Settings(environment="development"))
    encoded = hasher.hash_sync("correct horse battery staple")
    params = extract_parameters(encoded)
    assert params.type is Type.ID
    assert params.memory_cost == 19 * 1024
    assert params.time_cost == 2
    assert params.parallelism == 1
    assert hasher.verify_sync(encoded, "correct horse battery staple")
    assert not hasher.verify_sync(encoded, "Correct horse battery staple")
    assert not hasher.verify_sync("not-a-hash", "anything")
    assert not hasher.verify_sync(None, "anything")


async def test_async_hashing_runs_off_the_loop_and_verifies() -> None:
    hasher = hasher_for(Settings(argon2_memory_kib=64, argon2_time_cost=1))
    encoded = await hasher.hash("pw-for-async")
    assert await hasher.verify(encoded, "pw-for-async")
    assert not await hasher.verify(encoded, "other")


def test_production_refuses_placeholder_secret() -> None:
    with pytest.raises(ValidationError, match="MARSYARD_SECRET_KEY"):
        Settings(environment="production")
    with pytest.raises(ValidationError, match="MARSYARD_SECRET_KEY"):
        Settings(environment="production", secret_key="short")
    ok = Settings(environment="production", secret_key="x" * 40)
    assert ok.secret_key.get_secret_value() != PLACEHOLDER_SECRET


def test_settings_from_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MARSYARD_DATABASE_URL", "postgresql+asyncpg://u@h/db")
    monkeypatch.setenv("MARSYARD_SESSION_IDLE_S", "600")
    settings = Settings()
    assert settings.resolved_database_url == "postgresql+asyncpg://u@h/db"
    assert settings.session_idle_s == 600
    monkeypatch.setenv("MARSYARD_SESSION_IDLE_S", "soon")
    with pytest.raises(ValidationError, match="session_idle_s"):
        Settings()


def test_tokens_are_stored_as_digests() -> None:
    assert token_digest("abc") == token_digest("abc")
    assert token_digest("abc") != token_digest("abd")
    assert len(token_digest("abc")) == 64
