"""A planned route's request handled by one function: what FastAPI's `request_response` and
its request handler do for a route of the app's shape, without what that shape never uses.

For every request, FastAPI's route app opens two exit stacks (for `yield` dependencies),
asks OpenTelemetry's context four times whether the request is traced, looks up the
endpoint's source location for error messages, and passes the solved dependencies, the
answer and its arguments through a chain of helpers: some 25 µs a request in process, on
`/healthz` (then 65 µs) as on every other route. A route whose dependencies have a plan
(`server.core.dependency_plan`: no `yield`, no `BackgroundTasks`) and whose endpoint is an
`async def` returning one answer (not a stream, not server-sent events) and reading, if
anything, a JSON body (not a form) needs none of it. `direct_handler` handles its request
as FastAPI's handler does, step for step: the body read and refused with the same errors,
the dependencies solved by the plan, the endpoint called, its answer validated and
serialized by the route's response field (a model's, or `jsonable_encoder`), the status
code and headers of a `Response` parameter applied, a 422 raised with the same errors.
`direct_app` hands what it raises to Starlette's per-route exception handling, as FastAPI
does (set up for the request that raised, not for every request).

A request FastAPI must see is handed to FastAPI's own route app: one while the app overrides
dependencies (an override may `yield`), or that FastAPI's telemetry traces; so is every
request to a route of another shape. (`tests/server/test_route_handler.py`: on every route
of the app, and on a route of each shape, both give the same status, headers and body.)
"""

from __future__ import annotations

import email.message
import inspect
import json
from collections.abc import Callable, Coroutine
from contextlib import AsyncExitStack
from typing import Any

from fastapi import params
from fastapi.datastructures import DefaultPlaceholder
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError, ResponseValidationError
from fastapi.routing import APIRoute
from fastapi.utils import is_body_allowed_for_status_code
from starlette._exception_handler import wrap_app_handling_exceptions
from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.responses import Response
from starlette.types import ASGIApp, Receive, Scope, Send

from server.core.dependency_plan import Plan, compile_plan

try:  # what FastAPI's handler uses that it does not export (see `direct_handler`)
    from fastapi._body_limit import MAX_BODY_SIZE_SCOPE_KEY, get_body_limit_error
    from fastapi._compat import Undefined
    from fastapi.routing import _extract_endpoint_context
except ImportError:  # another FastAPI: its own handler on every route
    DIRECT = False
else:
    DIRECT = True

Handler = Callable[[Request], Coroutine[Any, Any, Response]]
TELEMETRY_KEY = "fastapi.telemetry"  # (in the scope of a request FastAPI's telemetry traces)
FILE_STACK_KEY = "fastapi_middleware_astack"  # (what FastAPI's handler closes files on)


def direct_handler(route: APIRoute) -> Handler | None:
    """`route`'s request handler, as FastAPI's does it, or None where `route` has what it
    does not do (see the module)."""
    if not DIRECT or route.max_body_size is not None:
        return None
    call = route.dependant.call
    body_field = route.body_field
    if (
        not inspect.iscoroutinefunction(call)  # (not a generator, not a plain def)
        or route.is_sse_stream
        or route.is_json_stream
        or route.stream_item_field is not None
        or (body_field is not None and isinstance(body_field.field_info, params.Form))
    ):
        return None
    plan = compile_plan(route.dependant)
    if plan is None:
        return None
    return _handler(route, plan)


def _handler(route: APIRoute, plan: Plan) -> Handler:
    call = route.dependant.call
    assert call is not None
    root = plan.root
    embed_body_fields = route._embed_body_fields
    reads_body = route.body_field is not None
    strict_content_type = route.strict_content_type
    if isinstance(strict_content_type, DefaultPlaceholder):
        strict_content_type = strict_content_type.value
    response_field = route.response_field
    response_class = route.response_class
    # (FastAPI's "fast path": a model's answer dumped straight to JSON bytes by Pydantic)
    dump_json = response_field is not None and isinstance(response_class, DefaultPlaceholder)
    if isinstance(response_class, DefaultPlaceholder):
        response_class = response_class.value
    dump_options: dict[str, Any] = {
        "include": route.response_model_include,
        "exclude": route.response_model_exclude,
        "by_alias": route.response_model_by_alias,
        "exclude_unset": route.response_model_exclude_unset,
        "exclude_defaults": route.response_model_exclude_defaults,
        "exclude_none": route.response_model_exclude_none,
    }
    status_code = route.status_code

    def endpoint_context(request: Request) -> Any:
        """Where the endpoint is, for a validation error's message (as FastAPI builds it)."""
        context = dict(_extract_endpoint_context(call))
        mount_path = request.scope.get("root_path", "").rstrip("/")
        context["path"] = f"{request.method} {mount_path}{route.dependant.path}"
        return context

    async def handle(request: Request) -> Response:
        body: Any = Undefined
        if reads_body:
            body = await _json_body(request, strict_content_type, endpoint_context)
        # the `Response` a dependency may take, to set the answer's status and headers:
        # made only for a graph that takes one (no one else sees it)
        sub_response = _sub_response() if plan.takes_response else None
        if root.leaf:
            values, errors = root.read(request, sub_response)
        else:
            values, errors = await root.solve(request, body, embed_body_fields, {}, sub_response)
        if errors:
            raise RequestValidationError(
                errors,
                body=None if body is Undefined else body,
                endpoint_ctx=endpoint_context(request),
            )
        answer = await call(**values)
        if isinstance(answer, Response):
            return answer
        # (as FastAPI's `_build_response_args`: the route's status, a sub-response's wins)
        status = status_code
        if sub_response is not None and sub_response.status_code:
            status = sub_response.status_code
        status_args: dict[str, Any] = {} if status is None else {"status_code": status}
        if response_field is None:
            response = response_class(jsonable_encoder(answer), **status_args)
        else:
            value, validation_errors = response_field.validate(answer, {}, loc=("response",))
            if validation_errors:
                raise ResponseValidationError(
                    errors=validation_errors, body=answer, endpoint_ctx=endpoint_context(request)
                )
            if dump_json:
                content = response_field.serialize_json(value, **dump_options)
                response = Response(content, media_type="application/json", **status_args)
            else:
                content = response_field.serialize(value, **dump_options)
                response = response_class(content, **status_args)
        if not is_body_allowed_for_status_code(response.status_code):
            response.body = b""
        if sub_response is not None:
            response.raw_headers.extend(sub_response.raw_headers)
        return response

    return handle


