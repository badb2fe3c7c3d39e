"""The OpenAPI schema as the API really answers: this rig's names and limits, every error status.

FastAPI derives the schema from the request models, which know the bounds every rig shares
(names of 1–200 characters, |position| ≤ 1000) but not this rig's joints, limits, frames, clips
and events, which :func:`~motiond.daemon.service.validate` checks next; and it lists only the
statuses an endpoint declares, not those the middlewares in front of the app answer with
(``guard.py``, ``auth.py``). :func:`describe_rig` completes the schema, so that a request valid
by the schema is one the API takes (or refuses in its present state: 409), and every answer it
can give is documented:

* ``label``, ``clip``, ``frame`` and ``joints`` items are enums of this rig's names;
  ``positions`` has one property per joint bounded by its soft limits, at least one;
* every body is required (send ``{}`` for a command without parameters: a request without a
  body carries no ``Content-Type: application/json`` and is refused with 415);
* every operation lists its error statuses — 401 (a TCP listener with a token), 408 and 413
  (bodies), 421 (``Host``), and for commands 400, 403 and 415 — each with the one ``error``
  code :data:`~motiond.daemon.api.errors.ERRORS` gives that status, in the exact body shape
  ``{error, field, reason}`` (plus ``tick`` for 409); FastAPI's own ``HTTPValidationError`` is
  replaced, since the API never answers with it.

One rule the schema cannot state: a pose's ``orientation`` must be a unit quaternion (norm
within 1e-3 of 1; 422 otherwise).
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

from fastapi import FastAPI

from motiond.daemon.api.errors import ERRORS
from motiond.daemon.service import RigInfo

__all__ = ["ERROR_STATUSES", "describe_rig", "error_code"]

_ANY = (401, 408, 413, 421)
"""Statuses every operation may answer, from the middlewares in front of the app."""

_COMMANDS = (400, 403, 415, 422, 409, 503, 504)
"""Statuses a POST may answer besides :data:`_ANY`."""

ERROR_STATUSES: dict[str, tuple[int, ...]] = {"get": _ANY, "post": _ANY + _COMMANDS}
"""The error statuses each method's operations document (GETs with parameters add 422)."""

_WHEN = {
    400: "the body is not JSON",
    401: "TCP listener with a token: the bearer token is missing or wrong",
    403: "a page of another origin tried to act (Origin not allowed)",
    404: "no such motion (ids come from a command's answer; the most recent 1024 are kept)",
    408: "the body did not arrive in time",
    409: "the control loop refused the command in its present state (reason given)",
    413: "the body is larger than 64 KiB",
    415: "not sent as Content-Type: application/json (send {} for no parameters)",
    421: "the Host header is not a name the daemon listens on (DNS rebinding)",
    422: "invalid or unsafe request (field and reason given); nothing changed",
    503: "the control loop is not taking commands",
    504: "the loop did not decide in time; the command may still take effect",
}


def error_code(status: int) -> str:
    """The one ``error`` code :data:`ERRORS` gives ``status``.

    Raises:
        KeyError: no code, or several, have that status.
    """
    codes = [code for code, (s, _) in ERRORS.items() if s == status]
    if len(codes) != 1:
        raise KeyError(f"ERRORS has {len(codes)} codes for status {status}: {codes}")
    return codes[0]


def _error_answer(status: int) -> dict[str, Any]:
    properties: dict[str, Any] = {
        "error": {"const": error_code(status), "type": "string"},
        "field": {"type": "string", "description": "the request field at fault, or empty"},
        "reason": {"type": "string", "minLength": 1, "description": "what is wrong, what to do"},
    }
    required = ["error", "field", "reason"]
    if status == 409:
        properties["tick"] = {"type": "integer", "description": "the loop tick that decided"}
        required.append("tick")
    return {
        "description": _WHEN.get(status, ERRORS[error_code(status)][1]),
        "content": {
            "application/json": {
                "schema": {
                    "type": "object",
                    "properties": properties,
                    "required": required,
                    "additionalProperties": False,
                }
            }
        },
    }


