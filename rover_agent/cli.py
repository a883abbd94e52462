"""`marsyard-rover`: run the rover daemon against a Mars Yard server.

    marsyard-rover --server URL --rover NAME --token-file F --backend sim|serial:PORT
                   [--camera sim|v4l2:N|picamera2] [--config rover.json]

Only `--backend sim` is built so far; the others answer with a clear error. rover.json holds
any of: "yard" (a shipped yard name or a path), "start" ([x m, y m, heading deg]),
"max_speed_mps", "default_speed_mps", "turn_rate_dps", "deadman_s", "odom_hz", "seed".
SIGINT/SIGTERM stop it in order (exit 0); a second signal forces an exit (1).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import math
import os
import signal
import sys
from collections.abc import Sequence
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

from localization.yard import YardError, load_yard
from rover_agent.daemon import Daemon, DaemonConfig, SimBackend
from rover_agent.link import LinkClient, rover_url

log = logging.getLogger("marsyard-rover")


class CliError(Exception):
    """A problem with the command line or a file it names: printed, exit status 2."""


def read_token(path: Path) -> str:
    try:
        token = path.read_text(encoding="utf-8").strip()
    except OSError as error:
        raise CliError(f"--token-file {path}: cannot read it ({error.strerror})") from None
    if not token:
        raise CliError(f"--token-file {path}: the file is empty")
    return token


def _number(source: str, key: str, value: Any, positive: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise CliError(f"{source}: field '{key}': expected a number, got {value!r}")
    if positive and value <= 0:
        raise CliError(f"{source}: field '{key}': must be greater than 0, got {value!r}")
    return float(value)


def read_config(path: Path | None) -> DaemonConfig:
    """rover.json as a DaemonConfig; every error names the file and the field."""
    config = DaemonConfig()
    if path is None:
        return config
    source = str(path)
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise CliError(f"--config {source}: cannot read it ({error.strerror})") from None
    except ValueError as error:
        raise CliError(f"--config {source}: not valid JSON ({error})") from None
    if not isinstance(document, dict):
        raise CliError(f"{source}: expected a JSON object")
    known = {f.name for f in fields(DaemonConfig)}
    values: dict[str, Any] = {}
    for key, value in document.items():
        if key not in known:
            raise CliError(f"{source}: field '{key}': unknown (known: {', '.join(sorted(known))})")
        if key == "yard":
            if not isinstance(value, str) or not value:
                raise CliError(f"{source}: field 'yard': expected a yard name, got {value!r}")
            values[key] = value
        elif key == "start":
            if not isinstance(value, list) or len(value) != 3:
                raise CliError(f"{source}: field 'start': expected [x, y, heading_deg]")
            values[key] = tuple(_number(source, key, v, positive=False) for v in value)
        elif key == "seed":
            if isinstance(value, bool) or not isinstance(value, int):
                raise CliError(f"{source}: field 'seed': expected an integer, got {value!r}")
            values[key] = value
        else:
            values[key] = _number(source, key, value)
    return replace(config, **values)


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="marsyard-rover", description=__doc__.split("\n")[0])
    parser.add_argument("--server", required=True, help="the server's base URL, http(s)://...")
    parser.add_argument("--rover", required=True, help="this rover's registered name")
    parser.add_argument("--token-file", required=True, type=Path, help="file with the token")
    parser.add_argument("--backend", required=True, help="sim | serial:PORT")
    parser.add_argument("--camera", default=None, help="sim | v4l2:N | picamera2")
    parser.add_argument("--config", type=Path, default=None, help="rover.json")
    parser.add_argument("--log-level", default="INFO")
    return parser.parse_args(argv)


async def _serve(daemon: Daemon) -> int:
    loop = asyncio.get_running_loop()
    signals = [0]

    def on_signal() -> None:
        signals[0] += 1
        if signals[0] > 1:
            log.error("second signal: forcing exit")
            os._exit(1)
        log.info("signal: stopping (refuse commands, stop motors, flush, close)")
        daemon.request_stop()

    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, on_signal)
    await daemon.run()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    logging.basicConfig(
        level=args.log_level.upper(), format="%(asctime)s %(levelname)s %(name)s: %(message)s"
    )
    try:
        if args.backend != "sim":
            kind = args.backend.split(":")[0]
            raise CliError(
                f"--backend {args.backend}: the {kind!r} backend is not built yet; use 'sim'"
            )
        if args.camera not in (None, "sim"):
            raise CliError(f"--camera {args.camera}: only 'sim' (or none) is built yet")
        token = read_token(args.token_file)
        config = read_config(args.config)
        try:
            url = rover_url(args.server)
        except ValueError as error:
            raise CliError(f"--server: {error}") from None
        try:
            yard = load_yard(config.yard)
        except (YardError, OSError) as error:
            raise CliError(f"{args.config or 'config'}: field 'yard': {error}") from None
    except CliError as error:
        print(f"marsyard-rover: error: {error}", file=sys.stderr)
        return 2
    backend = SimBackend(yard, config)
    daemon = Daemon(config, backend, lambda on_inbound: LinkClient(url, token, on_inbound))
    log.info("rover %s on %s, yard %s, backend sim", args.rover, url, yard.name)
    return asyncio.run(_serve(daemon))


if __name__ == "__main__":
    sys.exit(main())
