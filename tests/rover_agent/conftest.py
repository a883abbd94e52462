"""A real server with the mini yard, and real `marsyard-rover` daemons as subprocesses."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import select, update

from localization.yard import load_yard
from server.core.database import Database
from server.core.security import new_token, token_digest
from server.core.settings import Settings
from server.rovers.models import Rover
from server.yards.models import Yard
from tests.server.conftest import make_settings, migrated_template  # noqa: F401 (a fixture)
from tests.server.link.conftest import (  # noqa: F401 (a fixture)
    ThreadServer,
    World,
    link_app,
    world_factory,
)

REPO = Path(__file__).resolve().parents[2]


@dataclass
class RoverProcess:
    """One `marsyard-rover` subprocess; its files live in `folder`."""

    name: str
    argv: list[str]
    folder: Path
    process: subprocess.Popen[bytes] | None = None
    logs: list[Path] = field(default_factory=list)

    def start(self) -> None:
        log_path = self.folder / f"{self.name}.{len(self.logs)}.log"
        self.logs.append(log_path)
        with log_path.open("wb") as log:
            self.process = subprocess.Popen(
                self.argv, cwd=REPO, stdout=log, stderr=subprocess.STDOUT
            )

    def log(self) -> str:
        return "\n".join(path.read_text(errors="replace") for path in self.logs)

    def kill(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.kill()
            self.process.wait()

    def terminate(self, timeout: float = 20) -> int:
        assert self.process is not None
        self.process.terminate()
        return self.process.wait(timeout=timeout)


async def add_fixed_camera(world: World, name: str) -> str:
    """Make the world's yard the mini yard and register a second rover as its fixed camera;
    the camera rover's token."""
    db = Database(world.settings.resolved_database_url, sqlite_synchronous="NORMAL")
    token = new_token()
    try:
        async with db.transaction() as session:
            yard_id = await session.scalar(select(Rover.yard_id).where(Rover.id == world.rover_id))
            document = load_yard("mini").to_dict()
            await session.execute(update(Yard).where(Yard.id == yard_id).values(document=document))
            session.add(
                Rover(name=name, yard_id=yard_id, school_id=1, token_hash=token_digest(token))
            )
    finally:
        await db.dispose()
    return token


@pytest.fixture
def rover_daemon(tmp_path: Path) -> Iterator[Callable[..., RoverProcess]]:
    """`rover_daemon(world, name, config, *extra_args, token=...)` -> a started daemon."""
    started: list[RoverProcess] = []

    def start(
        world: World, name: str, config: dict[str, Any], *extra: str, token: str | None = None
    ) -> RoverProcess:
        folder = tmp_path / name
        folder.mkdir(exist_ok=True)
        (folder / "token").write_text((token or world.rover_token) + "\n")
        (folder / "rover.json").write_text(json.dumps(config))
        argv = [sys.executable, "-m", "rover_agent.cli", "--server", world.http, "--rover", name]
        argv += ["--token-file", str(folder / "token"), "--config", str(folder / "rover.json")]
        daemon = RoverProcess(name, [*argv, *extra], folder)
        daemon.start()
        started.append(daemon)
        return daemon

    yield start
    for daemon in started:
        daemon.kill()


@pytest.fixture
def settings(tmp_path: Path, request: pytest.FixtureRequest) -> Settings:
    """A migrated data folder of its own (a copy of the session's migrated database), for a
    link served by `served`."""
    data_dir = tmp_path / "data"
    data_dir.mkdir()
    shutil.copy(request.getfixturevalue("migrated_template"), data_dir / "marsyard.db")
    return make_settings(data_dir, link_recheck_s=0.5)


@pytest.fixture
def served(settings: Settings) -> Iterator[ThreadServer]:
    server = ThreadServer(link_app(settings))
    yield server
    server.stop()
