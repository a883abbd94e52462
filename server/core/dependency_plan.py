"""A route's dependencies solved by a plan compiled once, not by walking FastAPI's graph anew
on every request.

FastAPI's `solve_dependencies` recurses through a route's dependency graph on every request
and, at each node, works out again what never changes: the node's cache key (its security
scopes and scope, found by walking its sub-graph), whether its function is a generator or a
coroutine, which of its parameter lists are empty, and for each parameter its names, whether
it is a sequence, whether it is a model of parameters: 12-19% of the time in process of
each of `bench/api.py`'s reads. `compile_plan` does that work once, when the route is built,
and a request runs the dependencies in the order FastAPI's recursion calls them, with the
same per-request cache (keyed as FastAPI keys it: a dependency asked for twice runs once,
unless `use_cache=False`), errors collected in the same order, each parameter read from the
request as `request_params_to_args` reads it and validated by FastAPI's own function (a 422
is the same to the byte), the body by `request_body_to_args`. The route's handler stays
FastAPI's own (`plan_handler`): only the name it calls to solve its dependencies is bound to
the plan.

A graph with what the plan does not do (a `yield` dependency, one of lifespan scope,
security scopes, `BackgroundTasks`, a websocket parameter, a concurrency limit) has no plan:
its route keeps FastAPI's solver. So does a request while the app overrides dependencies,
and every route if FastAPI's private helpers named below go away (`PLANNABLE`).
(`tests/server/test_dependency_plan.py`: on every route of the app, both give the same
answers to the same requests.)
"""

from __future__ import annotations

import copy
import functools
import types
from collections.abc import Callable, Coroutine
from dataclasses import dataclass
from typing import Any
from urllib.parse import parse_qsl

from fastapi.dependencies.models import Dependant
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import QueryParams
from starlette.requests import Request
from starlette.responses import Response

try:  # what FastAPI's solver computes and calls (see `compile_plan`)
    from fastapi._compat import Undefined, field_annotation_is_sequence
    from fastapi.dependencies.models import (
        _get_cache_key,
        _is_async_gen_callable,
        _is_coroutine_callable,
        _is_gen_callable,
        _uses_scopes,
    )
    from fastapi.dependencies.utils import (
        SolvedDependency,
        _get_param_aliases,
        _get_param_model,
        _is_json_field,
        _validate_value_with_model_field,
        request_body_to_args,
        request_params_to_args,
        solve_dependencies,
    )
except ImportError:  # another FastAPI: its own solver on every route
    PLANNABLE = False
else:
    PLANNABLE = True

Handler = Callable[[Request], Coroutine[Any, Any, Response]]
Values = dict[str, Any]
Errors = list[Any]
Cache = dict[Any, Any]


def _path_params(request: Request) -> Any:
    return request.path_params


def _query_params(request: Request) -> Any:
    """`request.query_params`, made as Starlette makes it, for half the cost: its pairs as
    `parse_qsl` gives them (Starlette copies each pair's strings into new strings, twice,
    and its dict of them, as Starlette's, keeps each name's last value), kept on the request
    where Starlette keeps its own (its property then returns these)."""
    known = request.__dict__.get("_query_params")
    if known is not None:
        return known
    query_string: bytes = request.scope["query_string"]
    pairs = parse_qsl(query_string.decode("latin-1"), keep_blank_values=True)
    params = QueryParams.__new__(QueryParams)
    params._list = pairs
    params._dict = dict(pairs)
    request._query_params = params
    return params


def _headers(request: Request) -> Any:
    return request.headers


def _cookies(request: Request) -> Any:
    return request.cookies


