"""Benchmark of the objective checker and of recomputing a class's results from the record.

    python bench/objectives.py [--students 30] [--missions 10] [--messages 1000] [--json]

Figures, each printed beside its target:
- evaluation per message: the checker core fed a run's record (poses of the true pose, step
  and capture events, uplinks) for a mission with six objectives: under 50 us a message;
- a class's results recomputed through the service from a real SQLite database built by the
  migrations: 30 students x 10 missions (the shipped templates), one ended run each with
  1,000 messages (700 pose samples, 250 events, 50 uplinks): under 5 s.
"""

from __future__ import annotations

import argparse
import asyncio
import datetime as dt
import json
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

# run as a script, this file's folder comes first on the path and bench/localization.py would
# shadow the localization package
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]

import orjson  # noqa: E402
from sqlalchemy import insert, select  # noqa: E402

from server.accounts.models import Role, User  # noqa: E402
from server.accounts.schemas import UserCreate  # noqa: E402
from server.accounts.service import create_user  # noqa: E402
from server.admin import hasher_for  # noqa: E402
from server.classes.models import ClassMember, SchoolClass  # noqa: E402
from server.core.database import Database  # noqa: E402
from server.core.migrate import upgrade_to_head  # noqa: E402
from server.core.settings import Settings  # noqa: E402
from server.link.models import LinkMessage, MessageStatus  # noqa: E402
from server.link.topics import Direction, Priority  # noqa: E402
from server.missions.models import Mission, MissionClass, MissionKind  # noqa: E402
from server.objectives import service  # noqa: E402
from server.objectives.checker import Checker  # noqa: E402
from server.objectives.language import parse_objectives  # noqa: E402
from server.objectives.models import RunPose  # noqa: E402
from server.objectives.record import PoseSample, PoseSource, RoverEvent, RunRecord, Uplink  # noqa: E402
from server.objectives.templates import TEMPLATES  # noqa: E402
from server.objectives.yardmap import yard_map  # noqa: E402
from server.rovers.models import Rover  # noqa: E402
from server.runs.models import Run, RunStatus  # noqa: E402
from server.yards.models import Yard  # noqa: E402
from server.yards.service import sync_shipped_yards  # noqa: E402

PER_MESSAGE_TARGET_US = 50.0
CLASS_TARGET_S = 5.0
T0 = 1_800_000_000.0
CHECKED: list[dict[str, Any]] = [
    {"kind": "reach", "x": 4.5, "y": 2.5, "radius_m": 0.3, "stay_s": 1},
    {"kind": "photograph", "landmark": "green-1"},
    {"kind": "waypoints", "points": [[2, 1], [3, 2], [4, 3], [4.5, 2.5]], "radius_m": 0.2},
    {"kind": "no_collision"},
    {"kind": "max_scripts", "count": 60},
    {"kind": "within", "seconds": 3600},
]


def synthetic_entries(
    run_id: int, messages: int
) -> tuple[list[dict[str, Any]], list[tuple[float, str]], list[float]]:
    """Rows of one run: poses wandering the yard's south half, events, uplinks (in time)."""
    poses: list[dict[str, Any]] = []
    events: list[tuple[float, str]] = []
    uplinks: list[float] = []
    for n in range(messages):
        t = T0 + 0.2 * n
        kind = n % 20
        if kind < 14:
            x = 1.0 + 3.5 * (0.5 + 0.5 * math.sin(n / 90))
            y = 1.0 + 1.5 * (0.5 + 0.5 * math.sin(n / 55))
            poses.append(
                {
                    "run_id": run_id,
                    "t": t,
                    "source": "truth",
                    "x": x,
                    "y": y,
                    "theta": (n / 40) % (2 * math.pi),
                    "sigma_xy": 0.0,
                    "sigma_theta": 0.0,
                }
            )
        elif kind < 19:
            what = "capture" if kind == 18 else "step_done"
            events.append((t, what))
        else:
            uplinks.append(t)
    return poses, events, uplinks


def record_of(run_id: int, messages: int) -> RunRecord:
    poses, events, uplinks = synthetic_entries(run_id, messages)
    record = RunRecord(run_id, T0, T0 + 0.2 * messages + 1, simulated=True)
    record.poses = [
        PoseSample(p["t"], p["x"], p["y"], p["theta"], PoseSource.truth, i)
        for i, p in enumerate(poses)
    ]
    record.events = [
        RoverEvent(t, f"r{run_id}d{i}", kind, camera="front", pose=(4.5, 6.0, math.pi / 2))
        for i, (t, kind) in enumerate(events)
    ]
    record.uplinks = [
        Uplink(t, f"r{run_id}u{i}", "/marsyard/script") for i, t in enumerate(uplinks)
    ]
    return record


def per_message_us(messages: int, repeats: int = 30) -> float:
    mini = yard_map(
        json.loads(
            (
                Path(__file__).resolve().parents[1] / "localization" / "yards" / "mini.json"
            ).read_text()
        )
    )
    objectives = parse_objectives(CHECKED)
    record = record_of(1, messages)
    entries = record.entries()
    samples = []
    for _ in range(repeats):
        checker = Checker(objectives, mini, started=record.started, pose_source=PoseSource.truth)
        start = time.perf_counter()
        for entry in entries:
            checker.feed(entry)
        checker.finish(record.ended or 0.0)
        samples.append((time.perf_counter() - start) / len(entries) * 1e6)
    return statistics.median(samples)


def _when(t: float) -> dt.datetime:
    return dt.datetime.fromtimestamp(t, dt.UTC)


