"""A run's team mission as a core that does no I/O: worker lines and student commands in,
link messages (`/teamsim/state`, `/marsyard/events`) and worker lines out.

The shell (`session.TeamRun`) owns the process and the link; this class decides what each
side hears. Commands are matched to the worker's answers in order: the worker answers every
command line with exactly one `ack` or `error`.
"""

from __future__ import annotations

import time
from collections import OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from server.teamsim_host.commands import CommandRefused, MissionParams, check_command
from server.teamsim_host.history import ProgressHistory

STATE_TOPIC = "/teamsim/state"
STATE_TYPE = "marsyard_msgs/TeamState"
COMMAND_TOPIC = "/teamsim/command"
COMMAND_TYPE = "marsyard_msgs/TeamCommand"
EVENTS_TOPIC = "/marsyard/events"

# user commands whose status the host follows (the pool keeps the newest 40 in its snapshot)
MAX_FOLLOWED = 200

MILESTONES = {
    "occupancy_grid_s": "occupancy grid complete",
    "imaging_complete_s": "imaging complete",
    "first_images_to_base_s": "first images at the base",
    "all_images_to_base_s": "all images at the base",
    "map_3d_complete_s": "3D map complete",
}


@dataclass(frozen=True)
class Out:
    """One message for the link: `topic` and its `msg`."""

    topic: str
    msg: dict[str, Any]


@dataclass(frozen=True)
class Pending:
    message_id: str
    kind: str
    priority: int


def stamp(seconds: float) -> dict[str, int]:
    whole = int(seconds)
    return {"secs": whole, "nsecs": min(int((seconds - whole) * 1e9), 999_999_999)}


