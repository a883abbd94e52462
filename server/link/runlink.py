"""What the link keeps of a run: its lines' parameters, and messages rebuilt from the table."""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from typing import Any, Protocol

from server.link.delayline import LineSpec, window_from_json
from server.link.models import LinkMessage
from server.link.scheduler import Item, to_seconds
from server.link.topics import Direction, up_channel
from server.runs.models import Run, RunStatus


class LinkParameters(Protocol):
    """A mission's link parameters: the `Mission` itself, or a row with its columns."""

    uplink_delay_s: float
    downlink_delay_s: float
    windows: dict[str, Any] | None
    uplink_bandwidth_bps: float | None
    downlink_bandwidth_bps: float | None
    message_ttl_s: float | None


@dataclass(frozen=True)
class RunLink:
    """What the link needs of a run and its mission."""

    run_id: int
    rover_id: int | None
    user_id: int
    status: RunStatus
    started_at: float
    up: LineSpec
    down: LineSpec
    mission_id: int

    @classmethod
    def from_run(cls, run: Run) -> RunLink:
        return cls.of(
            run.id, run.mission_id, run.rover_id, run.user_id, run.status, run.started_at,
            run.mission,
        )  # fmt: skip

    @classmethod
    def of(
        cls,
        run_id: int,
        mission_id: int,
        rover_id: int | None,
        user_id: int,
        status: RunStatus,
        started_at: dt.datetime,
        mission: LinkParameters,
    ) -> RunLink:
        """The link of a run from its columns and its mission's parameters (an ORM mission
        or a plain row of its columns: a request that read them without the ORM)."""
        windows = mission.windows or {}
        ttl = mission.message_ttl_s
        return cls(
            run_id=run_id,
            rover_id=rover_id,
            user_id=user_id,
            status=status,
            started_at=started_at.timestamp(),
            up=LineSpec(
                mission.uplink_delay_s,
                window_from_json(windows.get("up")),
                mission.uplink_bandwidth_bps,
                ttl,
            ),
            down=LineSpec(
                mission.downlink_delay_s,
                window_from_json(windows.get("down")),
                mission.downlink_bandwidth_bps,
                ttl,
            ),
            mission_id=mission_id,
        )

    def spec(self, direction: Direction) -> LineSpec:
        return self.up if direction is Direction.up else self.down


@dataclass
class PendingCall:
    run_id: int
    reply_to: str
    client_id: Any
    service: str
    rover_id: int | None = None  # only this rover's reply is taken


def item_from_row(row: LinkMessage, link: RunLink) -> Item:
    rover = link.rover_id
    if row.bypass:
        channel = f"rover:{rover}:estop"
    elif row.direction is Direction.up:
        prefix = "srv:" if row.op == "call_service" else ""
        channel = up_channel(rover, link.run_id, f"{prefix}{row.topic}")
    elif row.op == "service_response":
        channel = "conn:restarted"  # the caller's connection did not survive the restart
    else:
        channel = f"run:{link.run_id}:{row.topic}"
    return Item(
        run_id=row.run_id,
        direction=row.direction,
        seq=row.seq,
        topic=row.topic,
        op=row.op,
        priority=row.priority,
        channel=channel,
        payload=row.payload,
        sent=row.sent_at.timestamp(),
        due=to_seconds(row.due_at),
        departed=to_seconds(row.departed_at),
        expires=to_seconds(row.expires_at),
        busy_until=to_seconds(row.busy_until),
        client_id=row.client_id,
        user_id=row.user_id,
        bypass=row.bypass,
    )
