"""Rules of the objectives domain: who sees which verdicts and results, computed from the record.

Nothing is cached: verdicts are recomputed from the stored record on every request, so a
fixed objective re-grades every run, and each attempt (run) is graded alone.
A run's verdicts are seen by whoever sees the run. A class's results: its school's teachers
and admins see every student; a member sees only their own rows; anyone else gets 404.
"""

from __future__ import annotations

import csv
import datetime as dt
import io
import time
from collections.abc import Sequence
from dataclasses import dataclass

from sqlalchemy.ext.asyncio import AsyncSession

from server.accounts.models import User
from server.classes.service import can_manage_class, get_visible_class
from server.missions.models import Mission
from server.objectives import repository
from server.objectives.checker import Status, Verdict, check_run, met_count
from server.objectives.language import parse_objectives
from server.objectives.record import SCRIPT_TOPICS, RunRecord
from server.objectives.repository import RunRow
from server.objectives.schemas import (
    CSV_COLUMNS,
    ClassResults,
    ObjectiveVerdict,
    ResultRow,
    RunObjectives,
    TemplateList,
    TemplatePublic,
)
from server.objectives.templates import TEMPLATES
from server.objectives.yardmap import YardMap, yard_map
from server.runs.service import get_run_for
from server.yards.models import Yard


@dataclass
class Graded:
    run: RunRow
    record: RunRecord
    verdicts: list[Verdict]

    @property
    def met(self) -> int:
        return met_count(self.verdicts)

    @property
    def scripts(self) -> int:
        return sum(uplink.topic in SCRIPT_TOPICS for uplink in self.record.uplinks)

    def time_s(self) -> float | None:
        if self.verdicts and all(v.status is Status.met for v in self.verdicts):
            return max(v.at or self.record.started for v in self.verdicts) - self.record.started
        if self.record.ended is None:
            return None
        return self.record.ended - self.record.started


def grade(mission: Mission, yard: YardMap, record: RunRecord, now: float) -> list[Verdict]:
    """The checker over one stored record (ended: every objective decided)."""
    return check_run(parse_objectives(mission.objectives), yard, record, now=now)


async def _grade_runs(
    session: AsyncSession, runs: Sequence[RunRow], missions: dict[int, tuple[Mission, Yard]]
) -> list[Graded]:
    simulated = {run.id: missions[run.mission_id][1].kind == "virtual" for run in runs}
    records = await repository.load_records(session, runs, simulated)
    maps = {mission_id: yard_map(yard.document) for mission_id, (_m, yard) in missions.items()}
    now = time.time()
    return [
        Graded(
            run,
            records[run.id],
            grade(missions[run.mission_id][0], maps[run.mission_id], records[run.id], now),
        )
        for run in runs
    ]


def _public(verdict: Verdict) -> ObjectiveVerdict:
    at = None if verdict.at is None else dt.datetime.fromtimestamp(verdict.at, dt.UTC)
    return ObjectiveVerdict(
        index=verdict.index,
        kind=verdict.kind,
        title=verdict.title,
        status=verdict.status,
        at=at,
        evidence=verdict.evidence,
        reason=verdict.reason,
    )


async def run_objectives(session: AsyncSession, user: User, run_id: int) -> RunObjectives:
    run, _access = await get_run_for(session, user, run_id)
    missions = await repository.mission_yards(session, [run.mission_id])
    (graded,) = await _grade_runs(session, [repository.run_row(run)], missions)
    return RunObjectives(
        run_id=run.id,
        mission_id=run.mission_id,
        run_status=run.status,
        met=graded.met,
        total=len(graded.verdicts),
        scripts=graded.scripts,
        uplinks=len(graded.record.uplinks),
        pose_source=None if (s := graded.record.pose_source()) is None else s.value,
        objectives=[_public(v) for v in graded.verdicts],
    )


def _best(attempts: list[Graded]) -> Graded | None:
    def key(g: Graded) -> tuple[int, float]:
        time_s = g.time_s()
        return (-g.met, time_s if time_s is not None else float("inf"))

    return min(attempts, key=key) if attempts else None


async def class_results(session: AsyncSession, user: User, class_id: int) -> ClassResults:
    school_class = await get_visible_class(session, user, class_id)
    students = await repository.class_students(session, class_id)
    if not can_manage_class(user, school_class):
        students = [(uid, name) for uid, name in students if uid == user.id]
    mission_ids = await repository.class_missions(session, class_id)
    missions = await repository.mission_yards(session, mission_ids)
    runs = await repository.runs_of(session, mission_ids, [uid for uid, _ in students])
    graded = await _grade_runs(session, runs, missions)
    by_pair: dict[tuple[int, int], list[Graded]] = {}
    for item in graded:
        by_pair.setdefault((item.run.user_id, item.run.mission_id), []).append(item)
    rows = []
    for user_id, username in students:
        for mission_id in mission_ids:
            mission = missions[mission_id][0]
            attempts = by_pair.get((user_id, mission_id), [])
            best = _best(attempts)
            total = len(mission.objectives)
            rows.append(
                ResultRow(
                    username=username,
                    user_id=user_id,
                    mission_id=mission_id,
                    mission_title=mission.title,
                    attempts=len(attempts),
                    best=None if best is None else best.met,
                    objectives=total,
                    complete=best is not None and total > 0 and best.met == total,
                    best_run_id=None if best is None else best.run.id,
                    time_s=None
                    if best is None or best.time_s() is None
                    else round(best.time_s() or 0.0, 3),
                    scripts=None if best is None else best.scripts,
                )
            )
    return ClassResults(class_id=class_id, items=rows, total=len(rows))


def results_csv(results: ClassResults) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\r\n")
    writer.writerow(CSV_COLUMNS)
    for row in results.items:
        values = row.model_dump()
        writer.writerow(["" if values[c] is None else values[c] for c in CSV_COLUMNS])
    return out.getvalue()


def list_templates() -> TemplateList:
    items = [
        TemplatePublic(
            slug=t.slug,
            title=t.title,
            teaches=t.teaches,
            description=t.description,
            yard=t.yard,
            kind=t.kind,
            uplink_delay_s=t.uplink_delay_s,
            downlink_delay_s=t.downlink_delay_s,
            windows=t.windows,
            params=t.params,
            objectives=t.objectives,
        )
        for t in TEMPLATES
    ]
    return TemplateList(items=items, total=len(items))