@dataclass(frozen=True, slots=True)
class Node:
    """One dependant: its sub-dependencies (`Step`s, in order), then its own parameters."""

    steps: tuple[Step, ...]
    # (its reader, where the request holds them): path, query, header, cookie, in FastAPI's order
    params: tuple[tuple[Callable[[Any], tuple[Values, Errors]], Callable[[Request], Any]], ...]
    body_params: list[Any]
    request_names: tuple[str, ...]  # a `Request` or `HTTPConnection` parameter
    response_name: str | None
    leaf: bool  # no sub-dependencies, no body: its values read from the request alone

    async def solve(
        self,
        request: Request,
        body: Any,
        embed_body_fields: bool,
        cache: Cache,
        response: Response | None,  # (None: no node takes one, `Plan.takes_response`)
    ) -> tuple[Values, Errors]:
        """What FastAPI's `solve_dependencies` returns for this node (its values, errors)."""
        values: Values = {}
        errors: Errors = []
        for step in self.steps:
            node = step.node
            if node.leaf:
                sub_values, sub_errors = node.read(request, response)
            else:
                sub_values, sub_errors = await node.solve(
                    request, body, embed_body_fields, cache, response
                )
            if sub_errors:
                errors.extend(sub_errors)
                continue
            key = step.key
            if step.use_cache and key in cache:
                solved = cache[key]
            elif step.awaited:
                solved = await step.call(**sub_values)
            else:
                solved = await run_in_threadpool(step.call, **sub_values)
            if step.name is not None:
                values[step.name] = solved
            if key not in cache:
                cache[key] = solved
        self._read_params(values, errors, request)
        if self.body_params:
            body_values, body_errors = await request_body_to_args(
                body_fields=self.body_params,
                received_body=body,
                embed_body_fields=embed_body_fields,
            )
            values.update(body_values)
            errors.extend(body_errors)
        self._add_connections(values, request, response)
        return values, errors

    def read(self, request: Request, response: Response | None) -> tuple[Values, Errors]:
        """`solve` of a leaf, without a coroutine."""
        values: Values = {}
        errors: Errors = []
        self._read_params(values, errors, request)
        self._add_connections(values, request, response)
        return values, errors

    def _read_params(self, values: Values, errors: Errors, request: Request) -> None:
        for reader, received in self.params:
            param_values, param_errors = reader(received(request))
            values.update(param_values)
            errors += param_errors

    def _add_connections(self, values: Values, request: Request, response: Response | None) -> None:
        for name in self.request_names:
            values[name] = request
        if self.response_name:
            values[self.response_name] = response


@dataclass(frozen=True, slots=True)
class Step:
    """A sub-dependency as its parent calls it."""

    node: Node
    name: str | None
    call: Callable[..., Any]
    key: Any  # FastAPI's cache key: (call, security scopes, scope)
    use_cache: bool
    awaited: bool  # an `async def` (else a worker thread runs it, as FastAPI does)


@dataclass(frozen=True, slots=True)
class Param:
    """One path, query, header or cookie parameter, read as `request_params_to_args` reads
    it, with what that works out from the field alone worked out once."""

    field: Any  # FastAPI's ModelField
    keys: tuple[str, ...]  # the request's names for it, in FastAPI's order of preference
    where: str  # "query", "header", ... (the first part of an error's `loc`)
    listed: bool  # a sequence read with `getlist` (from a query string or headers)
    sequence: bool  # a sequence: an empty one counts as absent
    default_as_is: bool  # absent, it is a copy of its default, not validated
    default: Any
    default_copied: bool  # (an int, a str or None is its own copy: `deepcopy` says so)


_OWN_COPIES = frozenset({int, float, bool, str, bytes, type(None)})


def _params_reader(fields: list[Any], multi: bool) -> Callable[[Any], tuple[Values, Errors]]:
    """What `request_params_to_args(fields, received)` returns, as a function of `received`
    (`multi`: a query string's or headers' multi-dict). FastAPI's own function where a field
    is a model of parameters."""
    if any(_get_param_model(field) is not None for field in fields):
        return functools.partial(request_params_to_args, fields)
    params = []
    for field in fields:
        info = field.field_info
        sequence = field_annotation_is_sequence(info.annotation)
        # (FastAPI copies the default of an absent one, and validates it only if told to)
        as_is = not info.is_required() and not info.validate_default
        as_is = as_is and info.default_factory is None
        default = field.default if as_is else None
        params.append(
            Param(
                field=field,
                keys=tuple(key for _, key in _get_param_aliases(field)),
                where=info.in_.value,
                listed=multi and sequence and not _is_json_field(field),
                sequence=sequence,
                default_as_is=as_is,
                default=default,
                default_copied=type(default) not in _OWN_COPIES,
            )
        )

    def read(received: Any) -> tuple[Values, Errors]:
        values: Values = {}
        errors: Errors = []
        for param in params:
            keys = param.keys
            key = keys[0]
            if len(keys) > 1:
                key = next((key for key in keys if key in received), key)
            value = received.getlist(key) if param.listed else received.get(key, None)
            if value is None or (param.sequence and len(value) == 0):
                if param.default_as_is:
                    default = param.default
                    values[param.field.name] = (
                        copy.deepcopy(default) if param.default_copied else default
                    )
                    continue
                value = Undefined
            value, field_errors = _validate_value_with_model_field(
                field=param.field, value=value, values=values, loc=(param.where, key)
            )
            if field_errors:
                errors.extend(field_errors)
            else:
                values[param.field.name] = value
        return values, errors

    return read


