"""One evaluator per goal objective: it watches the record's entries and decides its verdict.

Evaluators hold a reference to their `Checker` for what they share: the parameters, the yard
and the latest pose of each source (a picture is placed by the pose nearest it).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

from server.objectives import language as lang
from server.objectives.geometry import (
    distance_to_polygon,
    distance_to_segment,
    inside_polygon,
    segment_hits_polygon,
    wrap,
)
from server.objectives.record import PoseSample, PoseSource, RoverEvent
from server.objectives.verdicts import Status, Verdict
from server.objectives.yardmap import Landmark, YardMap

if TYPE_CHECKING:
    from server.objectives.checker import Checker

PENDING = Status.pending

# an AprilTag reads from at most this far off its face
TAG_VIEW_LIMIT = math.radians(75.0)


class Evaluator(Protocol):
    def on_pose(self, sample: PoseSample) -> None: ...
    def on_event(self, event: RoverEvent) -> None: ...
    def finish(self, ended: float) -> None: ...


@dataclass(frozen=True)
class Region:
    """A disc (x, y, radius) or a polygon zone; `holds(sample, margin)` says whether the
    sample is inside by at least `margin` [m]."""

    x: float = 0.0
    y: float = 0.0
    radius: float = 0.0
    zone: tuple[tuple[float, float], ...] | None = None

    def holds(self, sample: PoseSample, margin: float) -> bool:
        if self.zone is None:
            return math.hypot(sample.x - self.x, sample.y - self.y) <= self.radius - margin
        if not inside_polygon(sample.x, sample.y, self.zone):
            return False
        return margin <= 0 or distance_to_boundary(sample.x, sample.y, self.zone) >= margin

    @staticmethod
    def touching(yard: YardMap, radius: float) -> Callable[[PoseSample], bool]:
        """Whether the rover's disc at a sample touches an obstacle or a wall of `yard`."""
        width, height = yard.size
        # each obstacle's bounding box grown by the radius: most samples are far from all
        boxes = [
            (
                min(x for x, _ in o.polygon) - radius,
                min(y for _, y in o.polygon) - radius,
                max(x for x, _ in o.polygon) + radius,
                max(y for _, y in o.polygon) + radius,
                o.polygon,
            )
            for o in yard.obstacles
        ]
        walled = width > 0 and height > 0

        def touches(sample: PoseSample) -> bool:
            x, y = sample.x, sample.y
            if walled and not (radius <= x <= width - radius and radius <= y <= height - radius):
                return True
            for x0, y0, x1, y1, polygon in boxes:
                if x0 < x < x1 and y0 < y < y1 and distance_to_polygon(x, y, polygon) < radius:
                    return True
            return False

        return touches


def distance_to_boundary(x: float, y: float, zone: tuple[tuple[float, float], ...]) -> float:
    n = len(zone)
    return min(distance_to_segment(x, y, zone[i], zone[(i + 1) % n]) for i in range(n))


def region_of(objective: lang.Reach, yard: YardMap) -> Region:
    if objective.zone is not None:
        return Region(zone=tuple((float(x), float(y)) for x, y in objective.zone))
    if objective.landmark is not None:
        mark = yard.landmarks[objective.landmark]
        return Region(mark.x, mark.y, objective.radius_m)
    assert objective.x is not None and objective.y is not None
    return Region(objective.x, objective.y, objective.radius_m)


def _margin(checker: Checker, sample: PoseSample) -> float:
    return checker.params.sigma_margin * sample.sigma_xy


class ReachEvaluator:
    def __init__(self, objective: lang.Reach, verdict: Verdict, yard: YardMap, checker: Checker):
        self.region = region_of(objective, yard)
        self.stay_s = objective.stay_s
        self.verdict = verdict
        self.checker = checker
        self.entered: PoseSample | None = None
        self.closest = math.inf

    def on_pose(self, sample: PoseSample) -> None:
        if self.verdict.status is not PENDING:
            return
        if self.region.zone is None:
            self.closest = min(
                self.closest, math.hypot(sample.x - self.region.x, sample.y - self.region.y)
            )
        if not self.region.holds(sample, _margin(self.checker, sample)):
            self.entered = None
            return
        if self.entered is None:
            self.entered = sample
        if sample.t - self.entered.t >= self.stay_s:
            self.verdict.meet(sample.t, dict.fromkeys([self.entered.ref, sample.ref]))

    def on_event(self, event: RoverEvent) -> None:
        return

    def finish(self, ended: float) -> None:
        if self.entered is not None:
            stayed = ended - self.entered.t
            self.verdict.fail(ended, f"stayed {stayed:.1f} s of {self.stay_s:g} s in the region")
        elif math.isfinite(self.closest):
            self.verdict.fail(ended, f"never reached the region (closest {self.closest:.2f} m)")
        else:
            self.verdict.fail(ended, "never reached the region")


class WaypointsEvaluator:
    def __init__(self, objective: lang.Waypoints, verdict: Verdict, checker: Checker) -> None:
        self.regions = [Region(float(x), float(y), objective.radius_m) for x, y in objective.points]
        self.verdict = verdict
        self.checker = checker
        self.visited: list[str] = []

    def on_pose(self, sample: PoseSample) -> None:
        if self.verdict.status is not PENDING:
            return
        region = self.regions[len(self.visited)]
        if region.holds(sample, _margin(self.checker, sample)):
            self.visited.append(sample.ref)
            if len(self.visited) == len(self.regions):
                self.verdict.meet(sample.t, self.visited)

    def on_event(self, event: RoverEvent) -> None:
        return

    def finish(self, ended: float) -> None:
        done, total = len(self.visited), len(self.regions)
        region = self.regions[min(done, total - 1)]
        self.verdict.fail(
            ended,
            f"visited {done} of {total} waypoints in order; next was ({region.x:g}, {region.y:g})",
            self.visited,
        )


