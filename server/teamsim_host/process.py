"""The worker process: `python -m teamsim.worker` in a subprocess, never blocking the loop.

Its stdout is read in chunks through a `LineSplitter` (a line longer than `max_line_bytes`
is dropped and logged); its stderr is logged line by line (the last few kept, to say why it
died); its stdin takes one JSON object a line. `stop()` asks it to stop, then terminates, then
kills, so no worker outlives its run.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import sys
from collections import deque
from collections.abc import AsyncIterator, Sequence
from typing import Any

import orjson

from server.teamsim_host.lines import LineSplitter

log = logging.getLogger(__name__)
CHUNK = 65_536
STDERR_KEPT = 5


def worker_command(args: Sequence[str], python: str = sys.executable) -> list[str]:
    return [python, "-m", "teamsim.worker", *args]


class WorkerProcess:
    def __init__(self, process: asyncio.subprocess.Process, name: str, max_line_bytes: int):
        self.process = process
        self.name = name
        self.max_line_bytes = max_line_bytes
        self.stderr_tail: deque[str] = deque(maxlen=STDERR_KEPT)
        self.dropped_lines = 0
        self.ready = False  # it has said something: it reads its stdin now
        self._stderr_task = asyncio.create_task(self._log_stderr(), name=f"{name}-stderr")

    @classmethod
    async def start(
        cls, command: Sequence[str], *, name: str, max_line_bytes: int, env: dict[str, str] | None
    ) -> WorkerProcess:
        process = await asyncio.create_subprocess_exec(
            *command,
            stdin=asyncio.subprocess.PIPE,
            stdout=asyncio.subprocess.PIPE,
            stderr=asyncio.subprocess.PIPE,
            env=env,
        )
        log.info("%s started (pid %s)", name, process.pid)
        return cls(process, name, max_line_bytes)

    @property
    def pid(self) -> int:
        return self.process.pid

    @property
    def returncode(self) -> int | None:
        return self.process.returncode

    async def lines(self) -> AsyncIterator[Any]:
        """Each JSON line of stdout, parsed, until it closes; a line that is not JSON is logged."""
        stdout = self.process.stdout
        assert stdout is not None
        splitter = LineSplitter(self.max_line_bytes)
        while True:
            chunk = await stdout.read(CHUNK)
            lines = splitter.feed(chunk) if chunk else []
            if not chunk:
                last = splitter.finish()
                lines = [last] if last else []
            if splitter.dropped > self.dropped_lines:
                log.warning(
                    "%s: dropped a line longer than %d bytes", self.name, self.max_line_bytes
                )
                self.dropped_lines = splitter.dropped
            for line in lines:
                self.ready = True
                try:
                    yield orjson.loads(line)
                except orjson.JSONDecodeError:
                    log.warning("%s: not a JSON line: %r", self.name, line[:200])
            if not chunk:
                return

    def send(self, obj: dict[str, Any]) -> bool:
        """Write one line to stdin (buffered; the worker reads it soon). False if it is gone."""
        stdin = self.process.stdin
        if stdin is None or stdin.is_closing() or self.process.returncode is not None:
            return False
        try:
            stdin.write(orjson.dumps(obj) + b"\n")
        except (ConnectionError, RuntimeError):
            return False
        return True

    async def wait(self) -> int:
        code = await self.process.wait()
        with contextlib.suppress(asyncio.CancelledError):
            await self._stderr_task
        return code

    async def stop(self, grace_s: float) -> int:
        """Ask it to stop; after `grace_s` terminate, after as long again kill. Its exit code.

        One still starting (not reading its stdin yet) is terminated at once."""
        if self.process.returncode is None:
            self.send({"op": "stop"})
            with contextlib.suppress(Exception):
                if self.process.stdin is not None:
                    self.process.stdin.close()
            asking = [None] if self.ready else []
            for action in (*asking, self.process.terminate, self.process.kill):
                if action is not None:
                    with contextlib.suppress(ProcessLookupError):
                        action()
                try:
                    await asyncio.wait_for(asyncio.shield(self.process.wait()), grace_s)
                    break
                except TimeoutError:
                    log.warning("%s did not stop in %.1f s", self.name, grace_s)
        return await self.wait()

    async def _log_stderr(self) -> None:
        stderr = self.process.stderr
        assert stderr is not None
        splitter = LineSplitter(4096)
        while True:
            chunk = await stderr.read(CHUNK)
            lines = splitter.feed(chunk) if chunk else [splitter.finish() or b""]
            for raw in lines:
                text = raw.decode(errors="replace").rstrip()
                if text:
                    self.stderr_tail.append(text)
                    log.warning("%s: %s", self.name, text)
            if not chunk:
                return
