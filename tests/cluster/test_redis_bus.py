"""The Redis bus between two processes' hubs (two buses here, one Redis): frames cross,
deliveries are confirmed by the receiving side, and a receiver's arrival is heard."""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections.abc import AsyncIterator

import pytest

from server.link.redis_bus import RedisBus
from tests.cluster.conftest import wait_for


@pytest.fixture
async def two_buses(redis_url: str) -> AsyncIterator[tuple[RedisBus, RedisBus]]:
    one, two = RedisBus(redis_url, ack_timeout_s=5.0), RedisBus(redis_url, ack_timeout_s=5.0)
    await one.start()
    await two.start()
    try:
        yield one, two
    finally:
        await one.stop()
        await two.stop()


async def test_frames_cross_in_order_and_not_back(two_buses: tuple[RedisBus, RedisBus]) -> None:
    one, two = two_buses
    here: list[str] = []
    there: list[tuple[str, bool]] = []
    appeared: list[str] = []
    one.on_receiver(appeared.append)
    one.subscribe("run:1:/odom", lambda frame, thin: here.append(frame))
    two.subscribe("run:1:/odom", lambda frame, thin: there.append((frame, thin)))
    await wait_for(lambda: "run:1:/odom" in appeared, what="the other process's receiver")
    for n in range(200):
        one.publish("run:1:/odom", f"odom {n}", True)
    await wait_for(lambda: len(there) == 200, what="200 frames across")
    assert there == [(f"odom {n}", True) for n in range(200)]
    assert here == [f"odom {n}" for n in range(200)]  # once: its own copy is skipped


async def test_a_delivery_is_confirmed_by_the_receiving_process(
    two_buses: tuple[RedisBus, RedisBus],
) -> None:
    one, two = two_buses
    answers: list[bool] = []
    one.deliver("rover:5:/cmd_vel", "nobody listens", answers.append)
    await wait_for(lambda: answers == [False], what="a 'no' with nobody listening")

    got: list[str] = []
    appeared: list[str] = []
    one.on_receiver(appeared.append)
    unsubscribe = two.subscribe("rover:5:/cmd_vel", lambda frame, thin: got.append(frame))
    await wait_for(lambda: "rover:5:/cmd_vel" in appeared, what="the receiver's arrival")
    one.deliver("rover:5:/cmd_vel", "go", answers.append)
    await wait_for(lambda: len(answers) == 2, what="the receiver's answer")
    assert answers == [False, True] and got == ["go"]

    # gone, but Redis still routes to its process for a moment: that process says no
    unsubscribe()
    one.deliver("rover:5:/cmd_vel", "stop", answers.append)
    await wait_for(lambda: len(answers) == 3, what="the answer after it left")
    assert answers[2] is False and got == ["go"]


async def test_a_connection_channel_reaches_its_one_receiver_anywhere(
    two_buses: tuple[RedisBus, RedisBus],
) -> None:
    one, two = two_buses
    there: list[str] = []
    appeared: list[str] = []
    one.on_receiver(appeared.append)
    two.subscribe("conn:b.1", lambda frame, thin: there.append(frame))
    await wait_for(lambda: "conn:b.1" in appeared, what="the connection's channel")
    answers: list[bool] = []
    one.deliver("conn:b.1", "a reply for process two's connection", answers.append)
    await wait_for(lambda: answers == [True], what="the connection's process answering")
    assert there == ["a reply for process two's connection"]


