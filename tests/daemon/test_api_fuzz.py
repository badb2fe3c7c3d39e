"""Property: whatever body a client sends to ``/v1/goto``, the API answers 200 exactly when an
independent model of the rules says the request is valid, and otherwise a JSON error that
changed nothing (never a 500)."""

from __future__ import annotations

import json
import math
from typing import Any

import httpx
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.daemon.test_api_support import INFO, FakeRig, serving

LIMITS = {j.name: (j.lower, j.upper) for j in INFO.joints}
FIELDS = {"positions", "duration", "profile"}


def _number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def valid_goto(body: object) -> bool:
    """The API's rules for a goto body, written from docs/api.md, independently of the code."""
    if not isinstance(body, dict) or set(body) - FIELDS or "positions" not in body:
        return False
    positions = body["positions"]
    if not isinstance(positions, dict) or not positions:
        return False
    for name, value in positions.items():
        if name not in LIMITS or not _number(value):
            return False
        lower, upper = LIMITS[name]
        try:
            x = float(value)
        except OverflowError:
            return False
        if not (math.isfinite(x) and lower <= x <= upper):
            return False
    duration = body.get("duration")
    if duration is not None:
        if not _number(duration):
            return False
        try:
            d = float(duration)
        except OverflowError:
            return False
        if not (math.isfinite(d) and d > 0):
            return False
    return "profile" not in body or body["profile"] in ("minimum_jerk", "quintic")


scalars = (
    st.none()
    | st.booleans()
    | st.integers(min_value=-(10**20), max_value=10**20)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=6)
)
anything = st.recursive(
    scalars,
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner, max_size=3)
    ),
    max_leaves=8,
)
joint_names = st.sampled_from([*LIMITS, "wrist", "", "Shoulder"])
# Mostly valid: known joints, values inside every joint's limits, sane durations.
valid_like = st.fixed_dictionaries(
    {"positions": st.dictionaries(st.sampled_from(list(LIMITS)), st.floats(0, 0.1), min_size=1)},
    optional={
        "duration": st.none() | st.floats(1e-3, 5) | st.integers(1, 3),
        "profile": st.sampled_from(["minimum_jerk", "quintic"]),
    },
)
near_valid = st.fixed_dictionaries(
    {"positions": st.dictionaries(joint_names, scalars | st.floats(-2.5, 2.5), max_size=3)},
    optional={
        "duration": scalars | st.floats(-1, 5),
        "profile": st.sampled_from(["minimum_jerk", "quintic", "linear", None]),
        "speed": scalars,
    },
)


def test_any_goto_body_is_answered_as_the_rules_say() -> None:
    rig = FakeRig()
    seen: dict[int, int] = {}
    with (
        serving(rig) as srv,
        httpx.Client(
            transport=httpx.HTTPTransport(uds=str(srv.socket_path)), base_url="http://m"
        ) as http,
    ):

        @settings(max_examples=300)
        @given(body=valid_like | near_valid | anything)
        def check(body: Any) -> None:
            before = (len(rig.commands), dict(rig.positions))
            r = http.post(
                "/v1/goto",
                content=json.dumps(body, allow_nan=True),
                headers={"content-type": "application/json"},
            )
            answer = r.json()
            seen[r.status_code] = seen.get(r.status_code, 0) + 1
            if valid_goto(body):
                assert r.status_code == 200, answer
                assert len(rig.commands) == before[0] + 1
                for name, value in body["positions"].items():
                    assert rig.positions[name] == float(value)
            else:
                assert r.status_code == 422, answer
                assert answer["error"] == "invalid_request"
                assert isinstance(answer["field"], str)
                assert answer["reason"]
                assert (len(rig.commands), rig.positions) == before

        check()

    assert seen.get(200, 0) >= 20  # both sides of the rule were exercised
    assert seen.get(422, 0) >= 20
