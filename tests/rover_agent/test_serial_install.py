"""Installing on a Pi: the rover's imports need nothing of the server's extra, and the
systemd unit the daemon installs for itself."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from rover_agent.service import install, main, parse_args, unit_text

# what `pip install 'marsyard[server]'` adds and a rover must do without
SERVER_ONLY = ["fastapi", "uvicorn", "sqlalchemy", "aiosqlite", "alembic", "pydantic_settings",
               "argon2", "multipart", "prometheus_client", "matplotlib", "orjson",
               "mcap"]  # fmt: skip


def test_the_rover_imports_nothing_of_the_server_extra():
    script = textwrap.dedent(
        f"""
        import sys
        class Refuse:
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in {SERVER_ONLY!r}:
                    raise ImportError(f"{{name}} is not in marsyard[rover]")
        sys.meta_path.insert(0, Refuse())
        import rover_agent.cli, rover_agent.daemon, rover_agent.backends, rover_agent.cameras
        import rover_agent.backends.serial_backend, rover_agent.service
        from rover_agent.cli import main
        try:
            main(["--help"])
        except SystemExit as stop:
            assert stop.code == 0
        """
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert "--backend" in result.stdout


@pytest.fixture
def arguments(tmp_path):
    token = tmp_path / "rover token"
    token.write_text("secret\n")
    return [
        "--server", "https://yard.example.org", "--rover", "rover-1",
        "--token-file", str(token), "--backend", "serial:/dev/serial/by-id/usb-Arduino_Uno",
        "--camera", "picamera2", "--unit-dir", str(tmp_path),
    ]  # fmt: skip


def test_the_unit_runs_this_daemon_with_its_arguments_and_restarts_it(arguments, tmp_path):
    args = parse_args(["install", *arguments])
    text = unit_text(args, python="/opt/marsyard/bin/python")
    exec_start = next(line for line in text.splitlines() if line.startswith("ExecStart="))
    assert exec_start.startswith("ExecStart=/opt/marsyard/bin/python -m rover_agent.cli ")
    assert f'--token-file "{tmp_path}/rover token"' in exec_start  # quoted: it has a space
    assert "--backend serial:/dev/serial/by-id/usb-Arduino_Uno --camera picamera2" in exec_start
    assert "Restart=always" in text and "SupplementaryGroups=dialout video" in text
    path = install(args, run=False)
    assert path == tmp_path / "marsyard-rover.service" and path.read_text() == unit_text(args)


def test_a_missing_token_file_installs_nothing(arguments, tmp_path, capsys):
    arguments[arguments.index("--token-file") + 1] = str(tmp_path / "nope")
    assert main(["install", *arguments]) == 2
    assert "--token-file" in capsys.readouterr().err
    assert not (tmp_path / "marsyard-rover.service").exists()
