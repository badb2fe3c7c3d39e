"""The loop's stages declare what they read and write of the loop's state, and say the truth.

Oracle: the stages' own source code, parsed (``ast``): every field of
:class:`~motiond.daemon.loop_state.LoopState` a stage touches — through ``self.state.<field>``
or a local alias ``s = self.state`` — must be declared in its ``reads`` or ``writes``; every
declared field must be touched; and every field the code visibly mutates (assigned, item- or
slice-assigned, augmented, ``np.copyto``'s destination, an ``out=`` argument, a mutating method
such as ``append``/``clear``/``fill``) must be declared in ``writes``.  The loop is composed, not
inherited: no stage derives from another and :class:`ControlLoop` has no base class.
"""

from __future__ import annotations

import ast
import inspect
import textwrap

import pytest

from motiond.daemon import loop_state
from motiond.daemon.control_loop import ControlLoop
from motiond.daemon.loop_behaviour import BehaviourStage
from motiond.daemon.loop_cartesian import CartesianTargets
from motiond.daemon.loop_commands import CommandStage
from motiond.daemon.loop_events import LoopEvents
from motiond.daemon.loop_faults import FaultStage
from motiond.daemon.loop_model import FeedforwardStage
from motiond.daemon.loop_motions import MotionStage
from motiond.daemon.loop_publish import PublishStage
from motiond.daemon.loop_read import ReadStage
from motiond.daemon.loop_safety import SafetyStage
from motiond.daemon.loop_servos import ServoActions
from motiond.daemon.loop_shutdown import ShutdownStage
from motiond.daemon.loop_teach import TeachStage

STAGES: tuple[type, ...] = (
    LoopEvents,
    ReadStage,
    MotionStage,
    CartesianTargets,
    ServoActions,
    ShutdownStage,
    FaultStage,
    BehaviourStage,
    CommandStage,
    FeedforwardStage,
    SafetyStage,
    PublishStage,
    TeachStage,
)
MUTATORS = {"append", "clear", "fill", "remove", "extend", "pop", "insert", "sort", "update"}


def _state_fields() -> set[str]:
    """The fields :class:`LoopState` allocates (``self.<field> = …`` in its ``__init__``)."""
    tree = ast.parse(inspect.getsource(loop_state.LoopState))
    init = next(
        n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef) and n.name == "__init__"
    )
    return {
        t.attr
        for node in ast.walk(init)
        if isinstance(node, (ast.Assign, ast.AnnAssign))
        for t in (node.targets if isinstance(node, ast.Assign) else [node.target])
        if isinstance(t, ast.Attribute) and isinstance(t.value, ast.Name) and t.value.id == "self"
    }


def _is_state(node: ast.AST, aliases: set[str]) -> bool:
    if isinstance(node, ast.Name):
        return node.id in aliases
    return (
        isinstance(node, ast.Attribute)
        and node.attr == "state"
        and isinstance(node.value, ast.Name)
        and node.value.id == "self"
    )


def _field(node: ast.AST, aliases: set[str]) -> str | None:
    """``s.q`` or ``self.state.q`` → ``q``; ``s.q[i]`` → ``q``; else None."""
    while isinstance(node, ast.Subscript):
        node = node.value
    if isinstance(node, ast.Attribute) and _is_state(node.value, aliases):
        return node.attr
    return None


def _uses(cls: type) -> tuple[set[str], set[str]]:
    """The fields of the state that ``cls``'s code touches, and those it visibly mutates."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    touched: set[str] = set()
    mutated: set[str] = set()
    for fn in ast.walk(tree):
        if not isinstance(fn, ast.FunctionDef):
            continue
        aliases = {
            t.id
            for node in ast.walk(fn)
            if isinstance(node, ast.Assign) and _is_state(node.value, set())
            for t in node.targets
            if isinstance(t, ast.Name)
        }
        for node in ast.walk(fn):
            if isinstance(node, ast.Attribute) and _is_state(node.value, aliases):
                touched.add(node.attr)
                if isinstance(node.ctx, ast.Store):
                    mutated.add(node.attr)
            elif isinstance(node, ast.Subscript) and isinstance(node.ctx, ast.Store):
                name = _field(node, aliases)
                if name:
                    mutated.add(name)
            elif isinstance(node, ast.AugAssign):
                name = _field(node.target, aliases)
                if name:
                    mutated.add(name)
            elif isinstance(node, ast.Call):
                func = node.func
                if isinstance(func, ast.Attribute) and func.attr in MUTATORS:
                    name = _field(func.value, aliases)
                    if name:
                        mutated.add(name)
                if isinstance(func, ast.Attribute) and func.attr == "copyto" and node.args:
                    name = _field(node.args[0], aliases)
                    if name:
                        mutated.add(name)
                for kw in node.keywords:
                    if kw.arg == "out":
                        name = _field(kw.value, aliases)
                        if name:
                            mutated.add(name)
    return touched, mutated


@pytest.mark.parametrize("stage", STAGES, ids=lambda c: c.__name__)
def test_a_stage_declares_exactly_what_it_touches(stage: type) -> None:
    reads: frozenset[str] = stage.reads  # type: ignore[attr-defined]
    writes: frozenset[str] = stage.writes  # type: ignore[attr-defined]
    fields = _state_fields()
    assert reads <= fields, f"{stage.__name__} declares unknown fields {sorted(reads - fields)}"
    assert writes <= fields, f"{stage.__name__} declares unknown fields {sorted(writes - fields)}"
    assert not reads & writes, f"{stage.__name__}: {sorted(reads & writes)} in both"
    touched, mutated = _uses(stage)
    undeclared = touched - reads - writes
    assert not undeclared, f"{stage.__name__} touches undeclared fields {sorted(undeclared)}"
    unused = (reads | writes) - touched
    assert not unused, f"{stage.__name__} declares fields it never touches {sorted(unused)}"
    hidden = mutated - writes
    assert not hidden, f"{stage.__name__} writes {sorted(hidden)} but declares them read-only"


def test_the_checker_sees_an_undeclared_write() -> None:
    class Sneaky:
        reads = frozenset({"q"})
        writes: frozenset[str] = frozenset()

        def __init__(self) -> None:
            self.state = object()

        def step(self) -> None:
            s = self.state
            s.q[0] = 1.0  # type: ignore[attr-defined]
            self.state.ref.fill(0.0)  # type: ignore[attr-defined]

    touched, mutated = _uses(Sneaky)
    assert touched == {"q", "ref"}
    assert mutated == {"q", "ref"}


def test_the_loop_is_composed_not_inherited() -> None:
    assert ControlLoop.__bases__ == (object,)
    for stage in STAGES:
        assert stage.__bases__ == (object,), f"{stage.__name__} inherits {stage.__bases__}"
    # every field of the state is written by some stage (or at start-up by the loop itself)
    written = set().union(*(s.writes for s in STAGES))  # type: ignore[attr-defined]
    set_by_loop = {"time", "slow", "force_slow", "tick_count", "hold", "ref", "command"}
    constant = {
        "rig", "joints", "names", "index", "limits", "motion_limits", "tracking_limits", "dt",
        "feedforward_enabled", "feedforward_limit",
    }  # fmt: skip
    assert _state_fields() - written - set_by_loop - constant == set()
