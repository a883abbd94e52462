"""The link's message types, as pydantic models with their rosbridge JSON form.

`Model.from_ros(dict)` validates a message as rosbridge carries it (strictly: a string is not
a number, a bool is not an int, NaN and infinity are refused) and raises `MessageError` naming
each bad field; `model.to_ros()` gives the JSON-ready dict back. Times are ROS 1 style
`{"secs", "nsecs"}` as roslibpy sends them (ROS 2's `{"sec", "nanosec"}` is accepted too);
`uint8[]` data travels base64-encoded, as rosbridge sends it. Standard messages ignore fields
they do not know and default the ones left out (as rosbridge does); the project's own
`marsyard_msgs` refuse unknown fields. `TOPICS` is DESIGN.md's topic table.
"""

from __future__ import annotations

import base64
import binascii
import builtins
import math
import re
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, Self

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_serializer,
    field_validator,
    model_validator,
)


class MessageError(ValueError):
    """A message failed validation; `.errors` lists (field path, problem) pairs."""

    def __init__(self, ros_type: str, errors: list[tuple[str, str]]) -> None:
        self.ros_type = ros_type
        self.errors = errors
        super().__init__(f"{ros_type}: " + "; ".join(f"{f}: {p}" for f, p in errors))


class RosMessage(BaseModel):
    """Base of every message: strict JSON types, finite numbers, tolerant of unknown fields."""

    model_config = ConfigDict(strict=True, allow_inf_nan=False, frozen=True, extra="ignore")
    ros_type: ClassVar[str] = ""

    @classmethod
    def from_ros(cls, data: Any) -> Self:
        """Validate a rosbridge JSON message (a dict); MessageError names each bad field."""
        try:
            return cls.model_validate(data)
        except ValidationError as error:
            problems = [
                (".".join(str(part) for part in item["loc"]) or "message", item["msg"])
                for item in error.errors()
            ]
            raise MessageError(cls.ros_type or cls.__name__, problems) from None

    def to_ros(self) -> dict[str, Any]:
        """The message as rosbridge JSON (plain dicts, lists, numbers, strings)."""
        return self.model_dump(mode="json")


class MarsyardMessage(RosMessage):
    """The project's own messages refuse unknown fields, so a misspelt field is an error."""

    model_config = ConfigDict(strict=True, allow_inf_nan=False, frozen=True, extra="forbid")


# ---- std_msgs, geometry_msgs ----


class Time(RosMessage):
    """A time stamp: whole seconds since the Unix epoch and nanoseconds (0..999999999)."""

    ros_type: ClassVar[str] = "time"
    secs: int = Field(default=0, ge=0)
    nsecs: int = Field(default=0, ge=0, le=999_999_999)

    @model_validator(mode="before")
    @classmethod
    def _ros2_names(cls, data: Any) -> Any:
        if isinstance(data, dict) and ("sec" in data or "nanosec" in data):
            return {"secs": data.get("sec", 0), "nsecs": data.get("nanosec", 0)}
        return data

    @classmethod
    def from_seconds(cls, seconds: float) -> Time:
        if not math.isfinite(seconds) or seconds < 0:
            raise ValueError(f"time must be finite and not negative, got {seconds!r}")
        whole = math.floor(seconds)
        nsecs = min(round((seconds - whole) * 1e9), 999_999_999)
        return cls(secs=whole, nsecs=nsecs)

    def to_seconds(self) -> float:
        return self.secs + self.nsecs * 1e-9


class Header(RosMessage):
    ros_type: ClassVar[str] = "std_msgs/Header"
    seq: int = Field(default=0, ge=0)
    stamp: Time = Time()
    frame_id: str = ""


class Vector3(RosMessage):
    ros_type: ClassVar[str] = "geometry_msgs/Vector3"
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0


class Twist(RosMessage):
    """Velocity: linear [m/s] and angular [rad/s] (a rover uses linear.x and angular.z)."""

    ros_type: ClassVar[str] = "geometry_msgs/Twist"
    linear: Vector3 = Vector3()
    angular: Vector3 = Vector3()