@dataclass(frozen=True)
class _View:
    x: float
    y: float
    heading: float
    fov: float
    sigma_xy: float
    sigma_theta: float
    fixed: bool  # a yard camera, above the obstacles


class PhotographEvaluator:
    def __init__(
        self, objective: lang.Photograph, verdict: Verdict, yard: YardMap, checker: Checker
    ) -> None:
        self.objective = objective
        self.verdict = verdict
        self.yard = yard
        self.checker = checker
        self.pictures = 0
        self.miss = ""

    def on_pose(self, sample: PoseSample) -> None:
        return

    def on_event(self, event: RoverEvent) -> None:
        if event.kind != "capture" or self.verdict.status is not PENDING:
            return
        if self.objective.camera is not None and event.camera != self.objective.camera:
            return
        self.pictures += 1
        if self.objective.landmark is None:
            self.verdict.meet(event.t, [event.ref])
            return
        view = self._view(event)
        if view is None:
            self.miss = "the rover's pose at the picture is unknown"
            return
        mark = self.yard.landmarks[self.objective.landmark]
        problem = self._not_in_view(view, mark)
        if problem is None:
            self.verdict.meet(event.t, [event.ref])
        else:
            self.miss = problem

    def _view(self, event: RoverEvent) -> _View | None:
        fixed = self.yard.cameras.get(event.camera)
        if fixed is not None:
            return _View(fixed.x, fixed.y, fixed.heading, fixed.fov, 0.0, 0.0, True)
        fov = math.radians(self.objective.fov_deg)
        latest = self.checker.latest
        source = self.checker.pose_source
        sample = latest.get(source) if source is not None else None
        recent = sample is not None and event.t - sample.t <= self.checker.params.capture_match_s
        if source is PoseSource.truth and recent and sample is not None:
            return _View(sample.x, sample.y, sample.theta, fov, 0.0, 0.0, False)
        estimate = latest.get(PoseSource.estimate)
        sigma_xy = estimate.sigma_xy if estimate else 0.0
        sigma_theta = estimate.sigma_theta if estimate else 0.0
        if event.pose is not None and any(event.pose):
            x, y, theta = event.pose
            return _View(x, y, theta, fov, sigma_xy, sigma_theta, False)
        if recent and sample is not None:
            return _View(
                sample.x, sample.y, sample.theta, fov, sample.sigma_xy, sample.sigma_theta, False
            )
        return None

    def _not_in_view(self, view: _View, mark: Landmark) -> str | None:
        """None if `mark` is surely in the picture, else why not."""
        k = self.checker.params.sigma_margin
        distance = math.hypot(mark.x - view.x, mark.y - view.y)
        if distance > self.objective.max_range_m and not view.fixed:
            return f"{mark.id} was {distance:.2f} m away (at most {self.objective.max_range_m:g})"
        off = abs(wrap(math.atan2(mark.y - view.y, mark.x - view.x) - view.heading))
        margin = k * view.sigma_theta + math.atan2(k * view.sigma_xy, max(distance, 1e-6))
        if off + margin > view.fov / 2:
            return f"{mark.id} was {math.degrees(off):.0f} deg off the camera's axis"
        if mark.facing is not None:
            towards_camera = math.atan2(view.y - mark.y, view.x - mark.x)
            if abs(wrap(towards_camera - mark.facing)) > TAG_VIEW_LIMIT:
                return f"{mark.id} was seen from behind or edge-on"
        if not view.fixed:
            for obstacle in self.yard.obstacles:
                if obstacle.height >= mark.z and segment_hits_polygon(
                    (view.x, view.y), (mark.x, mark.y), obstacle.polygon
                ):
                    return f"an obstacle hid {mark.id}"
        return None

    def finish(self, ended: float) -> None:
        if self.pictures == 0:
            self.verdict.fail(ended, "no picture was taken" + self._which())
        else:
            count = f"{self.pictures} picture" + ("s" if self.pictures != 1 else "")
            self.verdict.fail(ended, f"{count}, none in view: {self.miss}")

    def _which(self) -> str:
        return f" with camera {self.objective.camera}" if self.objective.camera else ""


class MilestoneEvaluator:
    def __init__(self, objective: lang.Milestone, verdict: Verdict) -> None:
        self.words = lang.MILESTONES[objective.name]
        self.verdict = verdict

    def on_pose(self, sample: PoseSample) -> None:
        return

    def on_event(self, event: RoverEvent) -> None:
        if event.kind == "mission_phase" and event.message.startswith(self.words):
            self.verdict.meet(event.t, [event.ref])

    def finish(self, ended: float) -> None:
        self.verdict.fail(ended, f"the run ended before: {self.words}")


def evaluator_for(
    objective: lang.Objective, verdict: Verdict, yard: YardMap, checker: Checker
) -> Evaluator:
    if isinstance(objective, lang.Reach):
        return ReachEvaluator(objective, verdict, yard, checker)
    if isinstance(objective, lang.Waypoints):
        return WaypointsEvaluator(objective, verdict, checker)
    if isinstance(objective, lang.Photograph):
        return PhotographEvaluator(objective, verdict, yard, checker)
    if isinstance(objective, lang.Milestone):
        return MilestoneEvaluator(objective, verdict)
    raise TypeError(f"not a goal objective: {objective.kind}")
