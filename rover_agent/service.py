"""A systemd unit for the rover daemon, so that a Raspberry Pi drives its rover from boot.

    python -m rover_agent.service install --server URL --rover NAME --token-file F
        --backend serial:/dev/ttyACM0 [--camera picamera2] [--config rover.json]
        [--user pi] [--unit-dir /etc/systemd/system] [--no-start]
    python -m rover_agent.service print ...   (the same arguments: show the unit, change nothing)

The unit runs this Python's `marsyard-rover` with the same arguments, restarts it two seconds
after any exit (a crash, a server that went away for good), stops it with SIGTERM (the
daemon stops in order: motors first), and gives it the `dialout` and `video` groups for the
Arduino's port and the camera. Files are checked before anything is written.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

UNIT_NAME = "marsyard-rover.service"


class ServiceError(Exception):
    """An argument the unit cannot be made from; the message names it."""


def quote(arg: str) -> str:
    """One ExecStart word: systemd's double quotes, '%' doubled (it starts a specifier)."""
    if any(c in arg for c in "\n\r\0"):
        raise ServiceError(f"argument {arg!r}: a line break cannot go in a systemd unit")
    escaped = arg.replace("\\", "\\\\").replace('"', '\\"').replace("%", "%%")
    return f'"{escaped}"' if any(c in arg for c in ' \t"\\;$') or not arg else escaped


def daemon_arguments(args: argparse.Namespace) -> list[str]:
    words = ["--server", args.server, "--rover", args.rover,
             "--token-file", str(args.token_file.resolve()), "--backend", args.backend]  # fmt: skip
    if args.camera:
        words += ["--camera", args.camera]
    if args.config:
        words += ["--config", str(args.config.resolve())]
    return words


def unit_text(args: argparse.Namespace, python: str = sys.executable) -> str:
    command = " ".join(quote(w) for w in [python, "-m", "rover_agent.cli", *daemon_arguments(args)])
    return f"""[Unit]
Description=Mars Yard rover daemon ({args.rover})
Wants=network-online.target
After=network-online.target

[Service]
Type=simple
User={args.user}
SupplementaryGroups=dialout video
ExecStart={command}
Restart=always
RestartSec=2
KillSignal=SIGTERM
TimeoutStopSec=10

[Install]
WantedBy=multi-user.target
"""


def check(args: argparse.Namespace) -> None:
    if not args.token_file.is_file():
        raise ServiceError(f"--token-file {args.token_file}: no such file")
    if args.config is not None and not args.config.is_file():
        raise ServiceError(f"--config {args.config}: no such file")
    if not args.server.startswith(("http://", "https://")):
        raise ServiceError(f"--server {args.server}: expected http(s)://...")


def install(args: argparse.Namespace, run: bool = True) -> Path:
    """Write the unit; with `run`, reload systemd and enable it (and start it)."""
    check(args)
    path = args.unit_dir / UNIT_NAME
    path.write_text(unit_text(args), encoding="utf-8")
    path.chmod(0o644)
    if run:
        subprocess.run(["systemctl", "daemon-reload"], check=True)
        enable = ["systemctl", "enable", UNIT_NAME]
        subprocess.run(enable if args.no_start else [*enable, "--now"], check=True)
    return path


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m rover_agent.service", description=__doc__)
    parser.add_argument("action", choices=["install", "print"])
    parser.add_argument("--server", required=True)
    parser.add_argument("--rover", required=True)
    parser.add_argument("--token-file", required=True, type=Path)
    parser.add_argument("--backend", required=True)
    parser.add_argument("--camera", default=None)
    parser.add_argument("--config", type=Path, default=None)
    parser.add_argument("--user", default="pi", help="the account it runs as")
    parser.add_argument("--unit-dir", type=Path, default=Path("/etc/systemd/system"))
    parser.add_argument("--no-start", action="store_true", help="enable, but do not start")
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        if args.action == "print":
            check(args)
            print(unit_text(args), end="")
        else:
            path = install(args)
            print(f"installed {path}; follow it with: journalctl -fu {UNIT_NAME}")
    except (ServiceError, OSError, subprocess.CalledProcessError) as error:
        print(f"rover_agent.service: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