class Point(RosMessage):
    ros_type: ClassVar[str] = "geometry_msgs/Point"
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0


class Quaternion(RosMessage):
    ros_type: ClassVar[str] = "geometry_msgs/Quaternion"
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    w: float = 1.0

    @classmethod
    def from_yaw(cls, yaw_rad: float) -> Quaternion:
        """A rotation of `yaw_rad` [rad] about z (counter-clockwise from east)."""
        return cls(z=math.sin(yaw_rad / 2), w=math.cos(yaw_rad / 2))

    def yaw(self) -> float:
        """The rotation about z [rad, -pi..pi]."""
        return math.atan2(2 * (self.w * self.z + self.x * self.y), 1 - 2 * (self.y**2 + self.z**2))


class Pose(RosMessage):
    ros_type: ClassVar[str] = "geometry_msgs/Pose"
    position: Point = Point()
    orientation: Quaternion = Quaternion()


class PoseStamped(RosMessage):
    ros_type: ClassVar[str] = "geometry_msgs/PoseStamped"
    header: Header = Header()
    pose: Pose = Pose()


class Pose2D(RosMessage):
    """A planar pose: x, y [m] and theta [rad, counter-clockwise from east]."""

    ros_type: ClassVar[str] = "geometry_msgs/Pose2D"
    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0


Covariance = list[float]


def _covariance() -> Any:
    """A 6x6 row-major covariance field, zeros by default (a fresh field for each model)."""
    return Field(default_factory=lambda: [0.0] * 36, min_length=36, max_length=36)


class PoseWithCovariance(RosMessage):
    """A pose and its 6x6 row-major covariance (x, y, z, roll, pitch, yaw)."""

    ros_type: ClassVar[str] = "geometry_msgs/PoseWithCovariance"
    pose: Pose = Pose()
    covariance: Covariance = _covariance()


class TwistWithCovariance(RosMessage):
    ros_type: ClassVar[str] = "geometry_msgs/TwistWithCovariance"
    twist: Twist = Twist()
    covariance: Covariance = _covariance()


class PoseWithCovarianceStamped(RosMessage):
    ros_type: ClassVar[str] = "geometry_msgs/PoseWithCovarianceStamped"
    header: Header = Header()
    pose: PoseWithCovariance = PoseWithCovariance()


class Odometry(RosMessage):
    ros_type: ClassVar[str] = "nav_msgs/Odometry"
    header: Header = Header()
    child_frame_id: str = ""
    pose: PoseWithCovariance = PoseWithCovariance()
    twist: TwistWithCovariance = TwistWithCovariance()


class CompressedImage(RosMessage):
    """A compressed picture; `data` holds the raw bytes here and base64 on the wire."""

    ros_type: ClassVar[str] = "sensor_msgs/CompressedImage"
    header: Header = Header()
    format: str = "jpeg"
    data: bytes = b""

    @field_validator("data", mode="before")
    @classmethod
    def _decode(cls, value: Any) -> Any:
        if isinstance(value, str):
            try:
                return base64.b64decode(value, validate=True)
            except (binascii.Error, ValueError):
                raise ValueError("expected base64 text") from None
        if isinstance(value, list) and all(type(v) is int and 0 <= v < 256 for v in value):
            return bytes(value)  # rosbridge's other encoding of uint8[]
        return value

    @field_serializer("data")
    def _encode(self, value: bytes) -> str:
        return base64.b64encode(value).decode("ascii")


# ---- marsyard_msgs ----

ScriptOp = Literal["forward", "back", "turn", "goto", "face", "speed", "wait", "capture", "scan"]
ARG_COUNTS: dict[str, int] = {
    "forward": 1,
    "back": 1,
    "turn": 1,
    "goto": 2,
    "face": 1,
    "speed": 1,
    "wait": 1,
    "capture": 0,
    "scan": 0,
}


