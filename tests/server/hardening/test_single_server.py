"""A second `marsyard serve` on the same SQLite file refuses to start and names the first."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from server.core.single_server import AlreadyServing, hold_single_server_lock
from tests.server.test_cli import _run, serving


def test_a_second_lock_on_one_file_names_the_holder(tmp_path: Path) -> None:
    url = f"sqlite+aiosqlite:///{tmp_path / 'marsyard.db'}"
    first = hold_single_server_lock(url, 8001)
    assert first is not None
    try:
        with pytest.raises(AlreadyServing, match=f"pid {os.getpid()} .*port 8001"):
            hold_single_server_lock(url, 8002)
    finally:
        first.close()
    again = hold_single_server_lock(url, 8003)  # released with its holder
    assert again is not None
    again.close()
    assert hold_single_server_lock("postgresql+asyncpg://db/marsyard", 1) is None


@pytest.mark.slow
def test_a_second_serve_refuses_to_start(tmp_path: Path) -> None:
    data_dir = tmp_path / "data"
    with serving(data_dir, "serve") as (_url, first):
        second = _run(data_dir, "serve", "--port", "1")
        assert second.returncode != 0
        assert f"already served by pid {first.pid}" in second.stderr
