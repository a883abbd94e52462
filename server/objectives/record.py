"""A run's record as the checker reads it: pose samples, events and uplinks, in time order.

Times are seconds since the epoch on the server's clock (when the rover's message reached the
server, or when a command was sent up). `ref` is the evidence id a verdict names: the link's
message id (`r12d7`) for events and uplinks, `pose:<id>` for a stored pose sample.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field


class PoseSource(enum.StrEnum):
    truth = "truth"  # /sim/ground_truth: the simulator's true pose (simulated rovers)
    estimate = "estimate"  # /localization/pose: the rover's localizer, with its covariance
    odom = "odom"  # /odom: wheel odometry, a last resort


@dataclass(frozen=True, slots=True)
class PoseSample:
    t: float
    x: float
    y: float
    theta: float  # [rad]
    source: PoseSource
    id: int  # the stored sample's id
    sigma_xy: float = 0.0  # [m], the larger standard deviation of x and y
    sigma_theta: float = 0.0  # [rad]

    @property
    def ref(self) -> str:
        """The sample as evidence (made only when a verdict names it)."""
        return f"pose:{self.id}"


@dataclass(frozen=True, slots=True)
class RoverEvent:
    t: float
    ref: str
    kind: str
    message: str = ""
    camera: str = ""
    # the rover's own best pose at the event (x, y, theta); None: unknown
    pose: tuple[float, float, float] | None = None


@dataclass(frozen=True, slots=True)
class Uplink:
    t: float
    ref: str
    topic: str  # /marsyard/script, /cmd_vel, /teamsim/command


SCRIPT_TOPICS = frozenset({"/marsyard/script", "/teamsim/command"})

Entry = PoseSample | RoverEvent | Uplink


def trusted_source(present: set[PoseSource], simulated: bool) -> PoseSource | None:
    """The source the checker trusts of those recorded: the truth on a simulated rover, else
    the localizer's estimate, else odometry."""
    order = [PoseSource.truth, PoseSource.estimate, PoseSource.odom]
    if not simulated:
        order.remove(PoseSource.truth)
    return next((source for source in order if source in present), None)


@dataclass
class RunRecord:
    """Everything the checker needs of one run."""

    run_id: int
    started: float
    ended: float | None  # None: the run is still active
    simulated: bool  # a rover of a virtual yard: the true pose decides
    poses: list[PoseSample] = field(default_factory=list)
    events: list[RoverEvent] = field(default_factory=list)
    uplinks: list[Uplink] = field(default_factory=list)

    def pose_source(self) -> PoseSource | None:
        return trusted_source({sample.source for sample in self.poses}, self.simulated)

    def entries(self) -> list[Entry]:
        """Every entry in time order (stable: poses, then events, then uplinks at one time)."""
        merged: list[Entry] = [*self.poses, *self.events, *self.uplinks]
        merged.sort(key=lambda entry: entry.t)
        return merged
