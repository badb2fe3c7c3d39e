"""Errors as the API answers them: ``{"error", "field", "reason"}`` with a fitting status code.

The codes, their statuses and meanings are :data:`ERRORS` (docs/api.md's table is checked
against it); :class:`ApiError` refuses a code that is not there.

Every error except ``timeout`` changed nothing.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException
from starlette.types import Send

__all__ = ["ERRORS", "ApiError", "error_response", "install_error_handlers", "send_error"]

ERRORS: dict[str, tuple[int, str]] = {
    "bad_json": (400, "the body is not JSON"),
    "unauthorized": (401, "bearer token missing or wrong (TCP listeners with a token)"),
    "forbidden_origin": (403, "a page of another origin tried to act or open a stream"),
    "not_found": (404, "no such endpoint, motion or asset"),
    "method_not_allowed": (405, "wrong HTTP method for the endpoint"),
    "body_timeout": (408, "the body did not arrive in time"),
    "rejected": (409, "the control loop refused the command in its present state"),
    "too_large": (413, "the body is larger than the limit (64 KiB)"),
    "unsupported_media_type": (415, "a request that acts was not sent as application/json"),
    "wrong_host": (421, "the Host header is not a name the daemon listens on"),
    "invalid_request": (422, "wrong field, type, unknown field, NaN, out of bounds or limits"),
    "unavailable": (503, "the control loop is not taking commands, or the docs assets are missing"),
    "timeout": (504, "the loop did not decide in time; the command may still take effect"),
}
"""Every ``error`` code the API answers with → (HTTP status, meaning)."""


async def send_error(send: Send, status: int, error: str, reason: str) -> None:
    """Answer an HTTP request with the error body, from a plain ASGI middleware."""
    body = json.dumps(ApiError(status, error, reason).body()).encode()
    headers = [
        (b"content-type", b"application/json"),
        (b"content-length", str(len(body)).encode()),
    ]
    if status == 401:
        headers.append((b"www-authenticate", b"Bearer"))
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})


class ApiError(Exception):
    """An error answer, raised inside an endpoint.

    Attributes:
        status: HTTP status code.
        error: short machine-readable code (see the module table).
        reason: what is wrong and what to do.
        field: the request field at fault, or ``""``.
        tick: the loop tick that decided, for ``rejected``.
    """

    def __init__(
        self, status: int, error: str, reason: str, field: str = "", tick: int | None = None
    ) -> None:
        if ERRORS.get(error, (None,))[0] != status:
            raise ValueError(f"undocumented API error {status} {error!r}: add it to ERRORS")
        super().__init__(f"{error}: {field + ': ' if field else ''}{reason}")
        self.status = status
        self.error = error
        self.reason = reason
        self.field = field
        self.tick = tick

    def body(self) -> dict[str, Any]:
        """The JSON body."""
        body: dict[str, Any] = {"error": self.error, "field": self.field, "reason": self.reason}
        if self.tick is not None:
            body["tick"] = self.tick
        return body


def error_response(error: ApiError) -> JSONResponse:
    """``error`` as an HTTP response."""
    headers = {"WWW-Authenticate": "Bearer"} if error.status == 401 else None
    return JSONResponse(error.body(), status_code=error.status, headers=headers)


_TYPE_NAMES = {"bool": "a boolean", "int": "an integer", "float": "a number", "str": "a string"}
_TYPE_NAMES |= {f"constrained-{k}": v for k, v in _TYPE_NAMES.items()}


_BOUNDS = {
    "greater_than": ("gt", ">"),
    "greater_than_equal": ("ge", "≥"),
    "less_than": ("lt", "<"),
    "less_than_equal": ("le", "≤"),
}

_TOO_LONG = {"too_long": "items", "string_too_long": "characters"}


def _field(loc: Sequence[int | str]) -> str:
    """``("body", "positions", "elbow")`` → ``"positions.elbow"``; list indices as ``[i]``."""
    parts = list(loc[1:]) if loc and loc[0] in ("body", "query", "path") else list(loc)
    out = ""
    for part in parts:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


def _reason(err: dict[str, Any], allowed: Sequence[str]) -> str:
    kind = err.get("type", "")
    given = err.get("input")
    if kind == "extra_forbidden":
        return f"unknown field; the fields are: {', '.join(allowed) or '(none)'}"
    if kind == "missing":
        return "required field is missing"
    if kind == "finite_number":
        return f"must be a finite number (got {given!r})"
    ctx = err.get("ctx") or {}
    if kind in _BOUNDS and _BOUNDS[kind][0] in ctx:
        key, word = _BOUNDS[kind]
        return f"must be {word} {ctx[key]:g} (got {given!r})"
    if kind in _TOO_LONG and "max_length" in ctx:
        return f"must have at most {ctx['max_length']} {_TOO_LONG[kind]}"
    msg = str(err.get("msg", "invalid value"))
    return f"{msg[:1].lower()}{msg[1:]} (got {given!r})" if "input" in err else msg


def validation_error(exc: RequestValidationError, allowed: Sequence[str]) -> ApiError:
    """The first problem of a failed request validation, as an :class:`ApiError`."""
    errors = list(exc.errors())
    if not errors:
        return ApiError(422, "invalid_request", "the request is invalid")
    first = errors[0]
    if first.get("type") == "json_invalid":
        ctx = first.get("ctx") or {}
        detail = ctx.get("error", "not JSON")
        return ApiError(400, "bad_json", f"the body is not valid JSON ({detail})")
    loc = tuple(first.get("loc", ()))
    if loc == ("body",) and first.get("type") == "missing":
        return ApiError(422, "invalid_request", "send a JSON object as the request body", "")
    if loc and loc[0] == "body" and len(loc) == 1:
        return ApiError(422, "invalid_request", "the body must be a JSON object", "")
    union = [
        e for e in errors if tuple(e.get("loc", ()))[:-1] == loc[:-1] and loc[-1:] != ("body",)
    ]
    if len(union) > 1 and all(tuple(e["loc"])[-1] in _TYPE_NAMES for e in union):
        # One failure per member of a union (e.g. an event value): the member of the right type
        # that is out of bounds, or else what is accepted.
        bounded = [e for e in union if e.get("type") in _BOUNDS or e.get("type") in _TOO_LONG]
        if bounded:
            return ApiError(422, "invalid_request", _reason(bounded[0], allowed), _field(loc[:-1]))
        kinds = ", ".join(_TYPE_NAMES[tuple(e["loc"])[-1]] for e in union)
        reason = f"must be one of: {kinds}, or null (got {first.get('input')!r})"
        rest = len(errors) - len(union)
        if rest:
            reason += f" (and {rest} more problem{'s' if rest > 1 else ''})"
        return ApiError(422, "invalid_request", reason, _field(loc[:-1]))
    reason = _reason(first, allowed)
    if len(errors) > 1:
        reason += f" (and {len(errors) - 1} more problem{'s' if len(errors) > 2 else ''})"
    return ApiError(422, "invalid_request", reason, _field(loc))


def install_error_handlers(app: FastAPI, body_fields: Mapping[str, Sequence[str]]) -> None:
    """Make every error of ``app`` a JSON :class:`ApiError` body.

    Args:
        app: the application.
        body_fields: request path → the fields its body accepts (for "unknown field" errors).
    """

    async def on_api_error(request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, ApiError)
        return error_response(exc)

    async def on_validation(request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, RequestValidationError)
        return error_response(validation_error(exc, body_fields.get(request.url.path, ())))

    async def on_http(request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, HTTPException)
        if exc.status_code == 404:
            err = ApiError(
                404,
                "not_found",
                f"no endpoint {request.method} {request.url.path}; the API is listed at /docs",
            )
        elif exc.status_code == 405:
            err = ApiError(
                405,
                "method_not_allowed",
                f"{request.method} is not allowed on {request.url.path}; see /docs",
            )
        elif exc.status_code == 400:  # starlette: a body it could not parse
            err = ApiError(400, "bad_json", f"the request could not be read ({exc.detail})")
        else:  # nothing in this app raises another; answered honestly, not as an unknown code
            err = ApiError(503, "unavailable", f"the API failed on this request: {exc.detail}")
        return error_response(err)

    app.add_exception_handler(ApiError, on_api_error)
    app.add_exception_handler(RequestValidationError, on_validation)
    app.add_exception_handler(HTTPException, on_http)