class ScriptStep(MarsyardMessage):
    """One expanded step: 0-based index, 1-based source line, operation and arguments.

    args by op: forward/back [distance m], turn [angle deg, left +], goto [x m, y m],
    face [heading deg], speed [m/s], wait [s], capture/scan []; camera: capture's camera
    ("" for the default).
    """

    ros_type: ClassVar[str] = "marsyard_msgs/ScriptStep"
    index: int = Field(ge=0)
    line: int = Field(ge=1)
    op: ScriptOp
    args: list[float] = Field(default_factory=list)
    camera: str = ""

    @model_validator(mode="after")
    def _arity(self) -> Self:
        wanted = ARG_COUNTS[self.op]
        if len(self.args) != wanted:
            raise ValueError(f"args: '{self.op}' takes {wanted} argument(s), got {len(self.args)}")
        if self.camera and self.op != "capture":
            raise ValueError("camera: only 'capture' takes a camera")
        return self


class Script(MarsyardMessage):
    """A script for the rover: its id, its text and the text's expansion into steps.

    priority 0..100 places it in the rover's command pool (a higher one preempts a running
    script); preempt says what becomes of the scripts it preempts: "resume" them when it is
    done, or "cancel" them (a priority-100 script with no steps and "cancel" is a stop).
    """

    ros_type: ClassVar[str] = "marsyard_msgs/Script"
    id: str = Field(min_length=1, max_length=128)
    text: str
    steps: list[ScriptStep] = Field(default_factory=list)
    priority: int = Field(default=50, ge=0, le=100)
    preempt: Literal["resume", "cancel"] = "resume"


EventKind = Literal[
    "script_started",
    "script_done",
    "script_failed",
    "step_started",
    "step_done",
    "step_failed",
    "pool_changed",
    "refused",
    "emergency_stop",
    "capture",
]
PoolStatus = Literal["pending", "active", "preempted", "complete", "cancelled"]


class Event(MarsyardMessage):
    """Something the rover did: a step started/done/failed, a pool change, a refusal.

    step is the 0-based step index (-1: not about a step), line the script line (0: none);
    status is the command's pool status after a `pool_changed` ("" otherwise); camera names
    the camera of a `capture` (whose picture goes out on that camera's topic); pose is the
    rover's own best estimate when the event happened (zeros when it has none).
    """

    ros_type: ClassVar[str] = "marsyard_msgs/Event"
    kind: EventKind
    command_id: str = ""
    step: int = Field(default=-1, ge=-1)
    line: int = Field(default=0, ge=0)
    message: str = ""
    status: PoolStatus | Literal[""] = ""
    priority: int = Field(default=0, ge=0, le=100)
    stamp: Time = Time()
    camera: str = ""
    pose: Pose2D = Pose2D()


class EmergencyStop(MarsyardMessage):
    """A teacher's emergency stop: the server sends it past the delay line, at once."""

    ros_type: ClassVar[str] = "marsyard_msgs/EmergencyStop"
    stamp: Time = Time()
    reason: str = ""
    issued_by: str = ""


class PoolEntry(MarsyardMessage):
    ros_type: ClassVar[str] = "marsyard_msgs/PoolEntry"
    command_id: str = Field(min_length=1)
    kind: str = Field(min_length=1)  # "script", "teleop", ...
    priority: int = Field(ge=0, le=100)
    status: PoolStatus


class RoverStatus(MarsyardMessage):
    """The rover's health: battery, whether it is localized, and its command pool."""

    ros_type: ClassVar[str] = "marsyard_msgs/RoverStatus"
    stamp: Time = Time()
    battery_voltage: float = Field(ge=0)
    battery_percentage: float = Field(ge=0, le=100)
    health: Literal["ok", "warning", "error"] = "ok"
    health_message: str = ""
    localized: bool = False
    active_command_id: str = ""
    pool: list[PoolEntry] = Field(default_factory=list)


class LinkLine(MarsyardMessage):
    """One direction of the link: delay [s], window state, next change (zero time: none)."""

    ros_type: ClassVar[str] = "marsyard_msgs/LinkLine"
    delay_s: float = Field(ge=0)
    open: bool = True
    next_change: Time = Time()
    bandwidth_bps: float = Field(default=0.0, ge=0)  # 0: unlimited


