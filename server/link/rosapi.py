"""rosapi, answered for one run socket as a ROS 1 rosbridge server answers it.

Foxglove and Lichtblick (their "Rosbridge" connection) call `/rosapi/topics_and_raw_types`
on connecting and every few seconds, take each topic's full definition, detect ROS 1 by the
`rosgraph_msgs/Log` type of `/rosout`, and draw their graph from `/rosapi/nodes` and
`/rosapi/node_details`. `RunGraph` is what a run carries now: the topics its rover advertised
and subscribed, the down topics that already came off its delay line, the server's own
`/marsyard/link` and `/rosout`, and the services. `answer(op, graph, now)` is a core that does
no I/O; `run_graph(hub, link)` reads the hub. A type without a `.msg` file in the project has
an empty definition ("" as rosapi gives for a type it cannot load), never an invented one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from rover_agent import definitions
from rover_agent.definitions import PRIMITIVES, MissingDefinition
from server.link import protocol as p
from server.link.hub import Hub
from server.link.runlink import RunLink
from server.link.topics import LINK_TOPIC, LINK_TYPE, SEND_SCRIPT_SERVICE, rule_for

ROSOUT_TOPIC = "/rosout"
ROSOUT_TYPE = "rosgraph_msgs/Log"
SERVER_NODE = "/marsyard_server"
ROVER_NODE = "/rover"
TEAMSIM_NODE = "/teamsim"
# a run without a rover (a team simulation) is played by the server: what it carries
PLAYED_TOPICS = {"/teamsim/state": "down", "/marsyard/events": "down", "/teamsim/command": "up"}
SERVICES: dict[str, str] = {
    name: f"rosapi/{kind}"
    for name, kind in {
        "/rosapi/topics": "Topics",
        "/rosapi/topics_for_type": "TopicsForType",
        "/rosapi/topics_and_raw_types": "TopicsAndRawTypes",
        "/rosapi/topic_type": "TopicType",
        "/rosapi/publishers": "Publishers",
        "/rosapi/subscribers": "Subscribers",
        "/rosapi/message_details": "MessageDetails",
        "/rosapi/services": "Services",
        "/rosapi/service_type": "ServiceType",
        "/rosapi/nodes": "Nodes",
        "/rosapi/node_details": "NodeDetails",
        "/rosapi/get_time": "GetTime",
    }.items()
}
SERVICES[SEND_SCRIPT_SERVICE] = "marsyard_msgs/SendScript"


@dataclass
class Node:
    publishing: dict[str, str] = field(default_factory=dict)  # topic -> type
    subscribing: dict[str, str] = field(default_factory=dict)
    services: dict[str, str] = field(default_factory=dict)  # service -> type


@dataclass
class RunGraph:
    """The nodes of a run, by name: the server's, and its rover's (or the team simulation's)."""

    nodes: dict[str, Node]

    def topics(self) -> dict[str, str]:
        """Every topic with a publisher or a subscriber, sorted, with its type."""
        found: dict[str, str] = {}
        for node in self.nodes.values():
            found.update(node.publishing)
            found.update(node.subscribing)
        return dict(sorted(found.items()))

    def services(self) -> dict[str, str]:
        found: dict[str, str] = {}
        for node in self.nodes.values():
            found.update(node.services)
        return dict(sorted(found.items()))


def _type_of(topic: str) -> str:
    rule = rule_for(topic)
    return rule.type if rule else ""


def run_graph(hub: Hub, link: RunLink, hidden: frozenset[str] = frozenset()) -> RunGraph:
    """What the run carries now, from the hub's state (the rover's advertisements, the
    telemetry that came off the delay line), less the `hidden` topics (those this viewer may
    not subscribe to)."""
    server = Node(
        publishing={LINK_TOPIC: LINK_TYPE, ROSOUT_TOPIC: ROSOUT_TYPE}, services=dict(SERVICES)
    )
    nodes = {SERVER_NODE: server}
    if link.rover_id is None:
        played = Node()
        for topic, direction in PLAYED_TOPICS.items():
            side = played.publishing if direction == "down" else played.subscribing
            side[topic] = _type_of(topic)
        nodes[TEAMSIM_NODE] = played
        return RunGraph(nodes)
    rover = Node()
    for topic in hub.latest(link.run_id):
        rover.publishing[topic] = _type_of(topic)
    connection = hub.rovers.get(link.rover_id)
    if connection is not None:
        rover.publishing.update(getattr(connection, "advertised", {}))
        rover.services.update(getattr(connection, "services", {}))
        for key in connection.subscriptions:
            if key.startswith("/"):  # its command topics (not the estop, not its services)
                rover.subscribing[key] = _type_of(key)
    for topic in hidden:
        rover.publishing.pop(topic, None)
    nodes[ROVER_NODE] = rover
    return RunGraph(nodes)


def topic_type(hub: Hub, link: RunLink, topic: str) -> str | None:
    """The type a run's topic carries: as its rover advertised it, else the topic table's."""
    return run_graph(hub, link).topics().get(topic) or _type_of(topic) or None


def full_text(ros_type: str) -> str:
    try:
        return definitions.full_text(ros_type)
    except MissingDefinition:
        return ""


def _example(kind: str, array_length: int) -> str:
    if array_length >= 0:
        return "[]"
    if kind in ("string",):
        return ""
    if kind == "bool":
        return "False"
    if kind in ("float32", "float64"):
        return "0.0"
    if kind in PRIMITIVES and kind not in ("time", "duration"):
        return "0"
    return "{}"


def type_definitions(ros_type: str) -> list[dict[str, Any]]:
    """rosapi's TypeDef list: the type and every type it uses (empty for an unknown type)."""
    try:
        names = [ros_type, *definitions.all_dependencies(ros_type)]
        parsed = [(name, definitions.parse(name)) for name in names]
    except MissingDefinition:
        return []
    return [
        {
            "type": name,
            "fieldnames": [f.name for f in fields],
            "fieldtypes": [f.type for f in fields],
            "fieldarraylen": [f.array_length for f in fields],
            "examples": [_example(f.type, f.array_length) for f in fields],
            "constnames": [c.name for c in constants],
            "constvalues": [c.value for c in constants],
        }
        for name, (fields, constants) in parsed
    ]


def _arg(op: p.CallService, name: str) -> str:
    value = op.args.get(name, "") if isinstance(op.args, dict) else ""
    return value if isinstance(value, str) else ""


def answer(op: p.CallService, graph: RunGraph, now: float) -> str:
    """The service_response frame for a `/rosapi/...` call."""
    values = _values(op, graph, now)
    if values is None:
        values, result = {"error": f"{op.service} is not available here"}, False
    else:
        result = True
    return p.encode_service_response(op.service, values, result, op.id)


def _values(op: p.CallService, graph: RunGraph, now: float) -> dict[str, Any] | None:
    name = op.service.removeprefix("/rosapi/")
    topics = graph.topics()
    if name == "topics":
        return {"topics": list(topics), "types": list(topics.values())}
    if name == "topics_and_raw_types":
        return {
            "topics": list(topics),
            "types": list(topics.values()),
            "typedefs_full_text": [full_text(kind) for kind in topics.values()],
        }
    if name == "topics_for_type":
        wanted = _arg(op, "type")
        return {"topics": [topic for topic, kind in topics.items() if kind == wanted]}
    if name == "topic_type":
        return {"type": topics.get(_arg(op, "topic"), "")}
    if name in ("publishers", "subscribers"):
        side = "publishing" if name == "publishers" else "subscribing"
        topic = _arg(op, "topic")
        return {
            name: [
                node_name for node_name, node in graph.nodes.items() if topic in getattr(node, side)
            ]
        }
    if name == "message_details":
        return {"typedefs": type_definitions(_arg(op, "type"))}
    if name == "services":
        return {"services": list(graph.services())}
    if name == "service_type":
        return {"type": graph.services().get(_arg(op, "service"), "")}
    if name == "nodes":
        return {"nodes": list(graph.nodes)}
    if name == "node_details":
        node = graph.nodes.get(_arg(op, "node"), Node())
        return {
            "subscribing": sorted(node.subscribing),
            "publishing": sorted(node.publishing),
            "services": sorted(node.services),
        }
    if name == "get_time":
        secs = int(now)
        return {"time": {"secs": secs, "nsecs": int((now - secs) * 1e9)}}
    return None
