"""`marsyard-rover`: run the rover daemon against a Mars Yard server.

    marsyard-rover --server URL --rover NAME --token-file F [--backend sim|none|serial:PORT]
                   [--camera sim|v4l2:N|picamera2|none] [--config rover.json] [--state-file F]

The backend and the camera come from the command line or rover.json ("backend",
"camera.source"); the command line wins. A fixed yard camera is `--backend none --camera sim`
with "fixed_camera" in rover.json. The state (executed command ids, unacknowledged events, the
localizer) is kept in `--state-file`, by default NAME.state.json beside rover.json (or in the
current folder). SIGINT/SIGTERM stop it in order (exit 0); a second signal forces an exit (1).
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import logging
import os
import signal
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import cv2

from localization.jsonconf import ConfigError as TuningError
from localization.localizer import Localizer, LocalizerConfig, load_config
from localization.yard import Yard, YardError, load_yard
from rover_agent.backends import BackendContext, BackendError, DriveBackend, make_backend
from rover_agent.cameras import Camera, CameraContext, CameraError, make_camera
from rover_agent.config import ConfigError, RoverConfig, read_config
from rover_agent.daemon import Daemon
from rover_agent.link import LinkClient, LinkCore, Pacing, rover_url
from rover_agent.state import StateStore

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


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="marsyard-rover", description=__doc__.split("\n")[0])
    parser.add_argument("--server", required=True, help="the server's base URL, http(s)://...")
    parser.add_argument("--rover", required=True, help="this rover's registered name")
    parser.add_argument("--token-file", required=True, type=Path, help="file with the token")
    parser.add_argument("--backend", default=None, help="sim | none | serial:PORT")
    parser.add_argument("--camera", default=None, help="sim | v4l2:N | picamera2 | none")
    parser.add_argument("--config", type=Path, default=None, help="rover.json")
    parser.add_argument("--state-file", type=Path, default=None, help="where state is kept")
    parser.add_argument("--log-level", default="INFO")
    return parser.parse_args(argv)


def build_localizer(
    config: RoverConfig, yard: Yard, camera: Camera | None, backend: DriveBackend
) -> Localizer | None:
    """The on-board localizer, reading the rover's own camera with its model and the
    backend's wheel geometry; None without a camera on the rover."""
    if camera is None or camera.fixed_pose is not None or not config.localizer.enabled:
        return None
    settings = config.localizer
    try:
        tuning = load_config(settings.tuning) if settings.tuning else LocalizerConfig()
    except (TuningError, OSError) as error:
        raise CliError(f"field 'localizer.tuning': {error}") from None
    tuning = dataclasses.replace(
        tuning,
        camera=camera.model,
        detector=settings.detector,
        filter=dataclasses.replace(tuning.filter, geometry=backend.geometry),
    )
    return Localizer.for_yard(yard, tuning)


def build(args: argparse.Namespace) -> Daemon:
    """Everything the daemon needs, every problem a CliError that names its source."""
    token = read_token(args.token_file)
    try:
        config = read_config(args.config)
    except ConfigError as error:
        raise CliError(str(error)) from None
    source = str(args.config or "rover.json")
    try:
        url = rover_url(args.server)
    except ValueError as error:
        raise CliError(f"--server: {error}") from None
    try:
        yard = load_yard(config.yard)
    except (YardError, OSError) as error:
        raise CliError(f"{source}: field 'yard': {error}") from None
    backend_spec = args.backend or config.backend
    if not backend_spec:
        raise CliError('--backend is required (or "backend" in rover.json): sim, none, serial:PORT')
    try:
        backend = make_backend(backend_spec, BackendContext(yard, config))
    except BackendError as error:
        raise CliError(f"--backend: {error}") from None
    camera_spec = args.camera or config.camera.source or "none"
    camera = None
    if camera_spec != "none":
        try:
            camera = make_camera(camera_spec, CameraContext(yard, config, backend))
        except CameraError as error:
            raise CliError(f"--camera: {error}") from None
    elif config.fixed_camera is not None:
        raise CliError(f"{source}: field 'fixed_camera': a fixed camera needs --camera")
    localizer = build_localizer(config, yard, camera, backend)
    folder = args.config.parent if args.config else Path.cwd()
    state_path = args.state_file or folder / f"{args.rover}.state.json"

    def client(
        on_inbound: Callable[..., Any], topics: list[str], on_acked: Callable[[], None]
    ) -> LinkClient:
        return LinkClient(
            url, token, on_inbound, core=LinkCore(topics), on_acked=on_acked,
            pacing=Pacing(**config.link.model_dump()),
        )  # fmt: skip

    log.info(
        "rover %s on %s, yard %s, backend %s, camera %s, localizer %s",
        args.rover, url, yard.name, backend_spec, camera_spec, "on" if localizer else "off",
    )  # fmt: skip
    return Daemon(config, yard, backend, camera, localizer, client, StateStore(state_path))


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
    try:
        return await daemon.run()
    except BackendError as error:
        log.error("the backend failed: %s", error)
        return 1


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    logging.basicConfig(
        level=args.log_level.upper(), format="%(asctime)s %(levelname)s %(name)s: %(message)s"
    )
    # one rover, one core's worth of work: OpenCV's own threads would only spread the same
    # work over the cores the other rovers and the server need
    cv2.setNumThreads(1)
    try:
        daemon = build(args)
    except CliError as error:
        print(f"marsyard-rover: error: {error}", file=sys.stderr)
        return 2
    return asyncio.run(_serve(daemon))


if __name__ == "__main__":
    sys.exit(main())
