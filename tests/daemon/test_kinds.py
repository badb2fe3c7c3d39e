"""The words of the client seam are defined once (``daemon/kinds.py``) and every side uses them.

Oracles: the loop's own enumerations (``JointStatus``, ``LoopPhase``, ``TrackingStatus``),
the OpenAPI schema the app serves, ``motionctl``'s parser, the controllers' goto builders, and
the daemon's source text (no second spelling of a closed set as a ``Literal``).
"""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Any, get_args

import numpy as np
import pytest

from motiond.controllers.motion import goto as goto_module
from motiond.controllers.motion.base import JointLimits
from motiond.controllers.motion.tracking import TrackingStatus
from motiond.daemon import kinds, motionctl
from motiond.daemon.api import create_app
from motiond.daemon.loop_motions import GOTO_BUILDERS
from motiond.daemon.loop_state import JointStatus, LoopPhase
from motiond.daemon.peer_monitor import PeerState
from tests.daemon.test_api_support import FakeRig

DAEMON = Path(__file__).resolve().parents[2] / "daemon"


def test_joint_statuses_are_the_loops_names() -> None:
    assert tuple(s.name.lower() for s in JointStatus) == kinds.JOINT_STATUSES


def test_peer_states_are_the_monitors() -> None:
    assert tuple(s.value for s in PeerState) == kinds.PEER_STATES
    assert _enum_at(create_app(FakeRig()).openapi(), "PeerStatus", "properties", "state") == list(
        kinds.PEER_STATES
    )


def test_loop_phases_are_starting_then_the_loops_states() -> None:
    assert ("starting", *(s.value for s in LoopPhase)) == kinds.LOOP_PHASES


def test_tracking_statuses_are_the_trackers() -> None:
    assert tuple(s.value for s in TrackingStatus) == kinds.TRACKING_STATUSES


def test_motion_start_statuses_are_motion_statuses() -> None:
    assert set(get_args(kinds.MotionStartStatus)) <= set(kinds.MOTION_STATUSES)
    assert set(kinds.MOTION_STATUSES) >= kinds.MOTION_ENDS


def test_every_goto_profile_has_a_builder_that_reaches_the_goal() -> None:
    """Each profile is built in the tick or planned (never both, never neither)."""
    assert not set(GOTO_BUILDERS) & kinds.PLANNED_GOTO_PROFILES
    assert set(GOTO_BUILDERS) | kinds.PLANNED_GOTO_PROFILES == set(kinds.GOTO_PROFILES)
    limits = JointLimits(
        names=("a", "b"),
        lower=np.array([-2.0, -2.0]),
        upper=np.array([2.0, 2.0]),
        velocity=np.array([1.0, 1.0]),
        acceleration=np.array([4.0, 4.0]),
    )
    for profile, build in GOTO_BUILDERS.items():
        assert build is getattr(goto_module, f"{profile}_goto")
        motion = build(np.zeros(2), np.array([0.5, -0.25]), limits, 2.0)
        q, qd, _ = motion.sample(motion.duration)
        np.testing.assert_allclose(q, [0.5, -0.25], atol=1e-12, err_msg=profile)
        np.testing.assert_allclose(qd, 0.0, atol=1e-12, err_msg=profile)


def _enum_at(schema: dict[str, Any], *path: str) -> list[str]:
    node: dict[str, Any] = schema["components"]["schemas"]
    for key in path:
        node = node[key]
        while "$ref" in node:
            node = schema["components"]["schemas"][node["$ref"].rsplit("/", 1)[-1]]
        if "anyOf" in node:
            [node] = [o for o in node["anyOf"] if o.get("type") != "null"]
    values: list[str] = node["enum"]
    return values


def test_the_schema_states_the_same_words() -> None:
    schema = create_app(FakeRig()).openapi()
    assert _enum_at(schema, "GotoRequest", "properties", "profile") == list(kinds.GOTO_PROFILES)
    assert _enum_at(schema, "JointState", "properties", "status") == list(kinds.JOINT_STATUSES)
    assert _enum_at(schema, "Status", "properties", "state") == list(kinds.LOOP_PHASES)
    assert _enum_at(schema, "ActiveFault", "properties", "fault") == list(kinds.ACTIVE_FAULT_KINDS)
    assert _enum_at(schema, "MotionRecord", "properties", "status") == list(kinds.MOTION_STATUSES)
    assert _enum_at(schema, "JointModel", "properties", "kind") == list(kinds.JOINT_KINDS)


def test_motionctl_offers_the_same_profiles() -> None:
    parser = motionctl.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    goto = sub.choices["goto"]  # type: ignore[index]
    [profile] = [a for a in goto._actions if a.dest == "profile"]
    assert tuple(profile.choices or ()) == kinds.GOTO_PROFILES
    assert profile.default == kinds.DEFAULT_GOTO_PROFILE


CLOSED_SETS: dict[str, set[str]] = {
    "goto profile": set(kinds.GOTO_PROFILES),
    "joint kind": set(kinds.JOINT_KINDS),
    "joint status": set(kinds.JOINT_STATUSES),
    "motion status": set(kinds.MOTION_STATUSES),
    "active fault": set(kinds.ACTIVE_FAULT_KINDS),
}


def _literals(tree: ast.AST) -> list[tuple[int, set[str]]]:
    """Each ``Literal[...]`` of string constants in ``tree``: (line, its strings)."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Subscript) and getattr(node.value, "id", None) == "Literal":
            items = node.slice.elts if isinstance(node.slice, ast.Tuple) else [node.slice]
            words = {i.value for i in items if isinstance(i, ast.Constant)}
            if all(isinstance(w, str) for w in words):
                found.append((node.lineno, {str(w) for w in words}))
    return found


@pytest.mark.parametrize(
    "path",
    sorted(p for p in DAEMON.rglob("*.py") if p.name != "kinds.py"),
    ids=lambda p: str(p.relative_to(DAEMON)),
)
def test_no_closed_set_is_spelled_again(path: Path) -> None:
    """A ``Literal`` of the daemon's that shares a word with a closed set of kinds.py is a
    second spelling of it (the cost of a change: a new word would have to be added twice).
    ``rig_config.py`` keeps the config's own ``kind: revolute | prismatic``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for line, words in _literals(tree):
        for name, closed in CLOSED_SETS.items():
            if path.name == "rig_config.py" and name == "joint kind":
                continue
            shared = words & closed
            assert not shared, (
                f"{path.relative_to(DAEMON)}:{line}: Literal{sorted(words)} spells the {name}s "
                f"again ({sorted(shared)}): import it from motiond.daemon.kinds"
            )


def test_the_literal_finder_sees_a_second_spelling() -> None:
    tree = ast.parse('profile: Literal["minimum_jerk", "quintic"] = "quintic"\nx: Literal[1]')
    assert _literals(tree) == [(1, {"minimum_jerk", "quintic"})]  # not Literal[1]
