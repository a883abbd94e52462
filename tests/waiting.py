"""Waiting for a condition with a generous deadline, instead of sleeping a fixed time.

The machine that runs the suite is shared and slow at times: a test waits for what it expects
to become true, and fails (saying what it waited for, and what it last saw) only when that has
not happened long after it should have.
"""

from __future__ import annotations

import asyncio
import inspect
import time
from collections.abc import Awaitable, Callable
from typing import TypeVar

T = TypeVar("T")

# far longer than anything in the suite takes on an idle machine
DEADLINE_S = 30.0
# a websocket's opening handshake (websockets' own default is 10 s): the first one a fresh
# server answers does its cold work (about 0.2 s of CPU), which took 12 s of a test worker
# given 1.5% of a core (a loaded shared machine, the suite at nice 10); pass it as
# `open_timeout` to every `websockets.connect` of the suite
HANDSHAKE_S = DEADLINE_S


async def eventually(
    condition: Callable[[], T | Awaitable[T]],
    *,
    what: str,
    within_s: float = DEADLINE_S,
    every_s: float = 0.05,
) -> T:
    """The first truthy value of `condition()` (sync or async), polled until `within_s`."""
    deadline = time.monotonic() + within_s
    while True:
        value = condition()
        if inspect.isawaitable(value):
            value = await value
        if value:
            return value  # type: ignore[return-value]
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: still not so after {within_s:.0f} s (last: {value!r})")
        await asyncio.sleep(every_s)
