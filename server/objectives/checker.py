"""The objective checker: a core that does no I/O. A run's record in, one verdict per objective out.

Feed it the record's entries in time order (`feed`), tell it the time when nothing arrives
(`advance`), and `finish` it when the run ends: every objective still pending is then decided.
`check_run` does all three for a stored record. A verdict is `pending`, `met` (with when and
the evidence: message or pose ids) or `failed` (with why); once decided it never changes.

Goal objectives (reach, photograph, waypoints, milestone) are met by what the rover does;
budget objectives (within, max_scripts) are decided when the goals are all met, or fail as
soon as their bound is passed first; no_collision fails at the first touch, else is met at the
end. Poses come from one source (see `RunRecord.pose_source`); with the localizer's estimate a
position counts only if it holds `sigma_margin` standard deviations inside the region.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from server.objectives import language as lang
from server.objectives.evaluators import Evaluator, Region, evaluator_for
from server.objectives.record import (
    SCRIPT_TOPICS,
    Entry,
    PoseSample,
    PoseSource,
    RoverEvent,
    RunRecord,
    Uplink,
)
from server.objectives.verdicts import Status, Verdict
from server.objectives.yardmap import YardMap

PENDING, FAILED, TRUTH = (
    Status.pending,
    Status.failed,
    PoseSource.truth,
)  # looked up once: enum members are slow to reach


@dataclass(frozen=True)
class CheckParams:
    rover_radius_m: float = 0.15  # the rover's disc, for touching obstacles
    sigma_margin: float = 1.0  # how many standard deviations an estimate must hold inside
    capture_match_s: float = 0.5  # the true pose nearest a capture, at most this old


class Checker:
    """One run's objectives, checked as its record arrives."""

    def __init__(
        self,
        objectives: Sequence[lang.Objective],
        yard: YardMap,
        *,
        started: float,
        pose_source: PoseSource | None,
        params: CheckParams | None = None,
    ) -> None:
        self.params = params or CheckParams()
        self.started = started
        self.pose_source = pose_source
        self.verdicts = [Verdict(i, o.kind, o.title) for i, o in enumerate(objectives)]
        self._evaluators: list[Evaluator] = []
        self._budgets: list[tuple[lang.Within | lang.MaxScripts, Verdict]] = []
        self._goals: list[Verdict] = []
        self._collision: list[Verdict] = []
        for objective, verdict in zip(objectives, self.verdicts, strict=True):
            if isinstance(objective, lang.Within | lang.MaxScripts):
                self._budgets.append((objective, verdict))
            elif isinstance(objective, lang.NoCollision):
                self._collision.append(verdict)
            else:
                self._goals.append(verdict)
                self._evaluators.append(evaluator_for(objective, verdict, yard, self))
        self._open_goals = list(self._goals)
        self.yard = yard
        self.uplinks = 0
        self.scripts = 0
        self.now = started
        self.goals_met_at: float | None = None
        # the latest sample of each source, for pictures
        self.latest: dict[PoseSource, PoseSample] = {}
        self._touch = Region.touching(yard, self.params.rover_radius_m)
        self._watch_touch = bool(self._collision)
        # the earliest `within` deadline: past it, `advance` has something to decide
        self._deadline = min(
            (
                started + o.seconds
                for o, _v in self._budgets
                if isinstance(o, lang.Within) and o.seconds is not None
            ),
            default=math.inf,
        )

    # --- feeding --------------------------------------------------------------------------

    def feed(self, entry: Entry) -> None:
        # the busiest call of the domain (every entry of every run a results table grades):
        # plain type checks, the deadline test inline, budgets looked at only after a goal
        t = entry.t
        if t > self.now:
            self.now = t
            if t > self._deadline:
                self.advance(t)
        kind = type(entry)
        if kind is PoseSample:
            assert isinstance(entry, PoseSample)
            self.latest[entry.source] = entry
            if entry.source is not self.pose_source:
                return
            for evaluator in self._evaluators:
                evaluator.on_pose(entry)
            if self._watch_touch and entry.source is TRUTH and self._touch(entry):
                where = f"at ({entry.x:.2f}, {entry.y:.2f})"
                for verdict in self._collision:
                    verdict.fail(t, f"the rover touched an obstacle {where}", [entry.ref])
        elif kind is RoverEvent:
            assert isinstance(entry, RoverEvent)
            for evaluator in self._evaluators:
                evaluator.on_event(entry)
            if entry.kind == "collision" or (
                entry.kind == "step_failed" and "hit an obstacle" in entry.message
            ):
                for verdict in self._collision:
                    verdict.fail(t, f"the rover reported: {entry.message}", [entry.ref])
        else:
            assert isinstance(entry, Uplink)
            self._on_uplink(entry)
            return
        self._decide_budgets(t)

    def _on_uplink(self, uplink: Uplink) -> None:
        if self.goals_met_at is not None:
            return  # what is sent after the goals are met does not count against them
        self.uplinks += 1
        if uplink.topic in SCRIPT_TOPICS:
            self.scripts += 1
        for objective, verdict in self._budgets:
            if isinstance(objective, lang.Within):
                if objective.uplinks is not None and self.uplinks > objective.uplinks:
                    verdict.fail(
                        uplink.t,
                        f"uplink {self.uplinks} sent, at most {objective.uplinks}",
                        [uplink.ref],
                    )
            elif self.scripts > objective.count and uplink.topic in SCRIPT_TOPICS:
                verdict.fail(
                    uplink.t,
                    f"script {self.scripts} sent, at most {objective.count}",
                    [uplink.ref],
                )

    def advance(self, now: float) -> None:
        """Time has passed up to `now` (a `within` bound may run out)."""
        self.now = max(self.now, now)
        if self.goals_met_at is not None:
            return
        for objective, verdict in self._budgets:
            if isinstance(objective, lang.Within) and objective.seconds is not None:
                deadline = self.started + objective.seconds
                if now > deadline:
                    verdict.fail(deadline, f"not all met within {objective.seconds:g} s")

    def _decide_budgets(self, t: float) -> None:
        # only when a goal was decided since the last entry (this runs for every entry)
        if self.goals_met_at is not None or not self._goals:
            return
        still_open = [v for v in self._open_goals if v.status is PENDING]
        if len(still_open) == len(self._open_goals):
            return
        self._open_goals = still_open
        failed = [v for v in self._goals if v.status is FAILED]
        if failed:
            at = max(v.at or t for v in failed)
            for _objective, verdict in self._budgets:
                verdict.fail(at, "another objective failed")
            return
        if still_open:
            return
        self.goals_met_at = met_at = max(v.at or t for v in self._goals)
        evidence = [ref for v in self._goals for ref in v.evidence[-1:]]
        for _objective, verdict in self._budgets:
            verdict.meet(met_at, evidence)

    def finish(self, ended: float) -> None:
        """The run ended at `ended`: decide every objective still pending."""
        self.advance(ended)
        for evaluator in self._evaluators:
            evaluator.finish(ended)
        for verdict in self._collision:
            verdict.meet(ended, [])
        if not self._goals:  # budgets alone bound the whole run
            for objective, verdict in self._budgets:
                if isinstance(objective, lang.Within):
                    over = objective.uplinks is not None and self.uplinks > objective.uplinks
                    late = objective.seconds is not None and (
                        ended - self.started > objective.seconds
                    )
                    if not (over or late):
                        verdict.meet(ended, [])
                elif self.scripts <= objective.count:
                    verdict.meet(ended, [])
        for _objective, verdict in self._budgets:
            verdict.fail(ended, "the run ended before the other objectives were met")


def check_run(
    objectives: Sequence[lang.Objective],
    yard: YardMap,
    record: RunRecord,
    *,
    now: float | None = None,
    params: CheckParams | None = None,
) -> list[Verdict]:
    """The verdicts of a stored run: ended runs are decided in full, active ones up to `now`."""
    checker = Checker(
        objectives, yard, started=record.started, pose_source=record.pose_source(), params=params
    )
    for entry in record.entries():
        checker.feed(entry)
    if record.ended is not None:
        checker.finish(record.ended)
    elif now is not None:
        checker.advance(now)
    return checker.verdicts


def met_count(verdicts: Sequence[Verdict]) -> int:
    return sum(v.status is Status.met for v in verdicts)
