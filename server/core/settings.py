"""Settings of one server process, read from `MARSYARD_*` environment variables."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

PLACEHOLDER_SECRET = "change-me-development-only"


class Settings(BaseSettings):
    """One server's configuration.

    Out of the box everything is embedded: SQLite (WAL) in `data_dir`, an in-process bus.
    Outside development a real `secret_key` is required.
    """

    model_config = SettingsConfigDict(env_prefix="MARSYARD_", extra="ignore")

    environment: Literal["development", "test", "production"] = "development"
    data_dir: Path = Path("data")
    database_url: str | None = Field(
        default=None,
        description="SQLAlchemy async URL; default SQLite in data_dir",
    )
    # SQLite durability: FULL survives power loss, NORMAL (in WAL) survives a process crash.
    sqlite_synchronous: Literal["FULL", "NORMAL"] = "FULL"
    bus_url: str = "memory://"
    secret_key: SecretStr = SecretStr(PLACEHOLDER_SECRET)

    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=0, le=65535)
    public_url: str | None = None
    allowed_origins: list[str] = Field(default_factory=list)

    session_idle_s: int = Field(default=30 * 60, gt=0)
    session_absolute_s: int = Field(default=12 * 3600, gt=0)
    # the session cookie's Secure flag (None: on in production, off otherwise)
    cookie_secure: bool | None = None
    bearer_token_ttl_s: int = Field(default=12 * 3600, gt=0)
    # changes made through this server (runs, rovers, missions, users) are events on the bus,
    # followed at once; whoever follows them also re-reads them this often, for a change made
    # behind the server's back (the command line, plain SQL) [s]
    changes_fallback_s: float = Field(default=15.0, gt=0)
    # after start-up, move what was built so far out of the garbage collector's way
    # (gc.freeze): its full collections then scan only what requests make, and stop being
    # pauses of tens of milliseconds that every request in flight waits on. Tests that build
    # many apps in one process turn it off (frozen objects are never collected).
    gc_freeze_on_start: bool = True

    login_failures_before_backoff: int = Field(default=5, ge=1)
    login_failures_per_hour: int = Field(default=100, ge=1)
    login_backoff_base_s: float = Field(default=1.0, gt=0)

    password_hash_concurrency: int = Field(default=2, ge=1)
    # argon2id parameters: memory in KiB, time cost, parallelism
    argon2_memory_kib: int = Field(default=19 * 1024, ge=8)
    argon2_time_cost: int = Field(default=2, ge=1)
    argon2_parallelism: int = Field(default=1, ge=1)

    # the link (rosbridge websockets and delay lines)
    link_browser_max_bytes: int = Field(default=64 * 1024, ge=1024)
    link_rover_max_bytes: int = Field(default=8 * 1024 * 1024, ge=1024)
    link_commands_per_s: float = Field(default=50.0, gt=0)
    link_command_burst: float = Field(default=200.0, ge=1)
    link_reliable_queue: int = Field(default=10_000, ge=10)
    link_thin_queue: int = Field(default=16, ge=1)
    link_recheck_s: float = Field(default=15.0, gt=0)
    link_late_after_s: float = Field(default=1.0, ge=0)
    link_group_commit_rows: int = Field(default=1000, ge=1)

    # limits no client may pass (the README's production section lists them)
    # what one socket's outgoing queue may hold (a stalled viewer): characters of frames
    link_outbox_max_bytes: int = Field(default=8 * 1024 * 1024, ge=64 * 1024)
    # a person's commands over all their sockets, and a run's over all its viewers
    link_user_commands_per_s: float = Field(default=50.0, gt=0)
    link_user_command_burst: float = Field(default=200.0, ge=1)
    link_run_commands_per_s: float = Field(default=100.0, gt=0)
    link_run_command_burst: float = Field(default=400.0, ge=1)
    # bytes of commands on their way (stored, not yet delivered), per person and per run
    link_user_bytes_in_flight: int = Field(default=4 * 1024 * 1024, ge=1024)
    link_run_bytes_in_flight: int = Field(default=8 * 1024 * 1024, ge=1024)
    # bytes of commands stored per person a second (burst: at once, and the largest command):
    # what one person can add to the database in 10 s, flat out, is at most about 3.5 MiB
    link_user_stored_bytes_per_s: float = Field(default=256 * 1024, gt=0)
    link_user_stored_bytes_burst: float = Field(default=1024 * 1024, ge=1024)
    link_user_sockets: int = Field(default=8, ge=1)
    link_run_sockets: int = Field(default=64, ge=1)
    # telemetry and pictures on their way down a delayed line (held in memory), per run
    link_run_telemetry_bytes_in_flight: int = Field(default=32 * 1024 * 1024, ge=64 * 1024)
    # service calls waiting for the rover's reply, per run
    link_run_pending_calls: int = Field(default=100, ge=1)
    # a viewer's frames of any kind (commands are limited on their own, above)
    link_viewer_frames_per_s: float = Field(default=100.0, gt=0)
    link_viewer_frame_burst: float = Field(default=200.0, ge=1)
    # a socket closed for flooding: its person or rover may not connect again for this long
    link_flood_ban_s: float = Field(default=10.0, ge=0)
    # a rover: frames of any kind, and stored events, per second
    link_rover_frames_per_s: float = Field(default=400.0, gt=0)
    link_rover_frame_burst: float = Field(default=800.0, ge=1)
    link_rover_events_per_s: float = Field(default=50.0, gt=0)
    link_rover_event_burst: float = Field(default=200.0, ge=1)
    # a rover's stored events, counted per rover (a reconnect starts no new burst), in bytes
    link_rover_event_bytes_per_s: float = Field(default=256 * 1024, gt=0)
    link_rover_event_bytes_burst: float = Field(default=1024 * 1024, ge=1024)
    # request bodies: JSON at most this, refused with 413 before they are read
    max_body_bytes: int = Field(default=256 * 1024, ge=1024)
    # /api/docs and /api/openapi.json; /metrics: "public", "login" (any signed-in user for the
    # docs, an admin for the metrics) or "off"; None: public in development, off in production
    api_docs: Literal["public", "login", "off"] | None = None
    metrics_access: Literal["public", "login", "off"] | None = None

    @model_validator(mode="after")
    def _refuse_unsafe_defaults(self) -> Settings:
        if self.environment == "production":
            secret = self.secret_key.get_secret_value()
            if secret == PLACEHOLDER_SECRET or len(secret) < 32:
                raise ValueError(
                    "MARSYARD_SECRET_KEY must be set to a random value of at least 32 "
                    "characters outside development"
                )
        return self

    @property
    def resolved_database_url(self) -> str:
        if self.database_url:
            return self.database_url
        return f"sqlite+aiosqlite:///{(self.data_dir / 'marsyard.db').as_posix()}"

    @property
    def secure_cookie(self) -> bool:
        if self.cookie_secure is None:
            return self.environment == "production"
        return self.cookie_secure

    def exposure(self, what: Literal["api_docs", "metrics_access"]) -> str:
        """Who may read the docs or the metrics: "public", "login" or "off"."""
        value = getattr(self, what)
        if value is None:
            return "off" if self.environment == "production" else "public"
        return str(value)

    @property
    def origins(self) -> set[str]:
        """Origins a cookie-authenticated websocket may come from."""
        allowed = set(self.allowed_origins)
        if self.public_url:
            allowed.add(self.public_url.rstrip("/"))
        return allowed