def _names(node: dict[str, Any], names: tuple[str, ...], what: str) -> None:
    """Restrict the string schema ``node`` to ``names`` (a rig without any: said so)."""
    if names:
        node["enum"] = list(names)
    else:
        node["description"] = f"{node.get('description', '')} (this rig has no {what})".strip()


def _rig_names(schemas: dict[str, Any], info: RigInfo) -> None:
    _names(schemas["EventRequest"]["properties"]["label"], info.events, "client events")
    _names(schemas["PlayRequest"]["properties"]["clip"], info.clips, "clips")
    _names(schemas["PoseRequest"]["properties"]["frame"], info.frames, "frames")
    _names(schemas["PlanRequest"]["properties"]["frame"], info.frames, "frames")
    joint_names = tuple(j.name for j in info.joints)
    _names(schemas["TorqueRequest"]["properties"]["joints"]["items"], joint_names, "joints")
    positions = schemas["GotoRequest"]["properties"]["positions"]
    unit = {"revolute": "rad", "prismatic": "m"}
    positions["properties"] = {
        j.name: {
            "type": "number",
            "minimum": j.lower,
            "maximum": j.upper,
            "description": f"[{unit[j.kind]}], within the joint's soft limits",
        }
        for j in info.joints
    }
    positions["additionalProperties"] = False
    positions["minProperties"] = 1
    positions["propertyNames"] = {"enum": list(joint_names)}


def _operations(schema: dict[str, Any]) -> None:
    for operation_by_method in schema["paths"].values():
        for method, operation in operation_by_method.items():
            responses: dict[str, Any] = operation.setdefault("responses", {})
            statuses = list(ERROR_STATUSES.get(method, _ANY))
            if operation.get("parameters"):
                statuses.append(422)
            statuses += [int(s) for s in responses if s.isdigit() and int(s) >= 400]
            for status in sorted(set(statuses)):
                responses[str(status)] = _error_answer(status)
            if "requestBody" in operation:
                operation["requestBody"]["required"] = True
    components = schema.get("components", {}).get("schemas", {})
    for unused in ("HTTPValidationError", "ValidationError"):
        components.pop(unused, None)


_MOTION = ("/v1/motions/{motion_id}", "get")
_LOG = ("/v1/log", "get")
_LINKS: dict[tuple[str, str], dict[str, tuple[tuple[str, str], str, str]]] = {
    **{
        (path, "post"): {
            "motion": (_MOTION, "motion_id", "$response.body#/motion_id"),
        }
        for path in ("/v1/event", "/v1/goto", "/v1/pose", "/v1/play")
    },
    _LOG: {"newer": (_LOG, "since", "$response.body#/seq")},
    ("/v1/faults", "get"): {"log": (_LOG, "since", "$response.body#/seq")},
}
"""OpenAPI links: (operation) → {name: (target operation, its parameter, the value's source)}."""


def _links(schema: dict[str, Any]) -> None:
    """Links from an answer to the operation that follows its id: a command's ``motion_id`` to
    ``GET /v1/motions/{motion_id}``, a log's or fault list's ``seq`` to ``GET /v1/log?since=``."""
    paths = schema["paths"]
    for (path, method), links in _LINKS.items():
        answer = paths.get(path, {}).get(method, {}).get("responses", {}).get("200")
        if answer is None:
            continue
        for name, ((to_path, to_method), parameter, source) in links.items():
            target = paths.get(to_path, {}).get(to_method)
            if target is None:
                continue
            answer.setdefault("links", {})[name] = {
                "operationId": target["operationId"],
                "parameters": {parameter: source},
            }


def describe_rig(app: FastAPI, info: RigInfo) -> None:
    """Make ``app.openapi()`` (and ``/openapi.json``) describe ``info``'s rig and every answer.

    Call once the routes are added; the schema is built on first use, then kept.
    """
    build: Callable[[], dict[str, Any]] = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = copy.deepcopy(build())
            _rig_names(schema["components"]["schemas"], info)
            _operations(schema)
            _links(schema)
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
