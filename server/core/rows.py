"""The rows of a read-only Core statement, on a session's connection, as cheaply as SQLite allows.

SQLAlchemy's execution of a statement (its cache key, the execution context, the cursor
result) costs several times what SQLite's own `execute` and `fetchall` cost on a small read,
and every request runs two. On the inline SQLite driver (`server.core.sqlite_driver`) a
statement's rows are read here below that machinery, from what SQLAlchemy itself made of the
statement, kept once per statement and dialect (`_Prepared`): its compiled SQL, the order of
its bind parameters and their processors (from the statement's own compiled object), and the
row factory of its first execution's result (so every column converts as SQLAlchemy converts
it: UTCDateTime, JSON, enums). The statement runs on the DB-API connection the session's
connection holds, so in its transaction, and sees what the unit of work wrote.

The first execution of a statement on a dialect goes SQLAlchemy's way, and what it sent to the
driver (its SQL and parameters) must be what this module would send, or the statement keeps
SQLAlchemy's way for good. So does every statement on another driver (PostgreSQL, aiosqlite),
every execution with statement listeners or echo on (what they see is SQLAlchemy's), and
every execution that fails (run again SQLAlchemy's way, so its error is SQLAlchemy's,
wrapped, and its `handle_error` listeners called).

Rows come as SQLAlchemy's `Row`s, or (`plain`) as tuples of the same values: SQLAlchemy's
own "interim" rows of the same result (its processors applied, no `Row` made), for a caller
that unpacks them by position (a page of 50 rows: 7 µs less, and as much again unpacking
tuples rather than rows).
"""

from __future__ import annotations

import sqlite3
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from sqlalchemy import Connection, Engine, Executable
from sqlalchemy.engine import Dialect
from sqlalchemy.pool import PoolProxiedConnection
from sqlalchemy.sql.compiler import SQLCompiler
from sqlalchemy.sql.elements import ClauseElement

from server.core import sqlite_driver

# statements kept a dialect, at most: the read statements are built once (a module's
# constants, or `functools.cache`), so a few dozen; one built a call is never run twice, and
# the oldest go first
MAX_PREPARED = 512


class _Prepared:
    """What one statement is on one dialect, once (see the module)."""

    __slots__ = ("binds", "compiled", "expanded", "make_rows", "make_values", "sql", "statement")

    def __init__(self, statement: Executable, compiled: SQLCompiler) -> None:
        self.statement = statement  # (held: the cache is keyed by its id)
        self.compiled = compiled
        self.sql: str = compiled.string
        # expanding parameters (`IN` of a list) and the like change the SQL a call: their
        # state is SQLAlchemy's own, a call (still far less than an execution)
        self.expanded = bool(
            compiled.literal_execute_params
            or compiled.post_compile_params
            or compiled.escaped_bind_names
            or (compiled._collect_params and compiled._collected_params)
        )
        self.binds: tuple[_Bind, ...] = () if self.expanded else _binds_of(compiled)
        self.make_rows: Callable[[Sequence[Any]], Any] | None = None  # (a list of `Row`)
        # (SQLAlchemy's "interim" rows: tuples, each value as its `Row` would hold it)
        self.make_values: Callable[[Sequence[Any]], Any] | None = None

    def sql_and_parameters(self, params: Mapping[str, Any]) -> tuple[str, tuple[Any, ...]]:
        """The SQL and the positional parameters SQLAlchemy sends the driver for `params`."""
        if not self.expanded:
            return self.sql, tuple([bind.value_in(params) for bind in self.binds])
        compiled = self.compiled
        values = compiled.construct_params(params, escape_names=False)
        state = compiled._process_parameters_for_postcompile(values)
        processors = {**compiled._bind_processors, **state.processors}
        assert state.positiontup is not None
        return state.statement, tuple(
            processors[key](state.parameters[key])  # type: ignore[operator]
            if key in processors
            else state.parameters[key]
            for key in state.positiontup
        )


