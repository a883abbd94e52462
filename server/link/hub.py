"""The hub: routes rosbridge traffic between a run's viewers and its rover through delay lines.

It owns the process's scheduler and group writer, a cache of each run's link parameters and
of the run each rover drives, the connected rovers, the latest telemetry of each run (for a
viewer who connects later), the pending service calls, the frame encoder (each frame in a
viewer's form, once), and publishes `/marsyard/link` (LinkState) undelayed whenever a run's
link changes (coalesced to at most `LINK_STATE_MIN_S` apart). Deliveries go through the `Bus`.

The caches are kept until a change event on the bus (a run, its mission, a rover or a yard
changed through the server: see `server.core.change_events`) reads again what it touches;
with no event for `changes_fallback_s`, all of it is read again, for a change made behind
the server's back. An ended run is dropped once nothing of it is in flight and no viewer is
attached (`_prune`), and read again from the table if it is asked for later.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import time
import uuid
from collections import Counter, OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import orjson
from sqlalchemy import Table, insert
from sqlalchemy.ext.asyncio import AsyncSession
from sqlalchemy.orm import Session

from server.core.change_events import Change, ChangeWaiter, channel_of
from server.core.changes import note_write
from server.core.database import Database
from server.core.errors import AppError
from server.core.settings import Settings
from server.core.unit_of_work import after_commit
from server.link import repository
from server.link.bus import Bus, InProcessBus, bus_from_url
from server.link.delayline import DelayLine
from server.link.encodings import FrameEncoder
from server.link.lease import leases_for
from server.link.linkstate import link_state
from server.link.models import LinkMessage, MessageStatus
from server.link.protocol import StatusLevel as Level
from server.link.protocol import encode_publish, encode_service_response, encode_status
from server.link.quotas import Quotas
from server.link.runlink import LinkParameters, PendingCall, RunLink, item_from_row
from server.link.scheduler import Item, Scheduler, message_id_of
from server.link.senders import Senders
from server.link.topics import ESTOP_TOPIC, LINK_TOPIC, Direction, Priority
from server.link.writer import MARKS_WAIT_S, GroupWriter
from server.link.yard_cameras import YardCameraRoutes
from server.missions.models import MissionKind
from server.runs.models import RunStatus, StartedRun

log = logging.getLogger(__name__)


def _dumps(value: dict[str, Any]) -> str:
    return orjson.dumps(value).decode()


LINK_STATE_MIN_S = 0.2
# what a change of these tables may change here: the runs' links, the rovers' runs, the routes
# of the yard cameras
FOLLOWED_TABLES = ("runs", "missions", "rovers", "yards")
# a banned client's connection attempts are held this long before the refusal, a few at once
HOLD_BACK_S = 1.0
HOLD_BACK_PER_KEY = 2
HOLD_BACK_KEYS = 256
IN_FLIGHT_LISTED = 50
# service calls waiting for the rover's reply; the oldest are forgotten past this
MAX_PENDING_CALLS = 10_000
# where a forwarded message's id goes: the owner numbers it (ASCII, never escaped in JSON)
ID_MARK = "@@marsyard-message-id@@"
# a message for a run whose owner is moving (a take-over) is retried this long
FORWARD_WITHIN_S = 10.0
# an emergency stop through a process that does not own the run waits this long for the owner
# to store it, then goes to the rover unstored
ESTOP_FORWARD_S = 2.0
# a rover's answer to a service call another process is waiting for
CALL_ANSWERS = "call-answers"
# events a rover sent down a run, by its id, kept where the run's lines are: a resend (its
# acknowledgement was lost, perhaps through another process) is acknowledged, not stored twice
SEEN_DOWN_EVENTS = 1000
# where an item stands on its line: what the owner of the lines tells another process
TIMING = ("seq", "sent", "due", "departed", "expires", "busy_until")
# an ended run is dropped from memory once nothing of it is in flight and no viewer is
# attached (read again from the table if it is asked for later), looked for this often, and
# never within this long of its last read (a request reads it, then uses it: a viewer's
# socket is counted, a stop is stored, after the read)
PRUNE_EVERY_S = 1.0
LINGER_S = 2.0


# a message's row, written in a request's unit of work (`Hub.store_in`)
_MESSAGES: Table = LinkMessage.__table__  # type: ignore[assignment]
_INSERT_MESSAGE = insert(_MESSAGES)


def _insert_message(session: Session, row: dict[str, Any]) -> None:
    session.connection().execute(_INSERT_MESSAGE, row)
    note_write(session, _MESSAGES)


# an item on a line and the future of its commit (None: committed)
_Stored = tuple[Item, asyncio.Future[None] | None]


class ForwardFailed(AppError):
    """The run's owner did not take a forwarded message (the sender is told why)."""

    status_code = 503


@dataclass
class _RunState:
    link: RunLink
    mission_id: int
    loaded_at: float
    latest: dict[str, str] = field(default_factory=dict)
    expired: int = 0
    state_timer: asyncio.TimerHandle | None = None
    window_timer: asyncio.TimerHandle | None = None
    # its mission is a team simulation (None: not known here; told by `run_started`)
    teamsim: bool | None = None