def _sub_response() -> Response:
    """The `Response` FastAPI hands a dependency or endpoint that takes one."""
    response = Response()
    del response.headers["content-length"]
    response.status_code = None  # type: ignore[assignment]
    return response


async def _json_body(request: Request, strict_content_type: bool, endpoint_context: Any) -> Any:
    """The request's body as FastAPI's handler reads it for a route with a (non-form) body:
    its JSON, or its bytes when they are not declared JSON, or Undefined when empty."""
    try:
        body_bytes = await request.body()
        if not body_bytes:
            return Undefined
        content_type = request.headers.get("content-type")
        if not content_type:
            return body_bytes if strict_content_type else await request.json()
        message = email.message.Message()
        message["content-type"] = content_type
        if message.get_content_maintype() == "application":
            subtype = message.get_content_subtype()
            if subtype == "json" or subtype.endswith("+json"):
                return await request.json()
        return body_bytes
    except json.JSONDecodeError as exc:
        error = {
            "type": "json_invalid",
            "loc": ("body", exc.pos),
            "msg": "JSON decode error",
            "input": {},
            "ctx": {"error": exc.msg},
        }
        raise RequestValidationError(
            [error], body=exc.doc, endpoint_ctx=endpoint_context(request)
        ) from exc
    except HTTPException:
        raise
    except Exception as exc:
        if MAX_BODY_SIZE_SCOPE_KEY in request.scope and (limit := get_body_limit_error(exc)):
            raise limit from exc
        raise HTTPException(status_code=400, detail="There was an error parsing the body") from exc


def with_file_stack(fastapi_app: ASGIApp) -> ASGIApp:
    """FastAPI's route app, given the exit stack its handler closes a form's files on.
    FastAPI opens that stack for every request, in a middleware (`AsyncExitStackMiddleware`);
    an app whose routes all open their own leaves that middleware out (`server.app`)."""

    async def app(scope: Scope, receive: Receive, send: Send) -> None:
        if FILE_STACK_KEY in scope:  # (the app's middleware opened it)
            await fastapi_app(scope, receive, send)
            return
        async with AsyncExitStack() as stack:
            scope[FILE_STACK_KEY] = stack
            await fastapi_app(scope, receive, send)

    return app


def direct_app(route: APIRoute, handler: Handler, fastapi_app: ASGIApp) -> ASGIApp:
    """`route`'s ASGI app: `handler` inside Starlette's exception handling (the app's error
    handlers answer what it raises, as on any route), or FastAPI's own route app for a
    request that needs it (see the module)."""
    provider = route.dependency_overrides_provider

    async def app(scope: Scope, receive: Receive, send: Send) -> None:
        if TELEMETRY_KEY in scope or (provider is not None and provider.dependency_overrides):
            await fastapi_app(scope, receive, send)
            return
        request = Request(scope, receive, send)
        try:
            response = await handler(request)
        except Exception as exc:
            # answered by Starlette's per-route handling, as it answers what a route raises
            # (by the app's handlers, given this request); wrapped only when there is one
            await wrap_app_handling_exceptions(_raising(exc), request)(scope, receive, send)
            return
        # (what sending it raises, Starlette's handling in the app's middleware answers as
        # the route's would: the same handlers, and the answer had started)
        await response(scope, receive, send)

    return app


def _raising(exc: Exception) -> ASGIApp:
    async def app(scope: Scope, receive: Receive, send: Send) -> None:
        raise exc

    return app
