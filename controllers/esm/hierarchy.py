"""Composite (hierarchical) states, flattened into one plain machine.

A machine's ``composite:`` gives some of its states a machine inside::

    lamp:
      states: [Off, On]
      composite:
        On:                          # On contains a machine: Dim, Bright (Dim first: initial)
          states: [Dim, Bright]
          transitions: ["Dim -> Bright on up", "Bright -> Dim on down"]
      transitions:
        - "Off -> On on power"       # enters On at its initial state: On.Dim
        - "On -> Off on cut"         # leaves On from any state inside it
        - "On.Bright -> Off on down" # a parent's transition may name an inner state

The flat machine has the *leaves* as its states (``Off``, ``On.Dim``, ``On.Bright``, written
with dots in guards and properties too: ``lamp == On.Bright``), so every check, the engine and
the diagrams work on it unchanged.  The rules of the flattening (Harel's statecharts, with one
choice each where they differ):

- entering a composite state enters its initial state, recursively (``Off -> On`` is
  ``Off -> On.Dim``); an inner state may be entered directly (``Off -> On.Bright``);
- a transition leaving a composite state leaves from every state inside it (one flat copy per
  leaf, the same trigger, guard and operations);
- a timer on such a transition (``On -> Off after 10s``) counts the time since the machine
  entered the composite state: the copies share one counter, which inner moves do not reset;
- an inner machine's transitions stay inside it (to leave, the parent's transition does it);
- the parent's transitions come before its children's in the declaration order, so at equal
  priority the outer transition wins a tie (choice: as in Harel's statecharts).

Inner machines share the machine's variables (``vars:`` of the machine); their states' names are
local (``On.Dim`` and ``Off.Dim`` are two states).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from ..config_source import ConfigDocument, KeyPath
from .expr import did_you_mean

__all__ = ["MAX_DEPTH", "Composite", "Hierarchy", "TransitionItem", "read_hierarchy"]

MAX_DEPTH = 8
"""The deepest nesting of composite states."""

_BODY_KEYS = ("states", "initial", "final", "transitions", "composite", "description")


@dataclass(frozen=True)
class Composite:
    """A composite state of a flattened machine.

    Attributes:
        name: its qualified name (``On``, ``On.Blink``).
        children: the qualified names of the states directly inside it.
        initial: the qualified name of its initial child.
    """

    name: str
    children: tuple[str, ...]
    initial: str


@dataclass(frozen=True)
class TransitionItem:
    """A transition as written, with the composite it is written in (``""``: the machine)."""

    path: KeyPath
    item: Any
    scope: str


@dataclass
class Hierarchy:
    """A machine's states, flattened.

    Attributes:
        leaves: the flat machine's states, in declaration order (a composite state replaced by
            the states inside it).
        composites: every composite state by qualified name.
        items: every transition, the machine's first, then each composite's (depth first).
    """

    leaves: list[str] = field(default_factory=list)
    composites: dict[str, Composite] = field(default_factory=dict)
    items: list[TransitionItem] = field(default_factory=list)
    final: set[str] = field(default_factory=set)
    paths: dict[str, KeyPath] = field(default_factory=dict)

    def known(self, name: str) -> bool:
        """Whether ``name`` is a leaf or a composite state."""
        return name in self.composites or name in self.paths

    def entry(self, name: str) -> str:
        """The leaf that entering ``name`` enters (its initial state, recursively)."""
        while name in self.composites:
            name = self.composites[name].initial
        return name

    def leaves_of(self, name: str) -> tuple[str, ...]:
        """The leaves inside ``name`` (``(name,)`` for a leaf), in declaration order."""
        if name not in self.composites:
            return (name,)
        prefix = name + "."
        return tuple(s for s in self.leaves if s.startswith(prefix))

    def qualify(self, scope: str, name: str) -> str:
        """``name`` as written in the composite ``scope`` → its qualified name."""
        return f"{scope}.{name}" if scope else name

    def describe(self) -> str:
        """``Off, On.Dim, On.Bright (composite: On)`` for error messages."""
        text = ", ".join(self.leaves)
        if self.composites:
            text += " (composite: " + ", ".join(self.composites) + ")"
        return text


def _names(doc: ConfigDocument, path: KeyPath, raw: Any, what: str, check: Any) -> list[str]:
    if not isinstance(raw, list) or not raw:
        raise doc.error(path, f"{what}: states must be a non-empty list of names")
    out: list[str] = []
    for i, s in enumerate(raw):
        name = check(doc, (*path, i), s, "a state")
        if name in out:
            raise doc.error((*path, i), f"{what}: state {name!r} is listed twice")
        out.append(name)
    return out


def read_hierarchy(
    doc: ConfigDocument,
    machine: str,
    data: dict[str, Any],
    body_path: KeyPath,
    check_name: Any,
    max_states: int,
) -> Hierarchy:
    """Flatten a machine's ``states:`` and ``composite:`` (see the module's docstring).

    Args:
        doc: the behaviour (for file:line in errors).
        machine: the machine's name; ``data`` its body; ``body_path`` where it is written.
        check_name: ``(doc, path, value, what) -> str``, the loader's name check.
        max_states: the most leaves.

    Raises:
        ConfigError: a composite that is not a state of its machine, a bad key, a nesting
            deeper than :data:`MAX_DEPTH`, more than ``max_states`` leaves.
    """
    h = Hierarchy()

    def walk(body: dict[str, Any], path: KeyPath, scope: str, depth: int) -> list[str]:
        what = f"{machine}" + (f" (inside {scope})" if scope else "")
        states = _names(doc, (*path, "states"), body.get("states"), what, check_name)
        inner = body.get("composite", {}) or {}
        if not isinstance(inner, dict):
            raise doc.error(
                (*path, "composite"), f"{what}: composite: maps a state to the machine inside it"
            )
        for key in inner:
            if key not in states:
                raise doc.error(
                    (*path, "composite", key),
                    f"{what}: composite state {key!r} is not one of its states "
                    f"({', '.join(map(str, states))}){did_you_mean(str(key), states)}",
                )
        qualified = [h.qualify(scope, s) for s in states]
        h.items += [
            TransitionItem((*path, "transitions", i), item, scope)
            for i, item in enumerate(_transitions(doc, path, body, what))
        ]
        for s, q in zip(states, qualified, strict=True):
            if s not in inner:
                h.leaves.append(q)
                h.paths[q] = (*path, "states")
                if len(h.leaves) > max_states:
                    raise doc.error(
                        (*path, "states"),
                        f"{machine}: more than {max_states} states once its composite states "
                        "are flattened",
                    )
                continue
            cpath: KeyPath = (*path, "composite", s)
            if depth >= MAX_DEPTH:
                raise doc.error(cpath, f"{what}: composite states nest at most {MAX_DEPTH} deep")
            child = inner[s]
            if not isinstance(child, dict):
                raise doc.error(cpath, f"{what}: the machine inside {s!r} is a mapping")
            for key in child:
                if key not in _BODY_KEYS:
                    hint = did_you_mean(str(key), _BODY_KEYS)
                    raise doc.error(
                        (*cpath, key),
                        f"unknown key {key!r} in composite state {q!r}{hint} (allowed: "
                        f"{', '.join(_BODY_KEYS)}; its variables are the machine's vars:)",
                    )
            if "states" not in child:
                raise doc.error(cpath, f"composite state {q!r} has no states: list them")
            children = walk(child, cpath, q, depth + 1)
            initial = child.get("initial", children[0].rsplit(".", 1)[-1])
            if not isinstance(initial, str) or h.qualify(q, initial) not in children:
                raise doc.error(
                    (*cpath, "initial"),
                    f"composite state {q!r}: initial state {initial!r} is not one of its states"
                    f"{did_you_mean(str(initial), [c.rsplit('.', 1)[-1] for c in children])}",
                )
            h.composites[q] = Composite(q, tuple(children), h.qualify(q, initial))
            for f in _finals(doc, cpath, child):
                if h.qualify(q, f) not in children:
                    raise doc.error(
                        (*cpath, "final"),
                        f"composite state {q!r}: final state {f!r} is not one of its states",
                    )
                h.final.update(h.leaves_of(h.qualify(q, f)))
        return qualified

    walk(data, body_path, "", 0)
    return h


def _transitions(doc: ConfigDocument, path: KeyPath, body: dict[str, Any], what: str) -> list[Any]:
    raw = body.get("transitions", []) or []
    if not isinstance(raw, list):
        raise doc.error((*path, "transitions"), f"{what}: transitions must be a list")
    return raw


def _finals(doc: ConfigDocument, path: KeyPath, body: dict[str, Any]) -> list[str]:
    raw = body.get("final", []) or []
    if isinstance(raw, str):
        raw = [raw]
    if not isinstance(raw, list) or not all(isinstance(f, str) for f in raw):
        raise doc.error((*path, "final"), "final: a list of states")
    return list(raw)
