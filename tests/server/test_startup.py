"""One startup: every route once, the web's files last; one lifespan that starts what the app
owns (one typed `Runtime`) after what each part uses, and stops it all."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Iterator

import pytest
from fastapi.routing import APIRoute, APIWebSocketRoute
from starlette.routing import BaseRoute, Mount

from server.app import create_app
from server.core.settings import Settings
from server.runtime import runtime_of
from tests.server.conftest import client_for


def flat(routes: Iterable[BaseRoute]) -> Iterator[BaseRoute]:
    """Every route, those of included routers too (FastAPI may keep those as one entry)."""
    for route in routes:
        included = getattr(route, "original_router", None)
        if included is not None:
            yield from flat(included.routes)
        else:
            yield route


def test_every_route_is_included_once_and_the_web_files_come_last(settings: Settings) -> None:
    app = create_app(settings)
    keys = []
    for route in flat(app.router.routes):
        if isinstance(route, APIRoute):
            keys.extend((method, route.path) for method in sorted(route.methods))
        elif isinstance(route, APIWebSocketRoute):
            keys.append(("WEBSOCKET", route.path))
    twice = [key for key, count in Counter(keys).items() if count > 1]
    assert twice == []
    assert ("WEBSOCKET", "/ws/runs/{run_id}") in keys
    assert ("WEBSOCKET", "/ws/rover") in keys
    assert ("POST", "/api/runs/{run_id}/script") in keys and ("GET", "/api/missions") in keys
    last = app.router.routes[-1]
    assert isinstance(last, Mount) and last.path == ""  # the web's files, mounted at "/"
    assert not any(isinstance(route, Mount) for route in app.router.routes[:-1])


async def test_the_lifespan_builds_the_runtime_and_each_start_is_fresh(
    settings: Settings,
) -> None:
    app = create_app(settings)
    runtime = runtime_of(app)
    assert not runtime.running
    with pytest.raises(AttributeError):
        _ = runtime.db  # exists only while the app runs
    hubs = []
    for _ in range(2):  # an app started again builds everything again
        async with app.router.lifespan_context(app):
            assert runtime.running
            assert runtime.hub.db is runtime.db and runtime.hub.bus is runtime.bus
            assert runtime.teamsim_host.hub is runtime.hub
            assert runtime.change_feed.bus is runtime.bus
            hubs.append(runtime.hub)
            async with client_for(app) as client:
                health = await client.get("/healthz")
                assert health.status_code == 200
                missions = await client.get("/api/missions")
                assert missions.status_code == 401  # routed, dependencies and all
        assert not runtime.running
    assert hubs[0] is not hubs[1]
