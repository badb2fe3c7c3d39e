"""Schema-driven fuzzing of the API (issue 12 point 5): schemathesis against ``/openapi.json``.

The daemon is real where it matters — the API's own app stack for the Unix socket (browser
guard, body limits, FastAPI app: ``listener_apps``), the loop's mailbox, the control loop with
Luxo's behaviour network, the drivers and the simulated servos — and deterministic: the loop
ticks only to decide a command (:mod:`tests.daemon.lockstep_daemon`), hypothesis is
derandomized, and each operation gets a bounded number of examples. Requests carry the ``Host``
the daemon's clients send on the Unix socket (``motiond``).

Properties, for every operation, with data valid by the schema (positive) and not (negative):

* no 5xx, ever;
* every answer conforms to the schema: a documented status, a body matching its schema
  (schemathesis' checks), and schema-invalid data refused;
* schema-valid data is taken (200) or refused in the rig's present state (409; 404 for a motion
  id never given) — except the one rule the schema cannot state, a pose orientation that is not
  a unit quaternion (422 naming ``orientation``);
* every 4xx changes nothing: the loop's state, e-stop, joint statuses, the references and goals
  of every joint no motion drives, the motions, the behaviour network's states and variables,
  and each simulated servo's Torque Enable and Goal Position registers are the same after it;
* every error body is ``{error, field, reason}`` (+ ``tick`` for 409) with a (status, error)
  pair from the table in docs/api.md.

The operations that end the daemon (``POST /v1/stop`` and its alias ``/v1/shutdown``) are left
out of the long runs and fuzzed on their own: schema-invalid bodies change nothing and the
daemon runs on; one valid request parks the rig, turns torque off at the servos and stops.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import re
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

import httpx
import jsonschema
import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis import Case, CheckFunction, GenerationMode, Response
from schemathesis.core.parameters import ParameterLocation
from schemathesis.specs.openapi.checks import negative_data_rejection, positive_data_acceptance

from motiond.daemon.api.openapi import ERROR_STATUSES, error_code
from motiond.daemon.api.server import ApiSettings
from motiond.daemon.control_loop import LoopPhase
from tests.daemon.lockstep_daemon import LockstepDaemon

API_MD = Path(__file__).resolve().parents[2] / "docs" / "api.md"
HOST = "http://motiond"  # the Host motionctl and the Python client send on the Unix socket
EXAMPLES = 25  # per operation and generation mode
EXITS = ("/v1/stop", "/v1/shutdown")

OPERATIONS = [
    ("GET", "/v1/info"),
    ("GET", "/v1/status"),
    ("GET", "/v1/joints"),
    ("POST", "/v1/event"),
    ("GET", "/v1/motions/{motion_id}"),
    ("POST", "/v1/goto"),
    ("POST", "/v1/pose"),
    ("POST", "/v1/play"),
    ("POST", "/v1/clip"),
    ("POST", "/v1/plan"),
    ("POST", "/v1/start"),
    ("POST", "/v1/torque"),
    ("POST", "/v1/hold"),
    ("POST", "/v1/estop"),
    ("POST", "/v1/reset"),
    ("GET", "/v1/faults"),
    ("GET", "/v1/log"),
    ("GET", "/v1/esm"),
    ("GET", "/v1/esm/diagram"),
    ("GET", "/v1/esm/live"),
    ("POST", "/v1/teach"),
    ("POST", "/v1/teach/stop"),
    ("GET", "/v1/urdf"),
    ("GET", "/v1/urdf/meshes/{index}/{name}"),
    ("GET", "/v1/safety"),
    ("GET", "/v1/esm/machines"),
    ("GET", "/v1/clips/{name}/trajectory"),
]
"""Every operation but the two that end the daemon (checked against the schema below)."""


def documented_errors() -> set[tuple[int, str]]:
    """(status, error) pairs of the Errors table in docs/api.md."""
    text = API_MD.read_text(encoding="utf-8")
    section = text.split("## Errors", 1)[1].split("\n## ", 1)[0]
    pairs = {(int(s), e) for s, e in re.findall(r"^\| (\d{3}) \| `(\w+)` \|", section, re.M)}
    assert len(pairs) >= 10, "the Errors table of docs/api.md was not found"
    return pairs


DOCUMENTED = documented_errors()


# --- the rig's state, as a 4xx must leave it ----------------------------------------------------


def rig_state(daemon: LockstepDaemon) -> dict[str, Any]:
    """What a refused request must not change (read while the loop stands between ticks)."""
    snap = daemon.loop.snapshot()
    joints = snap.joints
    moving = {name for m in snap.motions for name in m.joints}
    servo_of = {
        name: daemon.sim.rig.servos[j.servo].id
        for name, j in daemon.sim.rig.joints.items()
        if j.servo is not None
    }
    registers = daemon.servo_registers()
    esm = snap.esm
    return {
        "state": snap.state,
        "estop": snap.estop,
        "status": {n: j.status for n, j in joints.items()},
        "held": {n: (j.reference, j.goal) for n, j in joints.items() if n not in moving},
        "motions": [(m.id, m.motion, tuple(m.joints), m.duration) for m in snap.motions],
        "esm": (None, None) if esm is None else (esm.states, esm.variables),
        "torque_enable": {i: on for i, (on, _) in registers.items()},
        "goal_registers": {
            servo_of[n]: registers[servo_of[n]][1] for n in joints if n not in moving
        },
    }


def motions_due(daemon: LockstepDaemon, ticks: int) -> bool:
    """Some motion reaches its end within ``ticks`` ticks (its end may change the rig)."""
    loop = daemon.loop
    return any(
        m.duration is not None and m.elapsed + ticks * loop.state.dt >= m.duration
        for m in loop.snapshot().motions
    )


def assert_unchanged(before: dict[str, Any], after: dict[str, Any], due: bool) -> None:
    """``after`` equals ``before``; if a motion was due to end during the request's tick, only
    what its end cannot change is compared (its joints then hold, the network may take the
    transition the end triggers)."""
    keys = ("state", "estop", "status", "torque_enable") if due else tuple(before)
    for key in keys:
        assert after[key] == before[key], f"a refused request changed {key}"


# --- checks ---------------------------------------------------------------------------------------


def unit_quaternion_violated(case: Case[Any]) -> bool:
    """The one rule of the API that the schema cannot state: a unit ``orientation``."""
    body = case.body
    if case.path != "/v1/pose" or not isinstance(body, dict):
        return False
    q: Any = body.get("orientation")
    if not isinstance(q, list) or len(q) != 4:
        return False
    norm = math.sqrt(sum(float(v) ** 2 for v in q))
    return abs(norm - 1.0) > 1e-3


def obstacle_rule_violated(case: Case[Any]) -> bool:
    """The rules of a plan's obstacles the schema cannot state: a plane's normal is not zero,
    names are unique (both checked by the planner's own parser, field ``obstacles``)."""
    body = case.body
    if case.path != "/v1/plan" or not isinstance(body, dict):
        return False
    items: Any = body.get("obstacles")
    if not isinstance(items, list):
        return False
    names = [o.get("name") for o in items if isinstance(o, dict) and o.get("name") is not None]
    if len(names) != len(set(names)):
        return True
    for o in items:
        n = o.get("normal") if isinstance(o, dict) else None
        if isinstance(n, list) and len(n) == 3 and math.sqrt(sum(float(v) ** 2 for v in n)) < 1e-9:
            return True
    return False


def _read_query_value(values: list[str], schema: dict[str, Any]) -> object:
    """A query parameter's values as the app reads them (every value is a string on the wire):
    a list for an array, else the last value; an integer only if it is written as one."""
    options = [o for o in schema.get("anyOf", [schema]) if o.get("type") != "null"]
    kind = options[0].get("type") if len(options) == 1 else None
    if kind == "array":
        return values
    text = values[-1]
    if kind == "integer":
        return int(text) if re.fullmatch(r"[+-]?\d+", text) else text
    return text


def wire_query_valid(operation: dict[str, Any], url: str) -> bool:
    """The query string as sent is valid by the schema.

    Negative generation makes a query parameter invalid by its JSON type (``kind=false`` for an
    array of strings), but on the wire every value is a string: ``false`` is a fine ``kind``.
    Such a case is not schema-invalid as the app receives it, and the app is right to take it.
    """
    query = parse_qs(urlsplit(url).query, keep_blank_values=True)
    params = {p["name"]: p for p in operation.get("parameters", []) if p["in"] == "query"}
    if set(query) - set(params):
        return False
    if any(p.get("required") and name not in query for name, p in params.items()):
        return False
    for name, values in query.items():
        schema = params[name]["schema"]
        try:
            jsonschema.validate(_read_query_value(values, schema), schema)
        except jsonschema.ValidationError:
            return False
    return True


def negative_only_in_query(case: Case[Any]) -> bool:
    assert case.meta is not None
    negative = {
        where for where, c in case.meta.components.items() if c.mode is GenerationMode.NEGATIVE
    }
    return negative == {ParameterLocation.QUERY}


TEACH_RATE_LIMIT = 200.0
"""[Hz] the fuzzed rig's loop rate: a teach recording rate above it is refused at ``rate``."""
LUXO_JOINTS = frozenset({"base_yaw", "shoulder", "elbow", "head"})
"""The fuzzed rig's joints (teaching names them in a list or as tolerance keys)."""


def teach_rule_violated(case: Case[Any]) -> str | None:
    """The field a teaching request is refused at by the rules the schema cannot state (the
    schema is the same for every rig): a rate above the rig's loop rate, a joint the rig lacks."""
    body = case.body
    if case.path not in ("/v1/teach", "/v1/teach/stop") or not isinstance(body, dict):
        return None
    names: Any = body.get("joints") if case.path == "/v1/teach" else body.get("tolerance")
    if isinstance(names, (list, dict)) and any(n not in LUXO_JOINTS for n in names):
        return "joints"
    rate: Any = body.get("rate")
    if case.path == "/v1/teach" and isinstance(rate, (int, float)) and rate > TEACH_RATE_LIMIT:
        return "rate"
    return None


def check_positive(case: Case[Any], response: Response) -> None:
    """Valid data by the schema is taken or refused in the present state, never as invalid."""
    status = response.status_code
    if unit_quaternion_violated(case):
        assert status == 422, response.text
        assert response.json()["field"] == "orientation"
        return
    if obstacle_rule_violated(case):
        assert status == 422, response.text
        assert response.json()["field"] == "obstacles"
        return
    field = teach_rule_violated(case)
    if field is not None:
        assert status == 422, response.text
        assert response.json()["field"] == field
        return
    allowed = {200, 409}
    if case.path in (
        "/v1/motions/{motion_id}",
        "/v1/urdf/meshes/{index}/{name}",
        "/v1/clips/{name}/trajectory",
    ):
        allowed.add(404)  # an id never given, a mesh or clip the rig does not have
    assert status in allowed, f"{case.method} {case.path}: {status} {response.text}"


def check_error_body(case: Case[Any], response: Response) -> None:
    """A documented (status, error) pair in the documented shape."""
    status = response.status_code
    body = response.json()
    assert isinstance(body, dict), body
    assert (status, body.get("error")) in DOCUMENTED, f"undocumented error {status} {body}"
    assert {"error", "field", "reason"} <= set(body) <= {"error", "field", "reason", "tick"}
    assert isinstance(body["field"], str)
    assert isinstance(body["reason"], str)
    assert body["reason"]
    assert ("tick" in body) == (status == 409), body


class Fuzzer:
    """One daemon and its schema; :meth:`run` sends a case and checks every property."""

    def __init__(self) -> None:
        self.daemon = LockstepDaemon()
        self.service = self.daemon.service  # what the app stack serves (rebound by fresh())
        unix, _ = self.daemon.apps()
        self.schema = schemathesis.openapi.from_asgi("/openapi.json", unix)
        self.statuses: dict[int, int] = {}
        self.relaxed = 0  # 4xx compared without the parts a motion's due end may change
        self.waived = 0  # "negative" queries that are valid as sent (see wire_query_valid)

    def fresh(self) -> None:
        """Serve a new daemon, as at start-up, through the same app stack and schema."""
        self.daemon = LockstepDaemon()
        self.service.rebind(self.daemon)

    def operation(self, method: str, path: str) -> Any:
        return self.schema[path][method]

    def run(self, case: Case[Any]) -> Response:
        """Send ``case`` and check every property of the module docstring on its answer."""
        before = rig_state(self.daemon)
        due = motions_due(self.daemon, self.service.max_ticks)
        response = case.call(base_url=HOST)
        status = response.status_code
        self.statuses[status] = self.statuses.get(status, 0) + 1
        assert status < 500, f"{case.method} {case.path}: {status} {response.text}"
        excluded: list[CheckFunction] = [positive_data_acceptance]
        if negative_only_in_query(case) and wire_query_valid(
            self.schema.raw_schema["paths"][case.path][case.method.lower()],
            str(response.request.url),
        ):
            excluded.append(negative_data_rejection)
            self.waived += 1
        case.validate_response(response, excluded_checks=excluded)
        assert case.meta is not None
        if case.meta.generation.mode is GenerationMode.POSITIVE:
            check_positive(case, response)
        if 400 <= status < 500:
            check_error_body(case, response)
            assert_unchanged(before, rig_state(self.daemon), due)
            self.relaxed += due
        return response


def fuzz(strategy: Any, test: Callable[[Case[Any]], object], examples: int = EXAMPLES) -> None:
    """Run ``test`` on ``examples`` cases of ``strategy``, derandomized (the same every run)."""

    @settings(
        max_examples=examples,
        derandomize=True,
        database=None,
        deadline=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(case=strategy)
    def run(case: Case[Any]) -> None:
        test(case)

    # Unsatisfiable: nothing to vary (an operation without parameters has no invalid request).
    with contextlib.suppress(Unsatisfiable):
        run()


@pytest.fixture(scope="module")
def fuzzer() -> Iterator[Fuzzer]:
    f = Fuzzer()
    yield f
    assert f.daemon.running


def test_the_fuzzed_operations_are_every_operation_but_the_exits(fuzzer: Fuzzer) -> None:
    operations = [result.ok() for result in fuzzer.schema.get_all_operations()]  # type: ignore[union-attr]
    listed = {(op.method.upper(), op.path) for op in operations}
    assert listed == {*OPERATIONS, *(("POST", p) for p in EXITS)}


def test_the_schema_documents_each_status_with_its_one_error_code(fuzzer: Fuzzer) -> None:
    raw = fuzzer.schema.raw_schema
    for path, operations in raw["paths"].items():
        for method, operation in operations.items():
            for status in ERROR_STATUSES[method]:
                answer = operation["responses"][str(status)]
                body = answer["content"]["application/json"]["schema"]
                assert body["properties"]["error"]["const"] == error_code(status), (path, status)
                assert (status, error_code(status)) in DOCUMENTED


@pytest.mark.parametrize("mode", [GenerationMode.POSITIVE, GenerationMode.NEGATIVE], ids=str)
@pytest.mark.parametrize(("method", "path"), OPERATIONS, ids=[f"{m} {p}" for m, p in OPERATIONS])
def test_no_5xx_answers_conform_and_a_4xx_changes_nothing(
    fuzzer: Fuzzer, method: str, path: str, mode: GenerationMode
) -> None:
    operation = fuzzer.operation(method, path)
    fuzz(operation.as_strategy(generation_mode=mode), fuzzer.run)
    assert fuzzer.daemon.running


def test_stateful_sequences_through_the_links(fuzzer: Fuzzer) -> None:
    """Sequences of calls (schemathesis' state machine), following the schema's links — a
    command's ``motion_id`` to ``GET /v1/motions/{motion_id}``, a log's ``seq`` to
    ``GET /v1/log?since=`` — each from a freshly started daemon."""
    machine = fuzzer.schema.exclude(path_regex="^/v1/(stop|shutdown)$").as_state_machine()
    sequences = {"steps": 0}
    raised: list[BaseException] = []

    class Sequences(machine):  # type: ignore[misc, valid-type]
        def __init__(self) -> None:
            # Each sequence starts from the daemon as it starts up: which links a step may
            # follow depends on the answers before it (a 200 or a 409), so a sequence replayed
            # on a daemon left e-stopped or moving by the one before would draw differently
            # (hypothesis' FlakyStrategyDefinition) — and would not be the same test.
            fuzzer.fresh()
            super().__init__()

        def step(self, input: Any) -> Any:
            # hypothesis' step printer can mask a step's own exception (an assertion on its
            # names list): keep the first one to report it whole.
            try:
                return super().step(input)
            except BaseException as exc:
                raised.append(exc)
                raise

        def call(self, case: Case[Any], **kwargs: Any) -> Response:
            sequences["steps"] += 1
            return fuzzer.run(case)

        def validate_response(self, response: Response, case: Case[Any], *a: Any, **k: Any) -> None:
            """Checked in :meth:`call` (all of :meth:`Fuzzer.run`'s properties)."""

    try:
        Sequences.run(
            settings=settings(
                max_examples=15,
                stateful_step_count=8,
                derandomize=True,
                database=None,
                deadline=None,
                suppress_health_check=list(HealthCheck),
                report_multiple_bugs=False,
            )
        )
    except BaseException:
        if raised:
            raise raised[0] from None
        raise
    assert sequences["steps"] >= 30
    assert fuzzer.daemon.running


def test_both_sides_of_every_rule_were_exercised(fuzzer: Fuzzer) -> None:
    """The runs above took valid commands and refused invalid ones (a fuzzer that only ever
    got 422 would prove nothing)."""
    seen = fuzzer.statuses
    assert seen.get(200, 0) >= 100, seen
    assert seen.get(422, 0) >= 100, seen
    assert seen.get(409, 0) >= 10, seen  # e.g. an event the network does not take now
    assert seen.get(400, 0) >= 10, seen  # bodies that are not JSON
    assert fuzzer.service.ticks_run >= 50  # commands reached the loop and were decided


# --- the operations that end the daemon ------------------------------------------------------


@pytest.mark.parametrize("path", EXITS)
def test_an_exit_refuses_invalid_bodies_then_parks_and_stops(path: str) -> None:
    """``POST /v1/stop`` (and its alias): schema-invalid requests change nothing and the daemon
    runs on; then one valid request parks, turns torque off at every servo and stops."""
    fuzzer = Fuzzer()
    operation = fuzzer.operation("POST", path)
    fuzz(operation.as_strategy(generation_mode=GenerationMode.NEGATIVE), fuzzer.run, 15)
    assert fuzzer.daemon.running
    assert fuzzer.statuses.get(200, 0) == 0, fuzzer.statuses
    assert sum(fuzzer.statuses.values()) >= 10

    stopped: list[Response] = []

    def stop_once(case: Case[Any]) -> None:
        if not stopped:
            stopped.append(fuzzer.run(case))

    fuzz(operation.as_strategy(generation_mode=GenerationMode.POSITIVE), stop_once, 1)
    [answer] = stopped
    assert answer.status_code == 200, answer.text
    assert "parking" in answer.json()["reason"]
    daemon = fuzzer.daemon
    assert daemon.loop.state.phase.value == LoopPhase.PARKING.value
    rig = daemon.sim.rig
    park_ticks = round((rig.shutdown.timeout + 1.0) / daemon.loop.state.dt)
    for _ in range(park_ticks):
        if not daemon.running:
            break
        daemon.step()
    assert daemon.loop.state.phase is LoopPhase.STOPPED
    assert not any(on for on, _ in daemon.servo_registers().values())  # shutdown.then: torque_off


# --- the TCP stack with a token ------------------------------------------------------------------


def test_a_tcp_listener_with_a_token_checks_host_and_origin_too() -> None:
    """With a token, the TCP listener's stack was the token in front of the *Unix socket's*
    guard: a single-label Host (``m``: only the socket answers to those) passed, and the
    configured ``api.host`` did not. Now: token, then the TCP guard."""
    daemon = LockstepDaemon()
    token = "a-token-of-twenty-chars"
    settings_ = ApiSettings(socket=None, host="robot.lan", port=0, token=token)
    _, tcp = daemon.apps(settings_)
    auth = {"Authorization": f"Bearer {token}"}
    evil = {**auth, "Origin": "https://evil.example"}

    async def answers() -> list[tuple[int, str]]:
        out: list[tuple[int, str]] = []
        transport = httpx.ASGITransport(app=tcp)
        for base, headers, method, path in [
            ("http://m", auth, "GET", "/v1/info"),  # a name only the Unix socket answers to
            ("http://robot.lan:8765", auth, "GET", "/v1/info"),  # the configured api.host
            ("http://127.0.0.1:8765", {}, "GET", "/v1/info"),  # no token
            ("http://127.0.0.1:8765", evil, "POST", "/v1/estop"),
        ]:
            async with httpx.AsyncClient(transport=transport, base_url=base) as client:
                r = await client.request(method, path, headers=headers, json={})
                out.append((r.status_code, r.json().get("error", "")))
        return out

    assert asyncio.run(answers()) == [
        (421, "wrong_host"),
        (200, ""),
        (401, "unauthorized"),
        (403, "forbidden_origin"),
    ]
    assert daemon.loop.state.phase.value == LoopPhase.RUNNING.value  # the refused estop did nothing