class _Bind:
    """One positional parameter: where its value comes from, and its bind processor."""

    __slots__ = ("key", "name", "param", "processor", "required")

    def __init__(self, param: Any, name: str, processor: Callable[[Any], Any] | None) -> None:
        self.param = param
        self.key: str = param.key
        self.name = name
        self.required: bool = param.required
        self.processor = processor

    def value_in(self, params: Mapping[str, Any]) -> Any:
        # as `SQLCompiler.construct_params`: by the parameter's key, then its compiled name,
        # then its own value (a literal in the statement)
        if self.key in params:
            value = params[self.key]
        elif self.name in params:
            value = params[self.name]
        elif self.required:
            from sqlalchemy import exc

            raise exc.InvalidRequestError(
                f"A value is required for bind parameter {self.key!r}", code="cd3x"
            )
        else:
            param = self.param
            value = param.effective_value if param.callable else param.value
        processor = self.processor
        return value if processor is None else processor(value)


def _binds_of(compiled: SQLCompiler) -> tuple[_Bind, ...]:
    by_name = {name: param for param, name in compiled.bind_names.items()}
    processors: Mapping[str, Any] = compiled._bind_processors
    assert compiled.positiontup is not None
    return tuple(_Bind(by_name[name], name, processors.get(name)) for name in compiled.positiontup)


class _Ordinary:
    """A statement that goes SQLAlchemy's way (see `_first`)."""

    __slots__ = ("statement",)
    make_rows = None
    make_values = None

    def __init__(self, statement: Executable) -> None:
        self.statement = statement


_Kept = dict[int, _Prepared | _Ordinary]
# a dialect's statements, kept on the dialect itself (gone with it): read on every statement,
# an attribute is a fifth of a `WeakKeyDictionary` lookup (which makes a weak reference each)
_KEPT_ATTRIBUTE = "_marsyard_kept_statements"


def _kept_of(dialect: Dialect) -> _Kept:
    kept: _Kept | None = getattr(dialect, _KEPT_ATTRIBUTE, None)
    if kept is None:
        kept = {}
        setattr(dialect, _KEPT_ATTRIBUTE, kept)
    return kept


def _listened(connection: Connection) -> bool:
    """Whether anything listens to `connection`'s statements (events, echo): then they go
    SQLAlchemy's way, where the listeners are called."""
    if connection._echo:
        return True
    if not (connection._has_events or connection.engine._has_events):
        return False
    return _listens(connection.dispatch)


def _listens(dispatch: Any) -> bool:
    return bool(
        dispatch.before_execute
        or dispatch.after_execute
        or dispatch.before_cursor_execute
        or dispatch.after_cursor_execute
    )


def execute_rows(
    connection: Connection,
    statement: Executable,
    params: Mapping[str, Any],
    *,
    plain: bool = False,
) -> list[Any]:
    """The rows of the read-only Core `statement` with `params`, on `connection` (in its
    transaction): as `connection.execute(statement, params).all()` gives them (see the
    module); `plain`, as tuples of the same values (no `Row` made where they are read below
    SQLAlchemy's execution: a third of the cost of each row). Only from inside
    `AsyncSession.run_sync` or the like, as `run_inline`."""
    rows = rows_now(connection, statement, params, plain=plain)
    if rows is not None:
        return rows
    if (
        sqlite_driver.inline_connection_of(connection) is None
        or connection._transaction is None
        or _listened(connection)
    ):
        return _ordinary(connection, statement, params, plain)
    kept = _kept_of(connection.dialect)
    entry = kept.get(id(statement))
    if entry is None or entry.statement is not statement:
        return _first(kept, connection, statement, params, plain)
    # a statement that goes SQLAlchemy's way, or a read that failed below it: run again
    # SQLAlchemy's way, for its error as it raises it (wrapped, the connection invalidated
    # if it should be; a read run twice changes nothing)
    return _ordinary(connection, statement, params, plain)