async def seed(
    db: Database, settings: Settings, students: int, missions: int, messages: int
) -> tuple[User, int]:
    await sync_shipped_yards(db)
    hasher = hasher_for(settings)
    async with db.transaction() as session:
        teacher = await create_user(
            session,
            hasher,
            None,
            UserCreate(username="bench-teacher", password="bench-password-1", role=Role.teacher),
        )
        pupils = [
            await create_user(
                session,
                hasher,
                None,
                UserCreate(
                    username=f"pupil{n:02d}", password="bench-password-1", role=Role.student
                ),
            )
            for n in range(students)
        ]
        mini = await session.scalar(select(Yard).where(Yard.name == "mini"))
        assert mini is not None
        rover = Rover(name="bench-rover", yard_id=mini.id, school_id=1, token_hash="0" * 64)
        school_class = SchoolClass(school_id=1, name="Bench class")
        session.add_all([rover, school_class])
        await session.flush()
        session.add_all([ClassMember(class_id=school_class.id, user_id=p.id) for p in pupils])
        made = []
        for n in range(missions):
            template = TEMPLATES[n % len(TEMPLATES)]
            teamsim = template.kind == "teamsim"
            mission = Mission(
                school_id=1,
                title=template.title,
                kind=MissionKind(template.kind),
                yard_id=mini.id,
                rover_id=None if teamsim else rover.id,
                uplink_delay_s=template.uplink_delay_s,
                downlink_delay_s=template.downlink_delay_s,
                windows=template.windows,
                params=template.params,
                objectives=template.objectives,
                template=template.slug,
            )
            session.add(mission)
            made.append(mission)
        await session.flush()
        session.add_all([MissionClass(mission_id=m.id, class_id=school_class.id) for m in made])
        runs = [
            Run(
                mission_id=m.id,
                rover_id=None,
                user_id=p.id,
                status=RunStatus.ended,
                started_at=_when(T0),
                ended_at=_when(T0 + 0.2 * messages + 1),
            )
            for p in pupils
            for m in made
        ]
        session.add_all(runs)
        await session.flush()
        run_ids, class_id = [r.id for r in runs], school_class.id
    for run_id in run_ids:
        poses, events, uplinks = synthetic_entries(run_id, messages)
        rows = []
        for seq, (t, kind) in enumerate(events, 1):
            msg = {
                "kind": kind,
                "command_id": "c1",
                "message": "",
                "camera": "front",
                "pose": {"x": 4.5, "y": 6.0, "theta": math.pi / 2},
            }
            payload = orjson.dumps(
                {"op": "publish", "topic": "/marsyard/events", "msg": msg, "id": f"r{run_id}d{seq}"}
            ).decode()
            rows.append(_message(run_id, Direction.down, seq, "/marsyard/events", t, payload))
        for seq, t in enumerate(uplinks, 1):
            rows.append(_message(run_id, Direction.up, seq, "/marsyard/script", t, "{}"))
        async with db.transaction() as session:
            await session.execute(insert(RunPose), poses)
            await session.execute(insert(LinkMessage), rows)
    return teacher, class_id


def _message(
    run_id: int, direction: Direction, seq: int, topic: str, t: float, payload: str
) -> dict[str, Any]:
    priority = Priority.event if direction is Direction.down else Priority.command
    return {
        "run_id": run_id,
        "direction": direction,
        "seq": seq,
        "op": "publish",
        "topic": topic,
        "priority": priority,
        "payload": payload,
        "size_bytes": len(payload),
        "status": MessageStatus.delivered,
        "bypass": False,
        "sent_at": _when(t),
        "departed_at": _when(t),
        "due_at": _when(t + 1),
        "delivered_at": _when(t + 1),
        "note": "",
    }


async def class_recompute_s(
    students: int, missions: int, messages: int, repeats: int = 3
) -> tuple[float, float, int]:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "marsyard.db"
        url = f"sqlite+aiosqlite:///{path}"
        upgrade_to_head(url)
        settings = Settings(
            environment="test", data_dir=Path(folder), argon2_memory_kib=64, argon2_time_cost=1
        )
        db = Database(url, sqlite_synchronous="NORMAL")
        try:
            teacher, class_id = await seed(db, settings, students, missions, messages)
            times, cpu, rows = [], [], 0
            for _ in range(repeats):
                start, start_cpu = time.perf_counter(), time.process_time()
                async with db.transaction() as session:
                    results = await service.class_results(session, teacher, class_id)
                times.append(time.perf_counter() - start)
                cpu.append(time.process_time() - start_cpu)
                rows = results.total
        finally:
            await db.dispose()
    return min(times), min(cpu), rows


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--students", type=int, default=30)
    parser.add_argument("--missions", type=int, default=10)
    parser.add_argument("--messages", type=int, default=1000)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    per_message = per_message_us(args.messages)
    recompute, recompute_cpu, rows = asyncio.run(
        class_recompute_s(args.students, args.missions, args.messages)
    )
    figures = {
        "per_message_us": round(per_message, 2),
        "per_message_target_us": PER_MESSAGE_TARGET_US,
        "class_recompute_s": round(recompute, 3),
        "class_recompute_target_s": CLASS_TARGET_S,
        # this process's CPU time (the database's thread included): on a shared machine the
        # wall clock also counts the waits for a core
        "class_recompute_cpu_s": round(recompute_cpu, 3),
        "class_rows": rows,
        "runs": args.students * args.missions,
        "messages_per_run": args.messages,
    }
    if args.json:
        print(json.dumps(figures))
        return
    print(
        f"objective evaluation per message: {per_message:8.2f} us   (target < "
        f"{PER_MESSAGE_TARGET_US:g} us)"
    )
    print(
        f"class results recomputed ({args.students} students x {args.missions} missions x "
        f"{args.messages} messages): {recompute:6.2f} s   (target < {CLASS_TARGET_S:g} s)"
    )


if __name__ == "__main__":
    main()