class Unplannable(Exception):
    """A dependency graph with something the plan does not do."""


def _compile_node(dependant: Dependant) -> Node:
    if (
        dependant.background_tasks_param_name
        or dependant.websocket_param_name
        or dependant.security_scopes_param_name
        or dependant.own_oauth_scopes
        or dependant.scope == "lifespan"
        or dependant.concurrency is not None
    ):
        raise Unplannable(dependant.call)
    steps = []
    for sub in dependant.dependencies:
        call = sub.call
        if call is None or _is_gen_callable(call) or _is_async_gen_callable(call):
            raise Unplannable(call)
        if sub.scope == "lifespan" or sub.concurrency is not None:
            raise Unplannable(call)
        steps.append(
            Step(
                node=_compile_node(sub),
                name=sub.name,
                call=call,
                key=_get_cache_key(dependant=sub),
                use_cache=sub.use_cache,
                awaited=_is_coroutine_callable(call),
            )
        )
    sources = (  # (fields, where the request holds them, whether that is a multi-dict)
        (dependant.path_params, _path_params, False),
        (dependant.query_params, _query_params, True),
        (dependant.header_params, _headers, True),
        (dependant.cookie_params, _cookies, False),
    )
    names = (dependant.http_connection_param_name, dependant.request_param_name)
    return Node(
        steps=tuple(steps),
        params=tuple(
            (_params_reader(fields, multi), source) for fields, source, multi in sources if fields
        ),
        body_params=dependant.body_params,
        request_names=tuple(name for name in names if name),
        response_name=dependant.response_param_name,
        leaf=not steps and not dependant.body_params,
    )


@dataclass(frozen=True, slots=True)
class Plan:
    """A route's dependencies, compiled (`compile_plan`); `solve` stands in for FastAPI's
    `solve_dependencies` in the route's handler."""

    dependant: Dependant
    root: Node
    takes_response: bool  # a dependency or the endpoint has a `Response` parameter

    async def solve(self, **kwargs: Any) -> Any:
        request = kwargs["request"]
        provider = kwargs.get("dependency_overrides_provider")
        if (
            kwargs["dependant"] is not self.dependant
            or not isinstance(request, Request)
            or (provider and provider.dependency_overrides)
            or kwargs.get("background_tasks") is not None
            or kwargs.get("response") is not None
            or kwargs.get("dependency_cache") is not None
        ):
            return await solve_dependencies(**kwargs)
        response = Response()  # (the sub-response FastAPI hands a `Response` parameter)
        del response.headers["content-length"]
        response.status_code = None  # type: ignore[assignment]
        cache: Cache = {}
        values, errors = await self.root.solve(
            request, kwargs["body"], kwargs["embed_body_fields"], cache, response
        )
        return SolvedDependency(values, errors, None, response, cache)


def compile_plan(dependant: Dependant) -> Plan | None:
    """`dependant`'s plan, or None where FastAPI's own solver must do (see the module)."""
    if not PLANNABLE or _uses_scopes(dependant=dependant):
        return None
    try:
        root = _compile_node(dependant)
    except Unplannable:
        return None
    return Plan(dependant, root, _takes_response(root))


def _takes_response(node: Node) -> bool:
    return node.response_name is not None or any(_takes_response(s.node) for s in node.steps)


def plan_handler(handler: Handler, plan: Plan) -> Handler:
    """FastAPI's request `handler`, solving its dependencies by `plan`: the same function,
    its global `solve_dependencies` bound to `plan.solve`. `handler` itself where it does not
    call that name (another FastAPI)."""
    if not isinstance(handler, types.FunctionType):
        return handler
    code = handler.__code__
    solver = handler.__globals__.get("solve_dependencies")
    if "solve_dependencies" not in code.co_names or solver is not solve_dependencies:
        return handler
    bound = types.FunctionType(
        code,
        {**handler.__globals__, "solve_dependencies": plan.solve},
        handler.__name__,
        handler.__defaults__,
        handler.__closure__,
    )
    bound.__kwdefaults__ = handler.__kwdefaults__
    bound.__qualname__ = handler.__qualname__
    return bound
