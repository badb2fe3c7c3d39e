"""One rig's behaviour with its names made network-wide: ``arm`` → ``arm__arm``.

Composing several rigs into one network (:mod:`.rig_network`) needs every name that the loader
treats as global — machines, channels, event labels, client events, sensors, parameters,
motions and tracked frames — to be unique across rigs, so each is prefixed with the rig
(``luxo__stop`` is not ``arm__stop``).  The rest — states, variables, enumeration symbols
(``reaching!stop`` still sends the symbol ``stop``) — keeps its name.  Renaming is by *role*:
every transition, guard and property is parsed (:mod:`.syntax`), its names rewritten where
they mean one of the renamed things, and written back (:mod:`.unparse`).  A peer fact
``lost(arm)`` of the rig ``luxo`` becomes an event label of its own per occurrence
(``luxo__lost__arm__1``) that the network's peer machine raises.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from .model import Network
from .syntax import (
    PEER_FACTS,
    Assign,
    Binary,
    Call,
    Expr,
    FactTrigger,
    InSet,
    LabelTrigger,
    Lit,
    Name,
    Op,
    Receive,
    Send,
    TransitionSyntax,
    Unary,
    parse_expression,
    parse_ops,
    parse_transition_line,
    parse_trigger,
)
from .unparse import unparse_expression, unparse_transition

__all__ = ["PeerLabels", "RigNames", "rename_behaviour"]

_DROPPED = ("rate", "description", "check", "whenever", "ends_within", "assume")
"""Top-level keys a composed network does not take from a rig: its rate (one for all), its
timed properties and assumptions (checked per rig, against the rig's own clock) and its
budget (the network file has its own)."""

_DURATION = re.compile(r"^\s*[0-9.]+(?:[eE][-+]?[0-9]+)?\s*[A-Za-zµ]*\s*$")
_COMMAND_NAMESPACES = frozenset({"motion", "ik", "pose", "plan", "torque", "client"})


@dataclass
class PeerLabels:
    """The labels standing for one rig's peer facts: ``(kind, peer)`` → labels (one per
    transition that waits for it)."""

    labels: dict[tuple[str, str], list[str]] = field(default_factory=dict)


@dataclass(frozen=True)
class RigNames:
    """How one rig's names are made network-wide.

    Attributes:
        rig: the rig's name; ``prefix`` the same with ``-`` as ``_``.
        machines, channels, labels, sensors, params, motions: the rig's names of each role
            (``motions``: what it plays, goes to or tracks; ``frames``: what it tracks).
    """

    rig: str
    prefix: str
    machines: frozenset[str]
    channels: frozenset[str]
    labels: frozenset[str]
    sensors: frozenset[str]
    params: frozenset[str]
    motions: frozenset[str]
    frames: frozenset[str] = frozenset()

    @classmethod
    def of(cls, rig: str, network: Network) -> RigNames:
        """The names of ``network`` (the rig's behaviour loaded alone), by role."""
        channels: set[str] = set(network.outputs)
        labels: set[str] = set(network.client_events)
        for t in network.transitions:
            channels.update(c for c, *_ in t.sends)
            channels.update(c for c, *_ in t.receives)
            channels.update(c for c, *_ in t.outputs_sent)
            if t.event is not None and "(" not in t.event and t.event != "fault":
                labels.add(t.event)
        return cls(
            rig,
            rig.replace("-", "_"),
            frozenset(m.name for m in network.machines),
            frozenset(channels),
            frozenset(labels),
            frozenset(s.name for s in network.sensors),
            frozenset(network.params),
            frozenset(network.motions | network.frames_tracked),
            frozenset(network.frames_tracked),
        )

    def of_name(self, name: str) -> str:
        """``name`` made network-wide: ``arm__name``."""
        return f"{self.prefix}__{name}"


class _Renamer:
    def __init__(self, names: RigNames, peers: PeerLabels) -> None:
        self.n = names
        self.peers = peers
        self.count = 0

    def w(self, name: str) -> str:
        return self.n.of_name(name)

    # ------------------------------------------------------------------ expressions
    def expr(self, e: Expr, machine_vars: frozenset[str] = frozenset()) -> Expr:
        n = self.n
        if isinstance(e, Name):
            head = e.parts[0]
            if head in machine_vars:
                return e
            if (head in n.machines and len(e.parts) <= 2) or (
                len(e.parts) == 1 and (head in n.sensors or head in n.params)
            ):
                return replace(e, parts=(self.w(head), *e.parts[1:]))
            return e
        if isinstance(e, Unary):
            return replace(e, operand=self.expr(e.operand, machine_vars))
        if isinstance(e, Binary):
            return replace(
                e, left=self.expr(e.left, machine_vars), right=self.expr(e.right, machine_vars)
            )
        if isinstance(e, InSet):
            return replace(
                e,
                operand=self.expr(e.operand, machine_vars),
                items=tuple(self.expr(i, machine_vars) for i in e.items),
            )
        assert isinstance(e, Lit)
        return e

    def guard(self, e: Expr, machine_vars: frozenset[str]) -> Expr:
        """In a machine: its own variables win; a machine's name is not readable there."""
        if (
            isinstance(e, Name)
            and e.parts[0] in self.n.machines
            and e.parts[0] not in (self.n.sensors | self.n.params)
        ):
            return e
        if isinstance(e, Name):
            return self.expr(e, machine_vars)
        if isinstance(e, Unary):
            return replace(e, operand=self.guard(e.operand, machine_vars))
        if isinstance(e, Binary):
            return replace(
                e,
                left=self.guard(e.left, machine_vars),
                right=self.guard(e.right, machine_vars),
            )
        if isinstance(e, InSet):
            return replace(
                e,
                operand=self.guard(e.operand, machine_vars),
                items=tuple(self.guard(i, machine_vars) for i in e.items),
            )
        return e

    # ------------------------------------------------------------------ operations
    def op(self, op: Op, machine_vars: frozenset[str]) -> Op:
        n = self.n
        if isinstance(op, Send):
            return replace(
                op, channel=self.w(op.channel), message=self.guard(op.message, machine_vars)
            )
        if isinstance(op, Receive):
            target = op.target
            if isinstance(target, Name) and target.parts[0] in n.params:
                target = replace(target, parts=(self.w(target.parts[0]),))
            return replace(op, channel=self.w(op.channel), target=target)
        if isinstance(op, Assign):
            return replace(op, value=self.guard(op.value, machine_vars))
        assert isinstance(op, Call)
        args: list[Expr] = []
        for a in op.args:
            if (
                isinstance(a, Name)
                and len(a.parts) == 1
                and a.parts[0] in n.motions
                and a.parts[0] not in machine_vars
            ):
                args.append(replace(a, parts=(self.w(a.parts[0]),)))
            else:
                args.append(self.guard(a, machine_vars))
        return replace(op, args=tuple(args))

    def scoped(self, op: Op) -> list[Op]:
        """``motion.stop()`` / ``ik.stop()`` stop everything *of this rig*: one stop per motion
        (or tracked frame) it starts, so that in the network they leave the others' alone."""
        if not (isinstance(op, Call) and not op.args and op.name in ("motion.stop", "ik.stop")):
            return [op]
        names = sorted(self.n.motions if op.name == "motion.stop" else self.n.frames)
        return [Call(op.name, (Name((m,), op.col),), op.col) for m in names]

    def transition(self, syn: TransitionSyntax, machine_vars: frozenset[str]) -> TransitionSyntax:
        trigger = syn.trigger
        if isinstance(trigger, LabelTrigger):
            trigger = replace(trigger, label=self.w(trigger.label))
        elif isinstance(trigger, FactTrigger):
            if trigger.kind in PEER_FACTS:
                self.count += 1
                label = f"{self.n.prefix}__{trigger.kind}__{trigger.args[0]}__{self.count}"
                self.peers.labels.setdefault((trigger.kind, trigger.args[0]), []).append(label)
                trigger = LabelTrigger(label, trigger.col)
            elif trigger.kind in ("finished", "failed"):
                trigger = replace(trigger, args=(self.w(trigger.args[0]),))
        ops: list[Op] = []
        for o in syn.ops:
            ops += self.scoped(o)
        return replace(
            syn,
            trigger=trigger,
            guard=None if syn.guard is None else self.guard(syn.guard, machine_vars),
            ops=tuple(self.op(o, machine_vars) for o in ops),
            after_expr=None if syn.after_expr is None else self.expr(syn.after_expr),
        )

    def transition_item(self, item: Any, machine_vars: frozenset[str]) -> Any:
        """A transition as written (one line, or the long form) → one line, renamed."""
        if isinstance(item, str):
            return unparse_transition(self.transition(parse_transition_line(item), machine_vars))
        if not isinstance(item, dict):
            return item
        body = {("on" if k is True else k): v for k, v in item.items()}
        do = body.get("do", [])
        do_items = [do] if isinstance(do, str) else list(do or [])
        after = body.get("after")
        after_expr = None
        if isinstance(after, str) and not _DURATION.match(after):
            after_expr = parse_expression(after)
        syn = TransitionSyntax(
            str(body["from"]),
            str(body["to"]),
            parse_trigger(str(body["on"])) if "on" in body else None,
            parse_expression(str(body["when"])) if "when" in body else None,
            None if after is None or after_expr is not None else str(after),
            int(body.get("priority", 0)),
            tuple(op for d in do_items for op in parse_ops(str(d))),
            after_expr,
        )
        return unparse_transition(self.transition(syn, machine_vars))

    # ------------------------------------------------------------------ types
    def type_text(self, value: Any) -> Any:
        """A type as written: ``"int 0..laps"`` names parameters; a list is symbols."""
        if isinstance(value, str) and self.n.params:
            pattern = (
                r"(?<![A-Za-z0-9_])("
                + "|".join(map(re.escape, self.n.params))
                + r")(?![A-Za-z0-9_])"
            )
            return re.sub(pattern, lambda m: self.w(m.group(1)), value)
        if isinstance(value, dict):
            out = dict(value)
            if "type" in out:
                out["type"] = self.type_text(out["type"])
            if isinstance(out.get("initial"), str) and out["initial"] in self.n.params:
                out["initial"] = self.w(out["initial"])
            return out
        return value


def _machine(r: _Renamer, body: Any, rename_all: Callable[[str], str]) -> Any:
    if not isinstance(body, dict):
        return body
    out: dict[Any, Any] = {}
    vars_ = body.get("vars") or {}
    names = frozenset(str(k) for k in vars_) if isinstance(vars_, dict) else frozenset()
    for key, value in body.items():
        if key == "like" and isinstance(value, str):
            out[key] = r.w(value)
        elif key == "rename" and isinstance(value, dict):
            out[key] = {rename_all(str(k)): rename_all(str(v)) for k, v in value.items()}
        elif key == "vars" and isinstance(value, dict):
            out[key] = {k: r.type_text(v) for k, v in value.items()}
        elif key == "transitions" and isinstance(value, list):
            out[key] = [r.transition_item(t, names) for t in value]
        elif key == "composite" and isinstance(value, dict):
            out[key] = {k: _machine(r, v, rename_all) for k, v in value.items()}
        else:
            out[key] = value
    return out


def rename_behaviour(
    data: Mapping[str, Any],
    names: RigNames,
    *,
    bound_events: frozenset[str] = frozenset(),
    bound_outputs: frozenset[str] = frozenset(),
) -> tuple[dict[str, Any], PeerLabels, Callable[[tuple[Any, ...]], tuple[Any, ...] | None]]:
    """``data`` (a behaviour as written) with its global names prefixed by the rig.

    Args:
        data: the behaviour mapping (``machines:`` at its top).
        names: the rig's names by role (:meth:`RigNames.of`).
        bound_events: client events a network link delivers: no longer client inputs.
        bound_outputs: output channels a network link carries: no longer outputs.

    Returns:
        The renamed behaviour (its timed properties, rate, budget and description left out),
        the labels standing for its peer facts, and a function that maps a key path of
        ``data`` to the same value's key path in the result (None: left out).
    """
    r = _Renamer(names, PeerLabels())
    every = names.machines | names.channels | names.labels | names.motions

    def rename_all(word: str) -> str:
        return r.w(word) if word in every else word

    out: dict[str, Any] = {}
    client_map: dict[int, int] = {}
    out_map: dict[int, int] = {}
    for key, value in data.items():
        if key in _DROPPED:
            continue
        if key == "params" and isinstance(value, dict):
            out[key] = {r.w(str(k)): v for k, v in value.items()}
        elif key == "inputs" and isinstance(value, dict):
            inputs: dict[str, Any] = {}
            for ikey, ivalue in value.items():
                if ikey == "peers":
                    continue
                if ikey == "sensors" and isinstance(ivalue, dict):
                    inputs[ikey] = {r.w(str(k)): r.type_text(v) for k, v in ivalue.items()}
                elif ikey == "client" and isinstance(ivalue, list):
                    items: list[Any] = []
                    for i, item in enumerate(ivalue):
                        label = (
                            next(iter(item)) if isinstance(item, dict) and len(item) == 1 else item
                        )
                        if label in bound_events:
                            continue
                        client_map[i] = len(items)
                        if isinstance(item, dict):
                            items.append({r.w(str(label)): r.type_text(item[label])})
                        else:
                            items.append(r.w(str(item)))
                    inputs[ikey] = items
                elif ikey == "client" and isinstance(ivalue, dict):
                    inputs[ikey] = {
                        r.w(str(k)): r.type_text(v)
                        for k, v in ivalue.items()
                        if k not in bound_events
                    }
                else:
                    inputs[ikey] = ivalue
            out[key] = inputs
        elif key == "outputs" and isinstance(value, list):
            kept: list[str] = []
            for i, c in enumerate(value):
                if c in bound_outputs:
                    continue
                out_map[i] = len(kept)
                kept.append(r.w(str(c)))
            out[key] = kept
        elif key == "machines" and isinstance(value, dict):
            out[key] = {r.w(str(k)): _machine(r, v, rename_all) for k, v in value.items()}
        elif key in ("never", "always_can_reach", "possibly"):
            items_ = [value] if isinstance(value, str) else value
            conditions = [unparse_expression(r.expr(parse_expression(str(c)))) for c in items_]
            out[key] = conditions[0] if isinstance(value, str) else conditions
        else:
            out[key] = value

    def path_of(path: tuple[Any, ...]) -> tuple[Any, ...] | None:
        if not path:
            return path
        head = path[0]
        if head in _DROPPED:
            return None
        if head in ("machines", "params") and len(path) > 1:
            return (head, r.w(str(path[1])), *path[2:])
        if head == "inputs" and len(path) > 2 and path[1] == "sensors":
            return (head, "sensors", r.w(str(path[2])), *path[3:])
        if head == "inputs" and len(path) > 2 and path[1] == "client" and isinstance(path[2], int):
            i = client_map.get(path[2])
            return None if i is None else (head, "client", i, *path[3:])
        if head == "inputs" and len(path) > 1 and path[1] == "peers":
            return None
        if head == "outputs" and len(path) > 1 and isinstance(path[1], int):
            i = out_map.get(path[1])
            return None if i is None else (head, i, *path[2:])
        return path

    return out, r.peers, path_of