def rows_now(
    connection: Connection,
    statement: Executable,
    params: Mapping[str, Any],
    *,
    plain: bool = False,
) -> list[Any] | None:
    """`execute_rows`'s rows where they are read below SQLAlchemy's execution (a statement
    kept, on the inline SQLite driver, nothing listening): read at once, from anywhere on
    the event loop's thread, a greenlet or not (nothing in it waits). None where
    `execute_rows` goes SQLAlchemy's way, or the read failed: that is `execute_rows`'s to
    do, inside `run_sync`."""
    driver = sqlite_driver.inline_connection_of(connection)
    if driver is None or connection._transaction is None or _listened(connection):
        return None
    return _kept_rows(driver, connection.dialect, statement, params, plain)


def pooled_rows_now(
    engine: Engine,
    pooled: PoolProxiedConnection,
    statement: Executable,
    params: Mapping[str, Any],
    *,
    plain: bool = False,
) -> list[Any] | None:
    """`rows_now` on `engine`'s pooled DB-API connection `pooled`, which no `Connection`
    holds (a unit of work's, while none was needed: `server.core.unit_of_work.Unit`): read at
    once, as `rows_now` reads it, where it would be on such a `Connection`; None otherwise
    (then a `Connection` on `pooled`, and `execute_rows`)."""
    driver = sqlite_driver.inline_connection_of_pooled(pooled)
    if driver is None:
        return None
    if engine._should_log_info() or (engine._has_events and _listens(engine.dispatch)):
        return None
    return _kept_rows(driver, engine.dialect, statement, params, plain)


def _kept_rows(
    driver: sqlite_driver.Connection,
    dialect: Dialect,
    statement: Executable,
    params: Mapping[str, Any],
    plain: bool,
) -> list[Any] | None:
    entry = _kept_of(dialect).get(id(statement))
    if entry is None or entry.statement is not statement:
        return None
    make = entry.make_values if plain else entry.make_rows
    if make is None:
        return None
    assert isinstance(entry, _Prepared)
    sql, parameters = entry.sql_and_parameters(params)
    try:
        found = driver.read_now(sql, parameters)
    except sqlite3.Error:
        return None
    return make(found)


def _ordinary(
    connection: Connection, statement: Executable, params: Mapping[str, Any], plain: bool
) -> list[Any]:
    rows = sqlite_driver.run_inline(
        connection, lambda: list(connection.execute(statement, params).all())
    )
    return [tuple(row) for row in rows] if plain else rows


def _first(
    kept: _Kept,
    connection: Connection,
    statement: Executable,
    params: Mapping[str, Any],
    plain: bool,
) -> list[Any]:
    """`statement`'s first execution on this dialect, SQLAlchemy's way: kept for the next
    ones if it reads rows on the reading connection and sent the driver what
    `_Prepared.sql_and_parameters` would."""
    result = sqlite_driver.run_inline(connection, lambda: connection.execute(statement, params))
    rows = list(result.all())
    context: Any = result.context
    prepared: _Prepared | None = None
    compiled = (
        statement.compile(dialect=connection.dialect)
        if isinstance(statement, ClauseElement)
        else None
    )
    if (
        isinstance(compiled, SQLCompiler)
        and compiled.positional
        and not (compiled.isinsert or compiled.isupdate or compiled.isdelete)
        and not statement._execution_options
        and not connection._execution_options
        and result.returns_rows
        and sqlite_driver.reads_only(context.statement)
    ):
        prepared = _Prepared(statement, compiled)
        try:
            sent = prepared.sql_and_parameters(params)
        except Exception:
            prepared = None
        else:
            if sent != (context.statement, tuple(context.parameters[0])):
                prepared = None
    if len(kept) >= MAX_PREPARED:
        del kept[next(iter(kept))]
    if prepared is None:
        kept[id(statement)] = _Ordinary(statement)
    else:
        prepared.make_rows, make_values = result._row_getter[1:3]
        # (Rows, not tuples, where SQLAlchemy logs each row: then read its way)
        if result._row_logging_fn is None:
            prepared.make_values = make_values
        kept[id(statement)] = prepared
    return [tuple(row) for row in rows] if plain else rows
