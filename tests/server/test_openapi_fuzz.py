"""schemathesis against the app's own OpenAPI document, over a real server on loopback.

Every operation is called with generated input, valid and invalid, as an admin: the server
never answers 5xx, and what it answers matches the documented schema and content type.
"""

from __future__ import annotations

import asyncio
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis.checks import (
    content_type_conformance,
    not_a_server_error,
    response_schema_conformance,
)

from server.accounts.models import Role
from server.accounts.schemas import UserCreate
from server.accounts.service import create_user, issue_api_token
from server.admin import hasher_for
from server.app import create_app
from server.core.database import Database
from server.core.settings import Settings
from tests.server.conftest import make_settings
from tests.server.live import live_server


async def _seed_admin(settings: Settings) -> str:
    db = Database(settings.resolved_database_url)
    try:
        async with db.transaction() as session:
            admin = await create_user(
                session,
                hasher_for(settings),
                None,
                UserCreate(username="fuzzadmin", password="fuzz-admin-pw", role=Role.admin),
            )
            return await issue_api_token(session, settings, admin)
    finally:
        await db.dispose()


@pytest.fixture(scope="module")
def served(
    tmp_path_factory: pytest.TempPathFactory, migrated_template: Path
) -> Iterator[tuple[str, str]]:
    data_dir = tmp_path_factory.mktemp("fuzz")
    shutil.copy(migrated_template, data_dir / "marsyard.db")
    settings = make_settings(data_dir)
    token = asyncio.run(_seed_admin(settings))
    with live_server(create_app(settings)) as url:
        yield url, token


# the document is the app's own, read without a server; the calls go to a live one
SCHEMA = schemathesis.openapi.from_dict(create_app(Settings(environment="test")).openapi())
OPERATIONS = {op.label: op for op in (result.ok() for result in SCHEMA.get_all_operations())}
CHECKS = [not_a_server_error, response_schema_conformance, content_type_conformance]


@pytest.mark.slow
@pytest.mark.parametrize("label", sorted(OPERATIONS))
def test_no_server_errors_and_responses_match_schema(label: str, served: tuple[str, str]) -> None:
    url, token = served
    operation = OPERATIONS[label]

    @given(case=operation.as_strategy())
    @settings(
        max_examples=25,
        deadline=None,
        suppress_health_check=list(HealthCheck),
        derandomize=True,
        database=None,
    )
    def call(case: Any) -> None:
        response = case.call(base_url=url, headers={"Authorization": f"Bearer {token}"})
        case.validate_response(response, checks=CHECKS)

    call()