class InFlight(MarsyardMessage):
    ros_type: ClassVar[str] = "marsyard_msgs/InFlight"
    id: str = Field(min_length=1)
    topic: str = Field(min_length=1)
    direction: Literal["up", "down"]
    due: Time


class LinkState(MarsyardMessage):
    """The link as the server sees it, sent undelayed: both lines and what is in flight."""

    ros_type: ClassVar[str] = "marsyard_msgs/LinkState"
    stamp: Time = Time()
    uplink: LinkLine
    downlink: LinkLine
    in_flight: list[InFlight] = Field(default_factory=list)


# ---- the topic table ----

Direction = Literal["up", "down", "link"]


@dataclass(frozen=True)
class TopicSpec:
    """A standard topic: its name (NAME is a camera name), ROS type and direction."""

    name: str
    type: str
    direction: Direction
    model: builtins.type[RosMessage]

    def matches(self, topic: str) -> bool:
        if "NAME" not in self.name:
            return topic == self.name
        prefix, suffix = self.name.split("NAME")
        middle = topic[len(prefix) : len(topic) - len(suffix)]
        return (
            topic.startswith(prefix)
            and topic.endswith(suffix)
            and len(topic) > len(prefix) + len(suffix)
            and CAMERA_NAME.fullmatch(middle) is not None
        )


CAMERA_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_\-]{0,63}")
TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec("/cmd_vel", "geometry_msgs/Twist", "up", Twist),
    TopicSpec("/marsyard/script", "marsyard_msgs/Script", "up", Script),
    TopicSpec("/odom", "nav_msgs/Odometry", "down", Odometry),
    TopicSpec(
        "/localization/pose",
        "geometry_msgs/PoseWithCovarianceStamped",
        "down",
        PoseWithCovarianceStamped,
    ),
    TopicSpec(
        "/camera/NAME/image/compressed", "sensor_msgs/CompressedImage", "down", CompressedImage
    ),
    TopicSpec("/marsyard/events", "marsyard_msgs/Event", "down", Event),
    TopicSpec("/marsyard/status", "marsyard_msgs/RoverStatus", "down", RoverStatus),
    TopicSpec("/marsyard/link", "marsyard_msgs/LinkState", "link", LinkState),
    # a simulated rover's true pose: for teachers and tests, never fed to the localizer
    TopicSpec("/sim/ground_truth", "geometry_msgs/PoseStamped", "down", PoseStamped),
)
# the server's own bypass for a teacher's stop (not a delayed topic, so not in the table)
ESTOP_TOPIC = TopicSpec("/marsyard/estop", "marsyard_msgs/EmergencyStop", "up", EmergencyStop)
MESSAGE_TYPES: dict[str, type[RosMessage]] = {
    model.ros_type: model
    for model in (
        Header,
        Vector3,
        Twist,
        Point,
        Quaternion,
        Pose,
        PoseStamped,
        Pose2D,
        PoseWithCovariance,
        TwistWithCovariance,
        PoseWithCovarianceStamped,
        Odometry,
        CompressedImage,
        ScriptStep,
        Script,
        Event,
        EmergencyStop,
        PoolEntry,
        RoverStatus,
        LinkLine,
        InFlight,
        LinkState,
    )
}


def camera_topic(camera: str) -> str:
    """The compressed-image topic of a camera ("front" -> "/camera/front/image/compressed").

    A ROS name holds no '-', so a yard camera named "north-east" is on
    /camera/north_east/image/compressed.
    """
    if not CAMERA_NAME.fullmatch(camera):
        raise ValueError(f"invalid camera name {camera!r}")
    return f"/camera/{camera.replace('-', '_')}/image/compressed"


def topic_spec(topic: str) -> TopicSpec | None:
    """The table's entry for a topic name, or None for a topic not in the table."""
    return next((spec for spec in TOPICS if spec.matches(topic)), None)


def parse_topic_message(topic: str, data: Any) -> RosMessage:
    """Validate a message published on a standard topic (KeyError if the topic is unknown)."""
    spec = topic_spec(topic)
    if spec is None:
        raise KeyError(topic)
    return spec.model.from_ros(data)