async def test_a_delivery_whose_confirmation_is_lost_is_resent_and_run_once(
    redis_url: str,
) -> None:
    """The owner's "took it" from the rover's process is lost: after `ack_timeout_s` the
    delivery counts as not taken and the hub sends it again, under the same message id. The
    rover (its real link core and brain) runs that id once: exactly once, end to end."""
    from localization.yard import load_yard
    from rover_agent.brain import Brain
    from rover_agent.config import RoverConfig
    from rover_agent.link import Inbound, LinkCore
    from rover_agent.script import ScriptLimits, parse_script

    owner, rovers_process = RedisBus(redis_url, ack_timeout_s=0.5), RedisBus(redis_url)
    await owner.start()
    await rovers_process.start()
    try:
        brain = Brain(RoverConfig.model_validate({}), load_yard("mini"), wall=lambda: 1000.0)
        core = LinkCore()
        answers: list[list[str]] = []

        def rover(frame: str, _thin: bool) -> None:
            item = core.receive(frame)
            assert isinstance(item, Inbound)
            answers.append([event.kind for event in brain.on_inbound(item, 0.0)])

        channel = "rover:1:/marsyard/script"
        appeared: list[str] = []
        owner.on_receiver(appeared.append)
        rovers_process.subscribe(channel, rover)
        await wait_for(lambda: channel in appeared, what="the rover's process subscribed")
        # the owner no longer hears confirmations: each one is lost on the way back
        await owner._pubsub.unsubscribe(owner._ack_channel)

        script = parse_script("forward 0.2", ScriptLimits()).to_message("s1")
        frame = json.dumps(
            {"op": "publish", "id": "r1u7", "topic": "/marsyard/script", "msg": script}
        )
        confirmed: list[bool] = []
        for attempt in (1, 2):  # the first try, and the hub's resend after a "no"
            owner.deliver(channel, frame, confirmed.append)
            await wait_for(lambda n=attempt: len(confirmed) == n, what=f"try {attempt} confirmed")
        await wait_for(lambda: len(answers) == 2, what="both tries reach the rover")
        assert confirmed == [False, False]  # as far as the owner knows, nothing arrived
        assert "pool_changed" in answers[0]
        assert answers[1] == []  # the same id again: already done, nothing runs twice
        assert len(brain.pool.commands) == 1
    finally:
        await owner.stop()
        await rovers_process.stop()


async def test_the_bus_stops_at_once_while_a_subscription_change_is_on_its_way(
    redis_url: str,
) -> None:
    """A server stops its bus right after its last receivers left (their unsubscribe still
    going to Redis): redis-py swallows the cancellation of that call, and the bus's tasks
    must end anyway, not wait for a wake-up that never comes (a stop took 15 s and more)."""
    for yields in range(3):  # the stop comes at a few points of the unsubscribe
        bus = RedisBus(redis_url)
        await bus.start()
        unsubscribe = bus.subscribe("run:1:/odom", lambda frame, thin: None)
        await wait_for(lambda b=bus: "run:1:/odom" in b._subscribed, what="subscribed in Redis")
        unsubscribe()
        for _ in range(yields):
            await asyncio.sleep(0)
        tasks = list(bus._tasks)
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(bus.stop(), 15)
        assert [task.get_name() for task in tasks if not task.done()] == []


async def test_a_resent_delivery_reaches_a_viewer_elsewhere_once(redis_url: str) -> None:
    """The owner delivers a run's event to a viewer on another process, and the "took it"
    is lost: the hub sends it again under the same message id (its key). The viewer's
    process took that key once: it confirms again and does not hand the frame on twice."""
    owner, viewers_process = RedisBus(redis_url, ack_timeout_s=0.5), RedisBus(redis_url)
    await owner.start()
    await viewers_process.start()
    try:
        channel = "run:1:/marsyard/event"
        seen: list[str] = []
        appeared: list[str] = []
        owner.on_receiver(appeared.append)
        viewers_process.subscribe(channel, lambda frame, _thin: seen.append(frame))
        await wait_for(lambda: channel in appeared, what="the viewer's process subscribed")
        await owner._pubsub.unsubscribe(owner._ack_channel)  # confirmations lost on the way

        frame = json.dumps({"op": "publish", "id": "r1d4", "topic": "/marsyard/event"})
        confirmed: list[bool] = []
        for attempt in (1, 2):  # the first try, and the hub's resend after a "no"
            owner.deliver(channel, frame, confirmed.append, "r1d4")
            await wait_for(lambda n=attempt: len(confirmed) == n, what=f"try {attempt} answered")
        await owner._pubsub.subscribe(owner._ack_channel)  # confirmations heard again
        while True not in confirmed:  # the hub tries until one is confirmed
            tries = len(confirmed) + 1
            owner.deliver(channel, frame, confirmed.append, "r1d4")
            await wait_for(lambda n=tries: len(confirmed) == n, what=f"try {tries} answered")
        assert seen == [frame]  # the viewer saw it once, however many tries

        # another message on the channel is not taken for the one before
        other = json.dumps({"op": "publish", "id": "r1d5", "topic": "/marsyard/event"})
        answers: list[bool] = []
        owner.deliver(channel, other, answers.append, "r1d5")
        await wait_for(lambda: len(answers) == 1, what="the next message answered")
        assert answers == [True] and seen == [frame, other]
    finally:
        await owner.stop()
        await viewers_process.stop()