class Hub:
    def __init__(self, db: Database, settings: Settings, bus: Bus | None = None) -> None:
        self.db = db
        self.settings = settings
        self.bus: Bus = bus or bus_from_url(settings.bus_url)
        self._unlisten: Callable[[], None] | None = None
        # status changes ride in the next write's commit (writer.py: no fsync of their own)
        self.writer = GroupWriter(
            db.engine, settings.link_group_commit_rows, marks_wait_s=MARKS_WAIT_S
        )
        self.scheduler = Scheduler(
            self.writer, self._deliver, self._notify, late_after_s=settings.link_late_after_s
        )
        self.runs: dict[int, _RunState] = {}
        # of those, the runs whose link is active, kept as each link is set (`_set_link`): what
        # the recorders follow, found without a walk through every run ever held here
        self.active: dict[int, _RunState] = {}
        self.rovers: dict[int, Any] = {}  # rover id -> its connection
        self.rover_runs: dict[int, tuple[int | None, float]] = {}  # rover -> (run, checked at)
        self.calls: dict[str, PendingCall] = {}
        # ids of the events each rover sent lately, so a resent one is not stored twice
        self.rover_event_ids: dict[int, OrderedDict[str, None]] = {}
        # ... and, where the run's lines are, each event stored, by run and sender's id
        self._down_events: dict[int, OrderedDict[str, _Stored]] = {}
        self.yard_cameras = YardCameraRoutes(db, max_age_s=settings.changes_fallback_s)
        self.encoder = FrameEncoder()  # each frame in a viewer's form, once (cbor, cbor-raw)
        self.calls_per_run: Counter[int] = Counter()
        self.quotas = Quotas(settings, time.monotonic)
        self.banned: dict[str, float] = {}  # flooders kept out until (monotonic)
        self.senders: Senders[Any] = Senders()  # open connections, by their flood keys
        self._held_back: dict[str, int] = {}  # banned connection attempts waiting, per key
        self._lock = asyncio.Lock()
        self._changes: ChangeWaiter | None = None
        # runs whose latest change a unit of work of this process told the hub as it
        # committed (`run_started`, `run_ended`): the change event that follows need not
        # read them again, unless another change of them came after (`_on_run_change`)
        self._told: set[int] = set()
        self._unfollow_told: Callable[[], None] | None = None
        self._refresher: asyncio.Task[None] | None = None
        self._owner: asyncio.Task[None] | None = None  # claims runs (many processes)
        self._pruner: asyncio.Task[None] | None = None  # drops ended runs nothing needs
        # many processes: each run's lines live in the one process holding its lease; the
        # others forward what goes onto them (`send`) and hear the owner's reply
        self.leases = leases_for(
            settings.resolved_database_url, not isinstance(self.bus, InProcessBus)
        )
        self.node = uuid.uuid4().hex[:12]
        self._replies: dict[str, asyncio.Future[dict[str, Any]]] = {}
        self._tokens = itertools.count(1)
        self._owned_subscriptions: dict[int, Callable[[], None]] = {}
        self._own_replies: Callable[[], None] | None = None
        self._call_answers: Callable[[], None] | None = None
        self._answering: set[asyncio.Task[Any]] = set()  # short tasks, each logged if it fails
        self._rechecking: set[int] = set()  # rovers whose run is being read again
        self._reading: dict[int, asyncio.Future[RunLink]] = {}  # runs being read, shared
        # told when this process starts or stops owning runs' lines (the team-sim host runs
        # a simulation where its lines are)
        self._ownership_listeners: list[Callable[[], None]] = []

    # --- life -----------------------------------------------------------------------------

    async def start(self) -> None:
        """Resume every line from the table (queued rows), then start writing."""
        await self.bus.start()
        # a receiver appeared on another process: what waits for it goes now
        self._unlisten = self.bus.on_receiver(self._receiver_appeared)
        await self.leases.start(self._leases_lost)
        if self.leases.shared:
            self._own_replies = self.bus.subscribe(f"fwd:{self.node}", self._on_reply)
            self._call_answers = self.bus.subscribe(CALL_ANSWERS, self._on_call_answer)
        self.writer.start()
        # subscribed before the lines are resumed: no change from now on goes unseen
        self._changes = ChangeWaiter(self.bus, FOLLOWED_TABLES)
        self._unfollow_told = self.bus.subscribe(channel_of("runs"), self._on_run_change)
        self._refresher = asyncio.create_task(self._follow_changes(), name="link-refresh")
        self._pruner = asyncio.create_task(self._prune_forever(), name="link-prune")
        if self.leases.shared:
            self._owner = asyncio.create_task(self._own_forever(), name="link-ownership")
        async with self.db.transaction() as session:
            # what waited on the lines of runs that ended is not resumed: it expires here
            await repository.expire_ended_runs(session)
            run_ids = await repository.runs_with_queued(session)
        if self.leases.shared:
            await self._claim_runs(run_ids)
            return
        for run_id in run_ids:
            await self.ensure_run(run_id)

    async def _follow_changes(self) -> None:
        """Runs start, end, are taken over or stopped by other requests, missions and rovers
        change: each is an event on the bus, and the links it touches are read again at once,
        so nothing more goes up an ended run and in-flight commands of it are not delivered.
        With no event for `changes_fallback_s`, everything held is read again (a change
        made behind the server's back)."""
        assert self._changes is not None
        changes = self._changes
        while True:
            changed = await changes.wait(self.settings.changes_fallback_s)
            try:
                if changed:
                    await self._apply(changes.take())
                else:
                    await self._refresh_all()
            except Exception:  # the database is busy: try again on the next change or period
                log.exception("link refresh failed")

    def _on_run_change(self, frame: str, _thin: bool) -> None:
        """A change event of runs: a run told before it (`_told`) changed again since, and is
        read again. (The event of the very commit that told the hub comes just before the
        telling, in the same call: the commit's listeners run, then its callbacks; over a bus
        across processes it comes back later, and the run is read again, as before.)"""
        if not self._told:
            return
        try:
            ids = Change.parse(frame).ids
        except ValueError:
            ids = None
        if ids is None:
            self._told.clear()
        else:
            self._told -= ids

    async def _refresh_all(self) -> None:
        self._told.clear()
        self.yard_cameras.forget_all()
        await self._recheck_rovers(set(self.rovers))
        await self._reread_all(list(self.active))

    async def _reread(self, run_id: int) -> None:
        try:
            await self.ensure_run(run_id, refresh=True)
        except LookupError:  # deleted (with its mission, say): the others are read still
            self._gone(run_id)

    async def _reread_all(self, run_ids: list[int]) -> None:
        """`_reread` of each of `run_ids`, read in one statement (a change event may name
        many runs: a class starting at once)."""
        if not run_ids:
            return
        async with self.db.transaction() as session:
            links = await repository.run_links(session, run_ids)
        for run_id in run_ids:
            link = links.get(run_id)
            if link is None:
                self._gone(run_id)
            else:
                await self.link_of(link)

    def _gone(self, run_id: int) -> None:
        """The run was deleted (with its mission, say): held as ended, never read again."""
        log.info("run %s is gone: its link is no longer refreshed", run_id)
        self.end_run(run_id)
        state = self.runs.get(run_id)
        if state is not None:
            self._set_link(run_id, state, replace(state.link, status=RunStatus.ended))

    async def _recheck_rovers(self, rover_ids: set[int]) -> None:
        """`active_run_of_rover(rover_id, max_age_s=0)` of each of `rover_ids`, read in one
        statement."""
        if not rover_ids:
            return
        now = time.monotonic()
        async with self.db.transaction() as session:
            driving = await repository.active_runs_of_rovers(session, rover_ids)
        for rover_id in rover_ids:
            self._rover_drives(rover_id, driving.get(rover_id), now)

    async def _apply(self, changes: dict[str, set[int] | None]) -> None:
        """Read again what `changes` (table -> changed ids, None: unknown rows) may touch."""
        runs = changes.get("runs", set())
        missions = changes.get("missions", set())
        if runs is None or missions is None:
            await self._refresh_all()
            return
        self.yard_cameras.forget_all()  # cheap to read again, and rarely asked
        # a run this process started or ended, told as it committed, changed no more since
        told = runs & self._told
        self._told -= told
        runs = runs - told
        known_rovers = set(self.rovers) | set(self.rover_runs)
        if runs and known_rovers:  # (no rover known here: none to read)
            # the rovers of the changed runs (a new run, an ended one), and those that drove
            # them: which run each drives now, read in the same unit of work
            now = time.monotonic()
            async with self.db.transaction() as session:
                rovers = await repository.rovers_of_runs(session, runs)
                rovers |= {rover for rover, (run, _) in self.rover_runs.items() if run in runs}
                rovers &= known_rovers
                driving = await repository.active_runs_of_rovers(session, rovers)
            for rover_id in rovers:
                self._rover_drives(rover_id, driving.get(rover_id), now)
        # among the active runs only: every run this process ever carried is held, and a scan
        # of them all on each start and end grew with every run the server had carried
        await self._reread_all(
            [
                run_id
                for run_id, state in self.active.items()
                if run_id in runs or state.mission_id in missions
            ]
        )

    async def _own_forever(self, period_s: float = 1.0) -> None:
        """Many processes: claim the active runs nobody owns (their owner died) every
        `period_s`, give back the ended ones, and try again what waits for a receiver that
        may be on another process. One failed pass is logged; the next one tries again."""
        while True:
            await asyncio.sleep(period_s)
            try:
                await self._claim_runs()
                self._retry_remote_deliveries()
            except Exception:  # the database is busy: try again next period
                log.exception("link ownership pass failed")

    def _receiver_appeared(self, channel: str) -> None:
        self.scheduler.flush(channel)

    def _retry_remote_deliveries(self) -> None:
        """On a bus across processes a receiver's "took it" may be lost, or its arrival go
        unheard: what waits for a receiver that may be elsewhere is tried again."""
        for channel in list(self.scheduler.waiting):
            if self.bus.receivers(channel) == 0 and self.bus.may_have_receivers(channel):
                self.scheduler.flush(channel)

    # --- owning runs (many processes) -----------------------------------------------------

    async def _claim_runs(self, also: list[int] | None = None) -> None:
        """Own the active runs nobody owns (the owner died: take its lines over), and give
        back those that ended (their lines are empty within one delay)."""
        async with self.db.transaction() as session:
            active = await repository.active_run_ids(session)
        for run_id in await self.leases.claim([*active, *(also or [])]):
            await self._take(run_id)
        for run_id in list(self._owned_subscriptions):
            if run_id not in active and not self.scheduler.in_flight(run_id):
                self._give_up(run_id)
                await self.leases.release(run_id)

    async def _take(self, run_id: int) -> None:
        """This process owns the run now: its lines are resumed from the table."""
        log.info("link: taking over the lines of run %s", run_id)
        self._owned_subscriptions[run_id] = self.bus.subscribe(f"lines:{run_id}", self._on_forward)
        try:
            await self.ensure_run(run_id, refresh=True)
        except LookupError:
            self._give_up(run_id)
            return
        self._ownership_changed()

    def _give_up(self, run_id: int) -> None:
        unsubscribe = self._owned_subscriptions.pop(run_id, None)
        if unsubscribe is not None:
            unsubscribe()
        for direction in (Direction.up, Direction.down):
            self.scheduler.drop_line(run_id, direction)
        self._down_events.pop(run_id, None)
        self._ownership_changed()

    def owns(self, run_id: int) -> bool:
        """Whether this process holds the run's lines (always, with one process)."""
        return not self.leases.shared or self.leases.owns(run_id)

    def on_ownership_change(self, listener: Callable[[], None]) -> Callable[[], None]:
        """Calls `listener()` when this process starts or stops owning some run's lines;
        returns the function that stops."""
        self._ownership_listeners.append(listener)
        return lambda: self._ownership_listeners.remove(listener)

    def _ownership_changed(self) -> None:
        for listener in list(self._ownership_listeners):
            try:
                listener()
            except Exception:
                log.exception("an ownership listener failed")

    def _leases_lost(self, run_ids: list[int]) -> None:
        for run_id in run_ids:
            log.warning("link: lost the lease of run %s; its lines go to another process", run_id)
            self._give_up(run_id)

    async def send(
        self, link: RunLink, direction: Direction, **message: Any
    ) -> tuple[Item, asyncio.Future[None] | None]:
        """`submit` on this process if it owns the run's lines, else on the owner's (the
        returned future is then already done: the owner stored the message)."""
        session: AsyncSession | None = message.pop("session", None)
        if self.leases.owns(link.run_id) or not self.leases.shared:
            if session is None or not message["priority"].durable:
                return self.submit(link, direction, **message)
            next_seq = self.scheduler.lines[(link.run_id, direction)].next_seq
            item, stored = self.submit(link, direction, **message, deferred=True)
            if item.seq != next_seq:  # a resend, stored (or being stored) before
                return item, stored
            await self.store_in(session, item)
            return item, None
        # (another process owns the lines: it stores the message in its own unit of work)
        build: Callable[[str], str] = message.pop("build")
        priority: Priority = message["priority"]
        request = {
            **message,
            "run_id": link.run_id,
            "direction": direction.value,
            "priority": priority.value,
            "payload": build(ID_MARK),
        }
        deadline = time.monotonic() + FORWARD_WITHIN_S
        while True:
            if not priority.durable:  # telemetry: on its way, or lost like any frame
                self.bus.publish(f"lines:{link.run_id}", _dumps(request), True)
                return self._placeholder(link, direction, message), None
            try:
                reply = await self._forward(link.run_id, request, deadline)
            except ForwardFailed:
                if self.leases.owns(link.run_id) or (
                    await self.leases.claim([link.run_id]) and await self._took(link.run_id)
                ):  # nobody owned it: this process does now
                    return self.submit(link, direction, build=build, **message)
                if time.monotonic() > deadline:
                    raise
                await asyncio.sleep(0.2)
                continue
            item = self._placeholder(link, direction, message)
            for key in TIMING:
                setattr(item, key, reply[key])
            done: asyncio.Future[None] = asyncio.get_running_loop().create_future()
            done.set_result(None)
            return item, done

    async def _took(self, run_id: int) -> bool:
        await self._take(run_id)
        return True

    @staticmethod
    def _placeholder(link: RunLink, direction: Direction, message: dict[str, Any]) -> Item:
        return Item(
            run_id=link.run_id,
            direction=direction,
            seq=0,
            topic=message["topic"],
            op=message["op"],
            priority=message["priority"],
            channel=message["channel"],
            payload="",
            sent=time.time(),
            due=time.time(),
        )

    async def _forward(
        self, run_id: int, request: dict[str, Any], deadline: float
    ) -> dict[str, Any]:
        token = f"{self.node}.{next(self._tokens)}"
        reply: asyncio.Future[dict[str, Any]] = asyncio.get_running_loop().create_future()
        self._replies[token] = reply
        taken: asyncio.Future[bool] = asyncio.get_running_loop().create_future()

        def confirm(took: bool) -> None:
            if not taken.done():
                taken.set_result(took)

        try:
            frame = _dumps({**request, "token": token, "reply": f"fwd:{self.node}"})
            self.bus.deliver(f"lines:{run_id}", frame, confirm)
            if not await taken:
                raise ForwardFailed("no process owns the run's lines")
            within = max(1.0, deadline - time.monotonic())
            try:
                answer = await asyncio.wait_for(reply, within)
            except TimeoutError:
                raise ForwardFailed("the run's owner did not answer") from None
            if answer.get("error"):
                raise ForwardFailed(str(answer["error"]))
            return answer
        finally:
            self._replies.pop(token, None)

    def _on_reply(self, frame: str, _thin: bool) -> None:
        answer = orjson.loads(frame)
        reply = self._replies.get(str(answer.get("token")))
        if reply is not None and not reply.done():
            reply.set_result(answer)

    def _on_forward(self, frame: str, _thin: bool) -> None:
        """A message another process sends onto a line this process owns."""
        request = orjson.loads(frame)
        token, reply_channel = request.pop("token", None), request.pop("reply", None)

        def answer(**values: Any) -> None:
            if reply_channel is not None:
                self.bus.publish(reply_channel, _dumps({"token": token, **values}))

        run_id = int(request.pop("run_id"))
        state = self.runs.get(run_id)
        if not self.leases.owns(run_id) or state is None:
            answer(error="this process does not own the run's lines")
            return
        if request.get("link_state"):  # a viewer elsewhere asks for the run's LinkState
            self.touch(run_id)
            return
        if "estop" in request:  # a teacher's stop through another process: stored here

            def report(task: asyncio.Task[Item]) -> None:
                if task.cancelled() or task.exception() is not None:
                    answer(error="not stored: the server could not commit it")
                    return
                item = task.result()
                answer(stored=True, **{key: getattr(item, key) for key in TIMING})

            user_id = int(request["user_id"])
            task = asyncio.get_running_loop().create_task(
                self._store_stop(state.link, user_id, request["estop"]),
                name="an emergency stop from another process",
            )
            self._answering.add(task)
            task.add_done_callback(self._answered)
            task.add_done_callback(report)
            return
        payload: str = request.pop("payload")
        direction = Direction(request.pop("direction"))
        request["priority"] = Priority(request["priority"])
        try:
            item, stored = self.submit(
                state.link,
                direction,
                build=lambda message_id: payload.replace(ID_MARK, message_id),
                **request,
            )
        except Exception as exc:  # a saturated line, a quota: the sender hears why
            answer(error=getattr(exc, "detail", None) or str(exc) or type(exc).__name__)
            return
        values = {key: getattr(item, key) for key in TIMING}

        def committed(done: asyncio.Future[None]) -> None:
            if done.cancelled() or done.exception() is not None:
                answer(error="not stored: the server could not commit it")
            else:
                answer(**values)

        if stored is None:
            answer(**values)
        else:
            stored.add_done_callback(committed)

    async def stop(self) -> None:
        if self._changes is not None:
            self._changes.close()
        if self._unfollow_told is not None:
            self._unfollow_told()
            self._unfollow_told = None
        for task in (self._refresher, self._owner, self._pruner):
            if task is not None:
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await task
        for task in list(self._answering):
            task.cancel()
        self.scheduler.stop()
        for state in self.runs.values():
            for timer in (state.state_timer, state.window_timer):
                if timer is not None:
                    timer.cancel()
        await self.writer.stop()
        if self._unlisten is not None:
            self._unlisten()
        if self._own_replies is not None:
            self._own_replies()
        if self._call_answers is not None:
            self._call_answers()
        await self.leases.stop()
        await self.bus.stop()

    # --- runs -----------------------------------------------------------------------------

    async def ensure_run(self, run_id: int, refresh: bool = False) -> RunLink:
        """The run's link parameters, its lines resumed from the table. Held until a change
        of the run or its mission (or the fallback period) reads them again, or `refresh`.
        A caller joins a read of the run still waiting for its turn (a class of viewers
        connecting at once makes one read, not thirty): it reads after the call began."""
        state = self.runs.get(run_id)
        if state is not None and not refresh:
            return state.link
        waiting = self._reading.get(run_id)
        if waiting is None:
            waiting = self._reading[run_id] = asyncio.ensure_future(self._read_run(run_id))
        return await asyncio.shield(waiting)

    async def _read_run(self, run_id: int, known: RunLink | None = None) -> RunLink:
        try:
            await self._lock.acquire()
        finally:  # from here on, a new caller waits for a read of its own
            if self._reading.get(run_id) is asyncio.current_task():
                del self._reading[run_id]
        try:
            return await self._read_run_locked(run_id, known)
        finally:
            self._lock.release()

    async def _read_run_locked(self, run_id: int, known: RunLink | None = None) -> RunLink:
        """Read the run (unless `known`: just read by the caller's own unit of work) and
        resume its lines that are not held yet from the table."""
        now = time.monotonic()
        async with self.db.transaction() as session:
            state = self.runs.get(run_id)
            link = known or await self._read_link(session, run_id)
            ended = link.status is not RunStatus.active
            if state is None:
                state = self.runs[run_id] = _RunState(link, link.mission_id, now)
                self._set_link(run_id, state, link)
                if ended:  # it ended while nobody here held it
                    await repository.expire_ended_runs(session, run_id)
            else:
                if ended and state.link.status is RunStatus.active:
                    self.end_run(run_id)
                self._set_link(run_id, state, link)
                state.loaded_at = now
            self._respec(link)
            directions = [
                direction
                for direction in (Direction.up, Direction.down)
                if not self.scheduler.has_line(run_id, direction) and self.leases.owns(run_id)
            ]
            if directions:
                await self._resume_lines(session, link, directions)
        return link

    @staticmethod
    async def _read_link(session: AsyncSession, run_id: int) -> RunLink:
        link = (await repository.run_links(session, [run_id])).get(run_id)
        if link is None:
            raise LookupError(f"run {run_id} not found")
        return link

    async def _resume_lines(
        self, session: AsyncSession, link: RunLink, directions: list[Direction]
    ) -> None:
        """The run's lines in `directions`, from the table: what is still queued on them,
        the events stored lately (a resend is not stored twice), the next seq. A line
        that never carried a message (a run just started) costs one statement."""
        run_id = link.run_id
        lines = await repository.line_totals(session, run_id)
        queued: list[LinkMessage] = []
        if any(lines.get(direction, (0, 0))[1] for direction in directions):
            queued = await repository.queued_messages(session, run_id)
        for direction in directions:
            last, _ = lines.get(direction, (0, 0))
            if direction is Direction.down and last:  # the events it stored, from the table
                recent = await repository.recent_events(session, run_id, SEEN_DOWN_EVENTS)
                for row in reversed(recent):
                    assert row.client_id is not None
                    self._remember_event(item_from_row(row, link), row.client_id, None)
            items = [item_from_row(row, link) for row in queued if row.direction is direction]
            self.scheduler.add_line(
                run_id, direction, link.spec(direction), link.started_at, last + 1, items
            )

    async def link_of(self, link: RunLink) -> RunLink:
        """`ensure_run(link.run_id, refresh=True)` with the run (and its mission) a request
        has just read in its own unit of work: as fresh, without reading it again. (A script
        upload read it twice, the second time in a unit of work of its own.) The lines of a
        run not held here yet are resumed from the table."""
        run_id = link.run_id
        state = self.runs.get(run_id)
        if state is None or any(
            not self.scheduler.has_line(run_id, d) and self.leases.owns(run_id)
            for d in (Direction.up, Direction.down)
        ):
            async with self._lock:
                return await self._read_run_locked(run_id, link)
        if link.status is not RunStatus.active and state.link.status is RunStatus.active:
            self.end_run(run_id)
        self._set_link(run_id, state, link)
        state.loaded_at = time.monotonic()
        self._respec(link)
        return link

    def _respec(self, link: RunLink) -> None:
        """The run's mission may have been edited (its delays, windows, bandwidths, TTL): the
        lines held here take the new parameters for what is sent from now on (what is in
        flight keeps its due time, see `Scheduler.respec`), and LinkState says so."""
        changed = [
            self.scheduler.respec(link.run_id, direction, link.spec(direction))
            for direction in (Direction.up, Direction.down)
        ]
        if any(changed):
            log.info("run %s: its lines' parameters changed", link.run_id)
            self.touch(link.run_id)

    def _set_link(self, run_id: int, state: _RunState, link: RunLink) -> None:
        """The held run's link is now `link` (its state's only writer: `active` follows;
        the other runs held are ended, each dropped once nothing needs it, `_prune`)."""
        state.link = link
        if link.status is RunStatus.active:
            self.active[run_id] = state
        else:
            self.active.pop(run_id, None)

    # --- dropping ended runs --------------------------------------------------------------

    async def _prune_forever(self) -> None:
        """Every `PRUNE_EVERY_S`, drop the ended runs nothing needs any more (`_prune`): a
        server carries runs without end, and holding each for ever grew without bound. One
        failed pass is logged; the next one tries again."""
        while True:
            await asyncio.sleep(PRUNE_EVERY_S)
            try:
                # (a read of a run holds the lock across its awaits, with the run's state)
                async with self._lock:
                    self._prune()
            except Exception:
                log.exception("link prune failed")

    def _prune(self) -> None:
        now = time.monotonic()
        for run_id, state in list(self.runs.items()):
            if state.link.status is not RunStatus.active and self._needless(run_id, now):
                self._drop(run_id)

    def _needless(self, run_id: int, now: float) -> bool:
        """Whether nothing needs the ended run held here: not read lately nor being read, no
        viewer socket on it, nothing on its lines (still to be delivered: what the rover
        sent before the end, an event waiting for a viewer, a stop), no call waiting, and
        no lease of its lines still to give back (`_claim_runs` does, when they are empty)."""
        state = self.runs.get(run_id)
        return (
            state is not None
            and now - state.loaded_at >= LINGER_S
            and run_id not in self._reading
            and not self.quotas.run_sockets.get(run_id)
            and not self.calls_per_run.get(run_id)
            and run_id not in self._owned_subscriptions
            and self.scheduler.idle(run_id)
        )

    def _drop(self, run_id: int) -> None:
        """Forget the ended run: asked for again (a viewer opens its page later), it is read
        again from the table, its lines with it (`ensure_run`)."""
        state = self.runs.pop(run_id)
        self.active.pop(run_id, None)
        for timer in (state.state_timer, state.window_timer):
            if timer is not None:
                timer.cancel()
        for direction in (Direction.up, Direction.down):
            self.scheduler.drop_line(run_id, direction)
        self._down_events.pop(run_id, None)
        self._told.discard(run_id)
        self.quotas.forget_run(run_id)

    def end_run(self, run_id: int) -> None:
        """The run ended: what is still on its uplink expires now (each sender is told), and
        its service calls stop waiting. Its downlink goes on: what the rover sent before the
        end is still on its way, and still arrives (within one delay, then the line is empty)."""
        self.scheduler.expire_line(run_id, Direction.up, repository.RUN_ENDED_NOTE)
        for call_id in [cid for cid, call in self.calls.items() if call.run_id == run_id]:
            self._forget_call(call_id)

    def run_started(self, run: StartedRun, mission: LinkParameters) -> None:
        """A unit of work of this process has just started `run` on a mission of these
        link parameters (committed): its link is held at once, with empty lines where this
        process owns them (a run just made has carried nothing: its first message need not
        read it, nor its lines, again). A run held or being read already is left to that
        read."""
        run_id = run.id
        if run_id in self.runs or run_id in self._reading:
            return
        link = RunLink.of(
            run_id, run.mission_id, run.rover_id, run.user_id, run.status, run.started_at, mission
        )
        now = time.monotonic()
        kind = getattr(mission, "kind", None)
        teamsim = None if kind is None else kind is MissionKind.teamsim
        state = self.runs[run_id] = _RunState(link, link.mission_id, now, teamsim=teamsim)
        self._set_link(run_id, state, link)
        rover_id = run.rover_id
        if rover_id is not None and (rover_id in self.rovers or rover_id in self.rover_runs):
            self._rover_drives(rover_id, run_id, now)  # as the change event would read it
        self._told.add(run_id)
        if self.leases.owns(run_id):
            for direction in (Direction.up, Direction.down):
                if not self.scheduler.has_line(run_id, direction):
                    self.scheduler.add_line(
                        run_id, direction, link.spec(direction), link.started_at, 1, []
                    )

    def run_ended(self, run_id: int, status: RunStatus = RunStatus.ended) -> None:
        """A unit of work of this process has just ended the run (committed): the link held
        here takes `status` at once, and `end_run` follows, instead of reading the run
        again when the change event comes (an ended run's link is never read again). The
        run's rover, if known here, drives nothing now."""
        state = self.runs.get(run_id)
        if state is None:
            return
        self._set_link(run_id, state, replace(state.link, status=status))
        self.end_run(run_id)
        rover_id = state.link.rover_id
        if rover_id is not None and self.rover_runs.get(rover_id, (None, 0.0))[0] == run_id:
            self.rover_runs[rover_id] = (None, time.monotonic())
        self._told.add(run_id)

    def plain_run(self, run_id: int) -> bool:
        """Whether the run is known here to be on a mission that is not a team simulation
        (started by this process: `run_started` was told its mission's kind)."""
        state = self.runs.get(run_id)
        return state is not None and state.teamsim is False

    def mission_of(self, run_id: int) -> int | None:
        state = self.runs.get(run_id)
        return state.mission_id if state else None

    def cached_run(self, run_id: int) -> RunLink | None:
        state = self.runs.get(run_id)
        return state.link if state else None

    async def active_run_of_rover(
        self, rover_id: int, max_age_s: float | None = None
    ) -> int | None:
        """The run the rover drives now: read again if older than `max_age_s`, else as last
        read (None: kept until a change of its runs, or the fallback period, reads it again)."""
        cached = self.rover_runs.get(rover_id)
        now = time.monotonic()
        if cached is not None and (max_age_s is None or now - cached[1] < max_age_s):
            return cached[0]
        async with self.db.transaction() as session:
            run_id = await repository.active_run_id_of_rover(session, rover_id)
        self._rover_drives(rover_id, run_id, now)
        return run_id

    def _rover_drives(self, rover_id: int, run_id: int | None, read_at: float) -> None:
        """The rover drives `run_id` (None: no run), as read at `read_at`: the runs it
        drove and drives now publish LinkState."""
        cached = self.rover_runs.get(rover_id)
        self.rover_runs[rover_id] = (run_id, read_at)
        if cached is None or cached[0] != run_id:
            for changed in {cached[0] if cached else None, run_id} - {None}:
                assert changed is not None
                self.touch(changed)

    # --- sending onto a line --------------------------------------------------------------

    def submit(
        self,
        link: RunLink,
        direction: Direction,
        *,
        topic: str,
        op: str,
        priority: Priority,
        channel: str,
        build: Callable[[str], str],
        size_bytes: int,
        client_id: Any = None,
        user_id: int | None = None,
        reply_to: str | None = None,
        deferred: bool = False,
    ) -> tuple[Item, asyncio.Future[None] | None]:
        """Put one message on a line; `build(message_id)` gives the frame the receiver gets.

        Returns the item and, when durable, the future of its commit (acknowledge after it).
        With `deferred`, a durable item is planned but neither stored nor scheduled: the
        caller writes it in its own unit of work (`store_in`), which schedules it once that
        commits (a request never waits on the group writer while it holds SQLite's write
        lock; `send` with a request's `session` does that).
        """
        event_id = None
        if direction is Direction.down and op == "publish" and priority.durable:
            event_id = None if client_id is None else str(client_id)[:256]
        if event_id is not None:
            seen = self._down_events.get(link.run_id)
            earlier = seen.get(event_id) if seen is not None else None
            if earlier is not None:  # a resend: stored (or being stored), acknowledged again
                return earlier
        line = self.scheduler.lines[(link.run_id, direction)]
        # the frame first: a message that cannot be built leaves the line as it was
        payload = build(message_id_of(link.run_id, direction, line.next_seq))
        charge = None
        if direction is Direction.up and priority.durable:  # a person's stored command
            charge = self.quotas.charge(user_id, link.run_id, len(payload))
        elif not priority.durable:
            charge = self.quotas.charge_telemetry(link.run_id, len(payload))
            if charge is None:  # the run's telemetry in flight is at its budget: thinned
                return self._thinned(link, direction, topic, op, priority, channel), None
        try:
            seq, slot = self.scheduler.plan(line, size_bytes)
        except BaseException:
            if charge is not None:
                self.quotas.settle(charge)
            raise
        item = Item(
            run_id=link.run_id,
            direction=direction,
            seq=seq,
            topic=topic,
            op=op,
            priority=priority,
            channel=channel,
            payload=payload,
            sent=slot.sent,
            due=slot.due,
            departed=slot.departed,
            expires=slot.expires,
            busy_until=slot.busy_until,
            client_id=client_id,
            user_id=user_id,
            reply_to=reply_to,
            charge=charge,
        )
        if priority.durable and deferred:
            return item, None
        if priority.durable:
            future = self.scheduler.store(item)
            if charge is not None:
                future.add_done_callback(lambda done: self._settle_if_failed(item, done))
            if event_id is not None:
                self._remember_event(item, event_id, future)
                future.add_done_callback(lambda done: self._forget_if_failed(item, event_id, done))
            self.touch(link.run_id)
            return item, future
        self.scheduler.send_volatile(item)
        return item, None

    def _thinned(
        self,
        link: RunLink,
        direction: Direction,
        topic: str,
        op: str,
        priority: Priority,
        channel: str,
    ) -> Item:
        """What a dropped telemetry frame is: never on the line, never delivered."""
        return Item(
            run_id=link.run_id,
            direction=direction,
            seq=0,
            topic=topic,
            op=op,
            priority=priority,
            channel=channel,
            payload="",
            sent=time.time(),
            due=None,
            state="done",
        )

    async def store_in(self, session: AsyncSession, item: Item) -> None:
        """Write the item in `session`'s transaction; schedule it after that commits. (One
        INSERT on the session's connection, noted by its change collector as an ORM
        statement would be (`note_write`): an ORM object and its flush, or an ORM-enabled
        statement, cost more than the row; on the session's kept greenlet, since making one a
        call cost more than the statement.)"""
        status = MessageStatus.expired if item.due is None else MessageStatus.queued
        await session.run_sync(_insert_message, item.row(status))

        def committed() -> None:
            self.scheduler.adopt(item)
            self.touch(item.run_id)

        # (the unit of work's own hook: a listener on the session was dearer than the row)
        after_commit(session, committed)

    async def emergency_stop(
        self, session: AsyncSession, link: RunLink, user_id: int, msg: dict[str, Any]
    ) -> Item:
        """The teacher's stop: no delay, no window; stored (bypass) and released at once.

        Through a process that does not own the run's lines, the owner stores it and the
        item returned is the owner's (its real message id), waited for at most
        `ESTOP_FORWARD_S`; past that the stop goes to the rover unstored, under an id of its
        own (see `_stop_elsewhere`)."""
        if self.scheduler.lines.get((link.run_id, Direction.up)) is None:
            # another process owns the lines: it stores the stop and sends it. In a task of
            # its own, so that the stop goes on even if the request is cancelled
            task = asyncio.get_running_loop().create_task(
                self._stop_elsewhere(link, user_id, msg),
                name="an emergency stop sent to the run's owner",
            )
            self._answering.add(task)
            task.add_done_callback(self._answered)
            return await asyncio.shield(task)
        return await self._stop_here(session, link, user_id, msg)

    async def _stop_here(
        self, session: AsyncSession, link: RunLink, user_id: int, msg: dict[str, Any]
    ) -> Item:
        line = self.scheduler.lines[(link.run_id, Direction.up)]
        now = time.time()
        seq = line.next_seq
        line.next_seq += 1
        item = Item(
            run_id=link.run_id,
            direction=Direction.up,
            seq=seq,
            topic=ESTOP_TOPIC,
            op="publish",
            priority=Priority.command,
            channel=f"rover:{link.rover_id}:estop",
            payload="",
            sent=now,
            due=now,
            departed=now,
            busy_until=now,
            user_id=user_id,
            bypass=True,
        )
        item.payload = encode_publish(ESTOP_TOPIC, msg, item.message_id)
        # the run no longer drives the rover: what is still on its uplink expires
        self.run_ended(link.run_id, RunStatus.stopped)
        if link.rover_id is not None:
            self.rover_runs[link.rover_id] = (None, time.monotonic())
        await self.store_in(session, item)
        return item

    async def _stop_elsewhere(self, link: RunLink, user_id: int, msg: dict[str, Any]) -> Item:
        """The owner of the run's lines stores the stop (a bypass row, as its own would be)
        and releases it at once; the item is the owner's. With no owner answering within
        `ESTOP_FORWARD_S`, the stop goes straight to the rover, wherever it is, unstored
        (logged), under an id of its own: a stop never waits."""
        item = self._placeholder(
            link,
            Direction.up,
            {
                "topic": ESTOP_TOPIC,
                "op": "publish",
                "priority": Priority.command,
                "channel": f"rover:{link.rover_id}:estop",
            },
        )
        item.bypass, item.user_id = True, user_id
        request = {"run_id": link.run_id, "estop": msg, "user_id": user_id}
        try:
            # the owner's "took it" may itself be slow to come: bounded as a whole
            reply = await asyncio.wait_for(
                self._forward(link.run_id, request, time.monotonic() + ESTOP_FORWARD_S),
                ESTOP_FORWARD_S + 1.0,
            )
        except (ForwardFailed, TimeoutError) as failed:
            log.warning("run %s: emergency stop sent unstored (%s)", link.run_id, failed)
            item.frame_id = f"r{link.run_id}estop{int(time.time() * 1000)}"
            self.bus.publish(item.channel, encode_publish(ESTOP_TOPIC, msg, item.frame_id))
            return item
        for key in TIMING:
            setattr(item, key, reply[key])
        return item

    async def _store_stop(self, link: RunLink, user_id: int, msg: dict[str, Any]) -> Item:
        async with self.db.transaction() as session:
            return await self._stop_here(session, link, user_id, msg)

    # --- delivery (called by the scheduler) -----------------------------------------------

    def _deliver(self, item: Item) -> bool | str | None:
        if item.charge is not None and not item.durable:  # telemetry leaves memory now
            self.quotas.settle(item.charge)
            item.charge = None
        if item.direction is Direction.up and not item.bypass:
            link = self.cached_run(item.run_id)
            if link is not None and link.rover_id is not None:
                current = self.rover_runs.get(link.rover_id)
                if current is not None and current[0] != item.run_id:
                    if link.status is not RunStatus.active:
                        return "the run ended before the message arrived"
                    # the run is active, yet the rover was last seen on another: a run just
                    # started whose change is still on its way. It waits until read again.
                    self._recheck_rover(link.rover_id, item)
                    return False
        if not item.durable:
            state = self.runs.get(item.run_id)
            if state is not None:
                state.latest[item.topic] = item.payload
            self.bus.publish(item.channel, item.payload, True)
            return True
        # whether it arrived is the receiver's to say: at once (in process) or later
        answer: list[bool] = []
        handed_on = False

        def confirm(took: bool) -> None:
            if handed_on:
                self.scheduler.confirmed(item, self._delivery_result(item, took))
            else:
                answer.append(took)

        # under its id: a delivery tried again reaches each receiver once
        self.bus.deliver(item.channel, item.payload, confirm, item.message_id)
        if not answer:
            handed_on = True
            return None
        return self._delivery_result(item, answer[0])

    @staticmethod
    def _delivery_result(item: Item, took: bool) -> bool | str:
        if took:
            return True
        if item.channel.startswith("conn:"):
            return "the caller disconnected before the reply arrived"
        return False

    def _remember_event(
        self, item: Item, event_id: str, stored: asyncio.Future[None] | None
    ) -> None:
        seen = self._down_events.setdefault(item.run_id, OrderedDict())
        seen[event_id] = (item, stored)
        if len(seen) > SEEN_DOWN_EVENTS:
            seen.popitem(last=False)

    def _forget_if_failed(self, item: Item, event_id: str, done: asyncio.Future[None]) -> None:
        """Not stored: a resend is stored then."""
        if done.cancelled() or done.exception() is not None:
            seen = self._down_events.get(item.run_id)
            if seen is not None and event_id in seen and seen[event_id][0] is item:
                del seen[event_id]

    def _settle_if_failed(self, item: Item, done: asyncio.Future[None]) -> None:
        if (done.cancelled() or done.exception() is not None) and item.charge is not None:
            self.quotas.settle(item.charge)
            item.charge = None

    def _notify(self, item: Item, status: MessageStatus) -> None:
        if item.charge is not None and status is not MessageStatus.queued:
            self.quotas.settle(item.charge)
            item.charge = None
        if status is MessageStatus.expired:
            state = self.runs.get(item.run_id)
            if state is not None:
                state.expired += 1
            if item.reply_to is not None:
                frame = encode_status(
                    Level.warning,
                    f"expired: {item.topic} could not arrive within its time-to-live",
                    item.client_id,
                    message_id=item.message_id,
                )
                self.bus.publish(item.reply_to.replace("conn:", "status:", 1), frame)
        if item.durable:
            self.touch(item.run_id)

    # --- LinkState ------------------------------------------------------------------------

    def link_state(self, run_id: int) -> dict[str, Any]:
        """The `/marsyard/link` message (marsyard_msgs/LinkState) of a run. On a process
        that does not own the run's lines: their delays and windows, from the run's
        parameters (what is in flight comes in the owner's next one, see `watch`)."""
        elsewhere = None
        link = self.cached_run(run_id)
        if link is not None and not self.owns(run_id):
            elsewhere = {
                direction: DelayLine(link.spec(direction), link.started_at)
                for direction in (Direction.up, Direction.down)
            }
        return link_state(self.scheduler, run_id, IN_FLIGHT_LISTED, elsewhere)

    def link_frame(self, run_id: int) -> str:
        return encode_publish(LINK_TOPIC, self.link_state(run_id))

    def touch(self, run_id: int) -> None:
        """The run's link changed: publish LinkState soon (coalesced)."""
        state = self.runs.get(run_id)
        if state is None or state.state_timer is not None:
            return
        if not self.bus.may_have_receivers(f"run:{run_id}:{LINK_TOPIC}"):
            return
        loop = asyncio.get_running_loop()
        state.state_timer = loop.call_later(LINK_STATE_MIN_S, self._publish_link_state, run_id)

    def _publish_link_state(self, run_id: int) -> None:
        state = self.runs.get(run_id)
        if state is None:
            return
        state.state_timer = None
        self.bus.publish(f"run:{run_id}:{LINK_TOPIC}", self.link_frame(run_id))
        self._arm_window_change(state)

    def _arm_window_change(self, state: _RunState) -> None:
        """Publish again when a window next opens or closes (if anyone listens)."""
        if state.window_timer is not None:
            state.window_timer.cancel()
            state.window_timer = None
        now = time.time()
        changes = []
        for direction in (Direction.up, Direction.down):
            line = self.scheduler.lines.get((state.link.run_id, direction))
            change = line.delay.next_change(now) if line else None
            if change is not None:
                changes.append(change)
        if not changes or min(changes) - now > 86_400:
            return
        loop = asyncio.get_running_loop()
        delay = max(0.0, min(changes) - now) + 0.001
        state.window_timer = loop.call_later(delay, self._window_changed, state.link.run_id)

    def _window_changed(self, run_id: int) -> None:
        state = self.runs.get(run_id)
        if state is not None:
            state.window_timer = None
        self.touch(run_id)

    def watch(self, run_id: int) -> None:
        """A viewer subscribed to LinkState: publish again when a window opens or closes.
        Another process owns the lines: it is asked for a LinkState now (with what is in
        flight), which reaches this viewer on the bus."""
        if not self.owns(run_id):
            self.bus.publish(f"lines:{run_id}", _dumps({"run_id": run_id, "link_state": True}))
            return
        state = self.runs.get(run_id)
        if state is not None and state.window_timer is None:
            self._arm_window_change(state)

    def ban(self, key: str) -> None:
        """`key` ("user:ID", "rover:ID") flooded: it may not connect for link_flood_ban_s."""
        self.banned[key] = time.monotonic() + self.settings.link_flood_ban_s
        if len(self.banned) > 10_000:  # forget the expired ones
            now = time.monotonic()
            self.banned = {k: until for k, until in self.banned.items() if until > now}

    def banned_for(self, key: str) -> float:
        """Seconds before `key` may connect again (0: now)."""
        return max(0.0, self.banned.get(key, 0.0) - time.monotonic())

    async def hold_back(self, key: str) -> None:
        """Keep a banned client's connection attempt waiting (up to a second) before it is
        refused, so that a client reconnecting in a loop tries once a second, not hundreds
        of times. Only a few attempts are held per key and in all (a held socket is a
        resource too); past that they are refused at once."""
        wait = min(self.banned_for(key), HOLD_BACK_S)
        held = self._held_back.get(key, 0)
        if wait <= 0 or held >= HOLD_BACK_PER_KEY or len(self._held_back) >= HOLD_BACK_KEYS:
            return
        self._held_back[key] = held + 1
        try:
            await asyncio.sleep(wait)
        finally:
            if self._held_back[key] <= 1:
                del self._held_back[key]
            else:
                self._held_back[key] -= 1

    def remember_call(self, call_id: str, call: PendingCall) -> None:
        self.calls[call_id] = call
        self.calls_per_run[call.run_id] += 1
        while len(self.calls) > MAX_PENDING_CALLS:
            self._forget_call(next(iter(self.calls)))

    def pending_calls(self, run_id: int) -> int:
        return self.calls_per_run[run_id]

    async def reply_to_call(
        self, call: PendingCall, values: Any, result: Any, answer_id: Any
    ) -> None:
        """The rover's answer goes down the run's line to the caller's connection."""
        link = await self.ensure_run(call.run_id)
        client_id, service = call.client_id, call.service
        await self.send(
            link,
            Direction.down,
            topic=service,
            op="service_response",
            priority=Priority.event,
            channel=call.reply_to,
            build=lambda _id: encode_service_response(service, values, result, client_id),
            size_bytes=len(str(values)),
            client_id=answer_id,
        )

    def answer_call_elsewhere(self, call_id: str, rover_id: int, values: Any, result: Any) -> bool:
        """Many processes: the call may wait on another one; the answer goes to all (only
        the one waiting for `call_id` from this rover takes it). False with one process."""
        if not self.leases.shared:
            return False
        answer = {"call": call_id, "rover": rover_id, "values": values, "result": result}
        self.bus.publish(CALL_ANSWERS, _dumps(answer))
        return True

    def _on_call_answer(self, frame: str, _thin: bool) -> None:
        answer = orjson.loads(frame)
        call = self.take_call(str(answer["call"]), int(answer["rover"]))
        if call is None:
            return
        task = asyncio.create_task(
            self.reply_to_call(call, answer["values"], answer["result"], answer["call"]),
            name="a service call's answer",
        )
        self._answering.add(task)
        task.add_done_callback(self._answered)

    def _recheck_rover(self, rover_id: int, item: Item) -> None:
        """Read again which run the rover drives; if it is `item`'s, what waits for the rover
        on that channel goes. If not, the run's own record is read again (ended: its uplink
        expires), and otherwise the message waits for its time-to-live."""
        if rover_id in self._rechecking:
            return
        self._rechecking.add(rover_id)

        async def recheck() -> None:
            try:
                if await self.active_run_of_rover(rover_id, max_age_s=0) == item.run_id:
                    self.scheduler.flush(item.channel)
                else:
                    await self._reread(item.run_id)
            finally:
                self._rechecking.discard(rover_id)

        task = asyncio.get_running_loop().create_task(recheck(), name="link-recheck-rover")
        self._answering.add(task)
        task.add_done_callback(self._answered)

    def _answered(self, task: asyncio.Task[Any]) -> None:
        self._answering.discard(task)
        if not task.cancelled() and task.exception() is not None:
            log.error("%s failed", task.get_name(), exc_info=task.exception())

    def take_call(self, call_id: str, rover_id: int) -> PendingCall | None:
        """The call `call_id` if it went to `rover_id` (another rover's reply is refused, and
        the call goes on waiting for its own)."""
        call = self.calls.get(call_id)
        if call is None or call.rover_id != rover_id:
            return None
        self._forget_call(call_id)
        return call

    def _forget_call(self, call_id: str) -> None:
        call = self.calls.pop(call_id)
        self.calls_per_run[call.run_id] -= 1
        if self.calls_per_run[call.run_id] <= 0:
            del self.calls_per_run[call.run_id]

    def latest(self, run_id: int) -> dict[str, str]:
        state = self.runs.get(run_id)
        return state.latest if state else {}
