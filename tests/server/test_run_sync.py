"""`server.core.database.run_sync`: a synchronous call run as `AsyncSession.run_sync` runs it,
on greenlets kept from one call to the next: what it returns or raises comes back, what it
awaits (`await_`) is awaited, and calls waiting at once each have their own greenlet."""

from __future__ import annotations

import asyncio
import contextvars

import pytest
from sqlalchemy.util import await_

from server.core.unit_of_work import run_sync

_WHO = contextvars.ContextVar[str]("who")


async def test_a_calls_value_and_error_come_back_and_the_next_call_runs_as_well() -> None:
    assert await run_sync(lambda a, b: a + b, 2, 3) == 5

    def fails() -> None:
        raise ValueError("the call failed")

    with pytest.raises(ValueError, match="the call failed"):
        await run_sync(fails)
    assert await run_sync(lambda: "after an error") == "after an error"


async def test_calls_that_wait_at_once_each_get_their_own_answer_and_context() -> None:
    """Each call awaits (hands its awaitable to its caller) while the other waits too; each
    sees its own task's context variables and gets its own result back."""
    both_waiting = asyncio.Barrier(2)

    def waits(name: str) -> str:
        await_(both_waiting.wait())
        return f"{name}: {_WHO.get()}"

    async def task(name: str) -> str:
        _WHO.set(name)
        return await run_sync(waits, name)

    assert await asyncio.gather(task("a"), task("b")) == ["a: a", "b: b"]


async def test_an_error_of_what_a_call_awaits_reaches_the_call_and_a_cancel_ends_it() -> None:
    async def broken() -> None:
        raise KeyError("awaited")

    def handles() -> str:
        try:
            await_(broken())
        except KeyError:
            return "handled"
        return "not raised"

    assert await run_sync(handles) == "handled"

    started = asyncio.Event()
    cleaned_up: list[bool] = []

    def hangs() -> None:
        started.set()
        try:
            await_(asyncio.Event().wait())
        finally:
            cleaned_up.append(True)

    waiting = asyncio.ensure_future(run_sync(hangs))
    await started.wait()
    waiting.cancel()
    with pytest.raises(asyncio.CancelledError):
        await waiting
    assert cleaned_up == [True], "the cancelled call did not unwind"
    assert await run_sync(lambda: "still works") == "still works"
