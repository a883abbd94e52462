"""One run's team mission: its worker process, supervised, and its seat on the link.

`TeamRun.start()` opens the run on the link (as its `VirtualRover`), tells that the mission
started, starts the worker and pumps its lines through `TeamRunCore`; a worker that dies
without finishing is started again with the same seed (backing off, giving up after
`max_failures` crashes in a row); `stop()` ends the worker (stop, terminate, kill) and leaves
the link. Commands from the uplink are checked by the core and written to the worker's stdin.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from typing import Any

from server.teamsim_host.attach import VirtualRover
from server.teamsim_host.commands import CommandRefused, MissionParams
from server.teamsim_host.config import HostConfig
from server.teamsim_host.core import COMMAND_TOPIC, Out, TeamRunCore
from server.teamsim_host.process import WorkerProcess, worker_command

log = logging.getLogger(__name__)
CONFIG_ERROR_EXIT = 2  # the worker's exit code when it cannot use its config
STARTUP_S = 60.0  # the longest a worker may take to say its first line (imports, building)


class TeamRun:
    def __init__(
        self, run_id: int, params: dict[str, Any] | None, rover: VirtualRover, config: HostConfig
    ) -> None:
        self.run_id = run_id
        self.raw_params = params
        self.rover = rover
        self.config = config
        self.core: TeamRunCore | None = None
        self.process: WorkerProcess | None = None
        self.pids: list[int] = []  # every worker started, in order
        self._stopping = False
        self._task: asyncio.Task[None] | None = None

    @property
    def name(self) -> str:
        return f"teamsim worker of run {self.run_id}"

    def start(self) -> None:
        self._task = asyncio.create_task(self._supervise(), name=f"teamsim-run-{self.run_id}")

    async def stop(self) -> None:
        self._stopping = True
        if self.process is not None:
            await self.process.stop(self.config.stop_grace_s)
        if self._task is not None:
            try:
                await asyncio.wait_for(self._task, self.config.stop_grace_s)
            except TimeoutError:  # waiting out a restart back-off
                self._task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await self._task
            except Exception:  # reported in the task already
                pass
        self.rover.close()

    # --- the supervisor -------------------------------------------------------------------

    async def _supervise(self) -> None:
        try:
            await self.rover.open()
            try:
                params = MissionParams.from_params(self.raw_params)
            except CommandRefused as exc:
                self.core = TeamRunCore(self.run_id, MissionParams())
                self.core.finished = f"not started: {exc}"
                self.rover.subscribe(COMMAND_TOPIC, self._on_command)
                self._emit([self.core.event("simulation_failed", self.core.finished)])
                return
            self.core = core = TeamRunCore(self.run_id, params, max_points=self.config.max_points)
            self.rover.subscribe(COMMAND_TOPIC, self._on_command)
            self._emit(core.started())
            await self._keep_running(core, params)
            if core.finished is None and not self._stopping:
                core.finished = "the simulation failed"  # later commands are refused so
        except asyncio.CancelledError:
            raise
        except Exception:  # no background task dies in silence
            log.exception("%s: the supervisor failed", self.name)

    async def _keep_running(self, core: TeamRunCore, params: MissionParams) -> None:
        cfg = self.config
        loop = asyncio.get_running_loop()
        failures, backoff = 0, cfg.restart_backoff_s
        command = worker_command(params.argv(), cfg.python)
        while not self._stopping:
            began = loop.time()
            code = await self._run_once(core, command)
            if self._stopping or core.finished is not None or core.stopped:
                return
            if code == CONFIG_ERROR_EXIT:
                return  # it refused its parameters; the same again would fail the same way
            if loop.time() - began >= cfg.healthy_after_s:
                failures, backoff = 0, cfg.restart_backoff_s
            failures += 1
            if failures > cfg.max_failures:
                self._emit([core.event("simulation_failed", f"gave up after {failures} crashes")])
                return
            log.warning("%s ended (%s); restarting in %.1f s", self.name, code, backoff)
            await asyncio.sleep(backoff)
            backoff = min(2 * backoff, cfg.restart_backoff_max_s)
            if not self._stopping:
                self._emit(core.restarting())

    async def _run_once(self, core: TeamRunCore, command: list[str]) -> int | None:
        try:
            process = await WorkerProcess.start(
                command, name=self.name, max_line_bytes=self.config.max_line_bytes, env=None
            )
        except OSError as exc:
            self._emit([core.event("simulation_failed", f"could not start: {exc}")])
            return None
        self.process = process
        self.pids.append(process.pid)
        if self._stopping:  # stopped while it was starting
            await process.stop(self.config.stop_grace_s)
        silent_s = max(self.config.silent_s, 3 * core.params.interval_s / core.params.speed)
        lines = process.lines()
        while True:
            try:
                wait_s = silent_s if process.ready else max(silent_s, STARTUP_S)
                obj = await asyncio.wait_for(anext(lines), wait_s)
            except StopAsyncIteration:
                break
            except TimeoutError:  # hung: end it, and it is restarted like a crash
                log.warning("%s said nothing for %.0f s: killing it", self.name, wait_s)
                await process.stop(0.5)
                break
            self._emit(core.worker_line(obj))
        code = await process.wait()
        self.process = None
        self._emit(core.worker_exited(code, list(process.stderr_tail)))
        return code

    # --- the link -------------------------------------------------------------------------

    def _on_command(self, msg: Any, message_id: str) -> None:
        core = self.core
        if core is None:
            return
        line, outs = core.command(msg, message_id)
        self._emit(outs)
        if line is None:
            return
        process = self.process
        if process is None or not process.send(line):
            self._emit([core.not_sent(message_id)])

    def _emit(self, outs: list[Out]) -> None:
        for out in outs:
            try:
                self.rover.publish(out.topic, out.msg)
            except (LookupError, RuntimeError):
                log.exception("%s: could not publish %s", self.name, out.topic)
