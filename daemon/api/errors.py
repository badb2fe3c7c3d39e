"""Errors as the API answers them: ``{"error", "field", "reason"}`` with a fitting status code.

=====  ===================  =======================================================================
code   ``error``            meaning
=====  ===================  =======================================================================
400    ``bad_json``         the body is not JSON
401    ``unauthorized``     bearer token missing or wrong (TCP listeners with a token)
404    ``not_found``        no such endpoint
405    ``method_not_allowed`` wrong HTTP method for the endpoint
409    ``rejected``         the control loop refused the command in its present state
413    ``too_large``        the body is larger than 64 KiB
422    ``invalid_request``  wrong field, type, unknown field, NaN, out of limits, unknown name
503    ``unavailable``      the control loop is not taking commands (stopped, failing)
504    ``timeout``          the loop did not decide in time; the command may still take effect
=====  ===================  =======================================================================

Every error except ``timeout`` changed nothing.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException

__all__ = ["ApiError", "error_response", "install_error_handlers"]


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
        # One failure per member of a union (e.g. an event value): say what is accepted.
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
        else:
            err = ApiError(exc.status_code, "http_error", str(exc.detail))
        return error_response(err)

    app.add_exception_handler(ApiError, on_api_error)
    app.add_exception_handler(RequestValidationError, on_validation)
    app.add_exception_handler(HTTPException, on_http)
