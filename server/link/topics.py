"""Which topics and services cross the link, in which direction, and how they are treated.

Commands (up) and events (down) are durable and never thinned; telemetry and camera frames pass
the same delay lines in memory and may be thinned (newest wins) for a slow viewer.
"""

from __future__ import annotations

import enum
import functools
import re
from dataclasses import dataclass


class Direction(enum.StrEnum):
    up = "up"  # Earth to rover
    down = "down"  # rover to Earth


class Priority(enum.StrEnum):
    command = "command"
    event = "event"
    telemetry = "telemetry"

    @property
    def durable(self) -> bool:
        return self is not Priority.telemetry


@dataclass(frozen=True)
class TopicRule:
    pattern: re.Pattern[str]
    direction: Direction
    priority: Priority
    type: str


def _rule(pattern: str, direction: Direction, priority: Priority, kind: str) -> TopicRule:
    return TopicRule(re.compile(pattern), direction, priority, kind)


TOPIC_RULES: tuple[TopicRule, ...] = (
    _rule(r"^/cmd_vel$", Direction.up, Priority.command, "geometry_msgs/Twist"),
    _rule(r"^/marsyard/script$", Direction.up, Priority.command, "marsyard_msgs/Script"),
    _rule(r"^/odom$", Direction.down, Priority.telemetry, "nav_msgs/Odometry"),
    _rule(
        r"^/localization/pose$",
        Direction.down,
        Priority.telemetry,
        "geometry_msgs/PoseWithCovarianceStamped",
    ),
    _rule(
        r"^/camera/[A-Za-z0-9_-]{1,64}/image/compressed$",
        Direction.down,
        Priority.telemetry,
        "sensor_msgs/CompressedImage",
    ),
    _rule(r"^/marsyard/events$", Direction.down, Priority.event, "marsyard_msgs/Event"),
    _rule(r"^/marsyard/status$", Direction.down, Priority.telemetry, "marsyard_msgs/RoverStatus"),
    _rule(r"^/sim/ground_truth$", Direction.down, Priority.telemetry, "geometry_msgs/PoseStamped"),
    # the teamsim kind: a server-side simulation plays the rover (server/teamsim_host)
    _rule(r"^/teamsim/state$", Direction.down, Priority.telemetry, "marsyard_msgs/TeamState"),
    _rule(r"^/teamsim/command$", Direction.up, Priority.command, "marsyard_msgs/TeamCommand"),
)

# published by the server itself, undelayed
LINK_TOPIC = "/marsyard/link"
LINK_TYPE = "marsyard_msgs/LinkState"
# the emergency stop: reaches the rover at once, bypassing the delay line
ESTOP_TOPIC = "/marsyard/estop"
ESTOP_TYPE = "marsyard_msgs/EmergencyStop"
# a service the server answers itself: queue a script, answered at once with its id and due time
SEND_SCRIPT_SERVICE = "/marsyard/send_script"


# up messages that a client runs again if it gets them twice (a script, a service call),
# where a velocity setpoint got twice sets the same velocity again: a stock rosbridge client
# does not de-dupe ids, so their delivery is committed at once rather than riding in the next
# command's commit (server/link/writer.py, `marks_wait_s`), which a kill -9 could lose and
# send them again after the restart
RUN_AGAIN_IF_REPEATED = frozenset({"/marsyard/script"})


def run_again_if_repeated(topic: str, op: str) -> bool:
    return op == "call_service" or topic in RUN_AGAIN_IF_REPEATED


# what a simulated rover knows that a real one cannot: for the run's teachers only
TEACHER_ONLY_TOPICS = frozenset({"/sim/ground_truth"})

# up topics of a run without a rover, taken by the server-side player that checks them itself
PLAYED_UP_TOPICS = frozenset({"/teamsim/command"})


def up_channel(rover_id: int | None, run_id: int, topic: str) -> str:
    """The bus channel an up message is delivered on: the run's rover, or for a run without
    one (teamsim) the server-side component that plays it."""
    return f"rover:{rover_id}:{topic}" if rover_id is not None else f"sim:{run_id}:{topic}"


@functools.lru_cache(maxsize=4096)
def rule_for(topic: str) -> TopicRule | None:
    for rule in TOPIC_RULES:
        if rule.pattern.match(topic):
            return rule
    return None


def direction_of(topic: str) -> Direction | None:
    rule = rule_for(topic)
    return rule.direction if rule else None


def priority_of(topic: str) -> Priority:
    """Unknown topics (services) are treated as commands up and events down: never thinned."""
    rule = rule_for(topic)
    return rule.priority if rule else Priority.command


def viewer_may_subscribe(topic: str) -> bool:
    return topic == LINK_TOPIC or direction_of(topic) is Direction.down


def rover_may_subscribe(topic: str) -> bool:
    return topic == ESTOP_TOPIC or direction_of(topic) is Direction.up