class TeamRunCore:
    """What one run's mission says and hears; `clock` gives epoch seconds for stamps."""

    def __init__(
        self,
        run_id: int,
        params: MissionParams,
        clock: Callable[[], float] = time.time,
        max_points: int = 150,
    ) -> None:
        self.run_id = run_id
        self.params = params
        self.clock = clock
        self.history = ProgressHistory(max_points)
        self.pending: deque[Pending] = deque()
        # pool command id -> (the uplink message it came in, its status as last told)
        self.followed: OrderedDict[str, tuple[str, str]] = OrderedDict()
        self.milestones: dict[str, float] = {}
        self.sim_time_s = 0.0
        self.restarts = 0
        self.finished: str | None = None  # why the mission is over, once it is
        self.stopped = False

    # --- events ---------------------------------------------------------------------------

    def event(
        self, kind: str, message: str, *, command_id: str = "", status: str = "", priority: int = 0
    ) -> Out:
        """A marsyard_msgs/Event (the rover's shape; teamsim adds kinds `mission_started`,
        `mission_phase`, `mission_done`, `simulation_restarted`, `simulation_failed`)."""
        return Out(
            EVENTS_TOPIC,
            {
                "kind": kind,
                "command_id": command_id,
                "step": -1,
                "line": 0,
                "message": message,
                "status": status,
                "priority": priority,
                "stamp": stamp(self.clock()),
                "sim_time_s": self.sim_time_s,
            },
        )

    def started(self) -> list[Out]:
        p = self.params
        return [
            self.event(
                "mission_started",
                f"team simulation case {p.case}, seed {p.seed}, at {p.speed:g}x real time",
            )
        ]

    # --- from the uplink ------------------------------------------------------------------

    def command(self, msg: Any, message_id: str) -> tuple[dict[str, Any] | None, list[Out]]:
        """A `/teamsim/command` that crossed the uplink: the worker's line, or a refusal."""
        try:
            line = check_command(msg)
        except CommandRefused as exc:
            return None, [self.refused(message_id, str(exc))]
        if self.finished is not None:
            return None, [self.refused(message_id, f"the mission is over ({self.finished})")]
        self.pending.append(Pending(message_id, line["kind"], int(line.get("priority", 0))))
        return line, []

    def not_sent(self, message_id: str) -> Out:
        """The command taken last could not be written to a worker (none is running)."""
        if self.pending and self.pending[-1].message_id == message_id:
            self.pending.pop()
        return self.refused(message_id, "the simulation is not running just now; send it again")

    def refused(self, message_id: str, why: str) -> Out:
        return self.event("refused", f"command refused: {why}", command_id=message_id)

    # --- from the worker ------------------------------------------------------------------

    def worker_line(self, obj: Any) -> list[Out]:
        if not isinstance(obj, dict):
            return []
        op = obj.get("op")
        if op == "snapshot" and isinstance(obj.get("data"), dict):
            return self._snapshot(obj["data"])
        if op == "ack":
            return self._ack(obj)
        if op == "error":
            return self._error(str(obj.get("error", "")))
        if op == "done":
            result = obj.get("result")
            reason = result.get("end_reason") if isinstance(result, dict) else None
            self.finished = str(reason or "done")
            return [self.event("mission_done", f"mission over: {self.finished}")]
        if op == "stopped":
            self.stopped = True
        return []

    def _snapshot(self, data: dict[str, Any]) -> list[Out]:
        self.sim_time_s = float(data.get("time_s", 0.0))
        self.history.add(data)
        pool, changes = self._follow(data.get("base_pool"))
        out = [
            Out(
                STATE_TOPIC,
                {
                    **data,
                    "base_pool": pool,
                    "run_id": self.run_id,
                    "speed": self.params.speed,
                    "restarts": self.restarts,
                    "history": self.history.to_json(),
                    "stamp": stamp(self.clock()),
                },
            )
        ]
        metrics = data.get("progress", {}).get("metrics", {})
        for key, words in MILESTONES.items():
            value = metrics.get(key)
            if value is not None and key not in self.milestones:
                self.milestones[key] = float(value)
                out.append(self.event("mission_phase", f"{words} at {float(value):g} s"))
        return out + changes

    def _follow(self, pool: Any) -> tuple[list[Any], list[Out]]:
        """The base's pool with each user command's `message_id` (the uplink message it came
        in), and a `pool_changed` event for each status that changed since the last state:
        a command's life (active, complete, cancelled and why) comes down the link as it
        happens, as the base hears it from the agent."""
        if not isinstance(pool, list):
            return [], []
        marked, changes = [], []
        for entry in pool:
            followed = self.followed.get(str(entry.get("id"))) if isinstance(entry, dict) else None
            if followed is None:
                marked.append(entry)
                continue
            message_id, told = followed
            marked.append({**entry, "message_id": message_id})
            status = str(entry.get("status", ""))
            if status == told:
                continue
            self.followed[entry["id"]] = (message_id, status)
            note = entry.get("note") or ""
            params = entry.get("params") if isinstance(entry.get("params"), dict) else {}
            kind = "recall" if params.get("recall") else entry.get("kind")
            changes.append(
                self.event(
                    "pool_changed",
                    f"{kind} for {entry.get('agent')} ({entry['id']}): {status}"
                    f"{f' ({note})' if note else ''} at {self.sim_time_s:g} s",
                    command_id=message_id,
                    status=status,
                    priority=int(entry.get("priority", 0)),
                )
            )
        return marked, changes

    def _ack(self, obj: dict[str, Any]) -> list[Out]:
        sent = self.pending.popleft() if self.pending else None
        ids = [str(i) for i in obj.get("ids", [])]
        kind = str(obj.get("kind", sent.kind if sent else "command"))
        at = float(obj.get("time_s", self.sim_time_s))
        if sent is not None:
            for cid in ids:
                self.followed[cid] = (sent.message_id, "pending")
            while len(self.followed) > MAX_FOLLOWED:
                self.followed.popitem(last=False)
        return [
            self.event(
                "pool_changed",
                f"{kind} accepted into the base's pool at {at:g} s (as {', '.join(ids)})",
                command_id=sent.message_id if sent else "",
                status="pending",
                priority=sent.priority if sent else 0,
            )
        ]

    def _error(self, error: str) -> list[Out]:
        if self.pending:
            sent = self.pending.popleft()
            return [self.refused(sent.message_id, error)]
        return [self.event("simulation_failed", f"the simulation says: {error}")]

    # --- the worker's life ----------------------------------------------------------------

    def worker_exited(self, returncode: int | None, stderr_tail: list[str]) -> list[Out]:
        """The process ended; what to tell (commands it had not answered are refused)."""
        out = [
            self.refused(p.message_id, "the simulation stopped before it took the command")
            for p in self.pending
        ]
        self.pending.clear()
        if self.finished is not None or self.stopped:
            return out
        tail = f": {stderr_tail[-1]}" if stderr_tail else ""
        out.append(
            self.event("simulation_failed", f"the simulation process ended ({returncode}){tail}")
        )
        return out

    def restarting(self) -> list[Out]:
        self.restarts += 1
        self.milestones.clear()
        self.followed.clear()
        self.sim_time_s = 0.0
        return [
            self.event(
                "simulation_restarted",
                f"simulation restarted from the start (seed {self.params.seed}, "
                f"restart {self.restarts}); commands sent before must be sent again",
            )
        ]
