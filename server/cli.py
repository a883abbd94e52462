"""`marsyard`: serve, demo, migrate, and the administrator's commands."""

from __future__ import annotations

import argparse
import asyncio
import getpass
import sys
from collections.abc import Sequence
from typing import IO, Any

from server.core.settings import Settings


def _settings() -> Settings:
    try:
        return Settings()
    except ValueError as exc:
        raise SystemExit(f"marsyard: bad settings: {exc}") from exc


def _migrate(settings: Settings) -> None:
    from server.core.files import private_data_dir
    from server.core.migrate import upgrade_to_head

    private_data_dir(settings)
    upgrade_to_head(settings.resolved_database_url)


def _single_server(settings: Settings, port: int) -> IO[str] | None:
    from server.core.files import private_data_dir
    from server.core.single_server import AlreadyServing, hold_single_server_lock

    private_data_dir(settings)
    try:
        return hold_single_server_lock(settings.resolved_database_url, port)
    except AlreadyServing as exc:
        raise SystemExit(f"marsyard: {exc}") from exc


def cmd_migrate(args: argparse.Namespace) -> int:
    settings = _settings()
    _migrate(settings)
    print(f"database at head: {settings.resolved_database_url}")
    return 0


def _many_processes_problem(settings: Settings) -> str | None:
    """Why this configuration cannot run as several processes (None: it can)."""
    from sqlalchemy.engine import make_url

    backend = make_url(settings.resolved_database_url).get_backend_name()
    if not backend.startswith("postgresql"):
        return "they need PostgreSQL (MARSYARD_DATABASE_URL=postgresql+asyncpg://...)"
    if not settings.bus_url.startswith(("redis://", "rediss://", "unix://")):
        return "they need a Redis bus (MARSYARD_BUS_URL=redis://host:6379/0)"
    return None


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from server.app import create_app
    from server.core.serving import UVICORN_LOOP
    from server.core.ws_protocol import SlicedWebSocketProtocol

    settings = _settings()
    if args.workers < 1:
        raise SystemExit("marsyard: --workers must be at least 1")
    if args.workers > 1:
        problem = _many_processes_problem(settings)
        if problem is not None:
            raise SystemExit(f"marsyard: --workers {args.workers}: {problem}")
    _lock = _single_server(settings, args.port)
    _migrate(settings)
    # uvloop, accepting every waiting connection at once (see server.core.serving); each
    # websocket's reads parsed a slice a turn of the loop (see server.core.ws_protocol)
    serving: dict[str, Any] = dict(
        host=args.host,
        port=args.port,
        loop=UVICORN_LOOP,
        ws=SlicedWebSocketProtocol,
        ws_per_message_deflate=False,
        log_level="info",
        access_log=args.access_log,
    )
    if args.workers > 1:  # each worker builds its app from the same environment
        uvicorn.run("server.app:create_app", factory=True, workers=args.workers, **serving)
    else:
        uvicorn.run(create_app(settings), **serving)
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from server.demo import run_demo

    settings = _settings()
    _lock = _single_server(settings, args.port)
    _migrate(settings)
    return asyncio.run(run_demo(settings, host=args.host, port=args.port))


def _read_password(prompt: str) -> str:
    if sys.stdin.isatty():
        first = getpass.getpass(prompt)
        if getpass.getpass("again: ") != first:
            raise SystemExit("marsyard: the passwords differ")
        return first
    return sys.stdin.readline().rstrip("\n")


def cmd_user_create(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from server.accounts.schemas import UserCreate
    from server.admin import create_user

    settings = _settings()
    _migrate(settings)
    try:
        data = UserCreate(
            username=args.username,
            password=_read_password("password: "),
            role=args.role,
            display_name=args.display_name,
            school_id=args.school_id,
        )
    except ValidationError as exc:
        fields = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        raise SystemExit(f"marsyard: {fields}") from exc
    user = asyncio.run(create_user(settings, data))
    print(f"created {user.role.value} {user.username} (id {user.id}, school {user.school_id})")
    return 0


def cmd_rover_register(args: argparse.Namespace) -> int:
    from server.rovers.admin import register_rover

    settings = _settings()
    _migrate(settings)
    rover, token = asyncio.run(register_rover(settings, args.name, args.yard, args.school_id))
    where = f"yard {rover.yard_id}, school {rover.school_id}"
    print(f"registered rover {rover.name} (id {rover.id}, {where})")
    print("its token, shown only now (give it to marsyard-rover --token-file):", file=sys.stderr)
    print(token)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="marsyard", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)

    serve = commands.add_parser("serve", help="migrate the database to head, then serve")
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=int, default=8000)
    serve.add_argument(
        "--workers",
        type=int,
        default=1,
        help="server processes on this port (more than 1 needs PostgreSQL and a Redis bus)",
    )
    serve.add_argument(
        "--no-access-log",
        dest="access_log",
        action="store_false",
        # a line a request, formatted and written on the event loop: about a fifth of what
        # /healthz costs, and a stalled stderr would stall every connection
        help="do not log each request (/metrics still counts them by route and status)",
    )
    serve.set_defaults(run=cmd_serve)

    demo = commands.add_parser(
        "demo", help="seed a demo school with yards, rovers and missions, then serve it"
    )
    demo.add_argument("--host", default="127.0.0.1")
    demo.add_argument("--port", type=int, default=8000)
    demo.set_defaults(run=cmd_demo)

    migrate = commands.add_parser("migrate", help="migrate the database to head")
    migrate.set_defaults(run=cmd_migrate)

    user = commands.add_parser("user", help="manage users").add_subparsers(
        dest="user_command", required=True
    )
    create = user.add_parser("create", help="create a user; the password is read from stdin")
    create.add_argument("--username", required=True)
    create.add_argument(
        "--role", required=True, choices=["admin", "teacher", "student", "observer"]
    )
    create.add_argument("--display-name", default=None)
    create.add_argument("--school-id", type=int, default=None)
    create.set_defaults(run=cmd_user_create)

    rover = commands.add_parser("rover", help="manage rovers").add_subparsers(
        dest="rover_command", required=True
    )
    register = rover.add_parser("register", help="register a rover; prints its token once")
    register.add_argument("name")
    register.add_argument("--yard", required=True, help="yard name or id")
    register.add_argument("--school-id", type=int, default=None)
    register.set_defaults(run=cmd_rover_register)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    code: int = args.run(args)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
