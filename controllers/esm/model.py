"""The loaded, composed network: machines, variables, transitions and the steps of M1‖…‖Mn.

Everything here is immutable and built once by :func:`motiond.controllers.esm.load_network`.
The network's *memory* is one flat list: slot ``i < len(machines)`` holds machine ``i``'s state
(a ``str``), then every data variable, then every sensor.  Guards, assignments and messages are
closures over that list (:mod:`.expr`), so the engine and the checker share one step function.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from ..config_source import SourceSpan
from .expr import Compiled
from .hierarchy import Composite
from .params import Param
from .properties import Response
from .types import FloatType, IntType, Type, Value

__all__ = [
    "CommandOp",
    "InputSpec",
    "Machine",
    "Network",
    "Property",
    "Step",
    "Transition",
    "Variable",
    "Write",
]


@dataclass(frozen=True)
class Variable:
    """A data variable of a machine, or a sensor (``machine`` is None).

    Attributes:
        name: its name in the config (``y_left``; sensors have network-wide names).
        machine: the owning machine's name, or None for a sensor.
        type: its type.
        initial: its value at tick 0.
        slot: its index in the network's memory.
        span: where it is declared.
    """

    name: str
    machine: str | None
    type: Type
    initial: Value
    slot: int
    span: SourceSpan

    @property
    def qualified(self) -> str:
        """``machine.name`` (or the sensor's name)."""
        return f"{self.machine}.{self.name}" if self.machine else self.name


@dataclass(frozen=True)
class Machine:
    """One basic ESM: its states (the activity variable's type), initial and final states.

    A machine with composite states (:mod:`.hierarchy`) is flattened: ``states`` are the leaves
    (``On.Dim``), and ``composites`` keeps the structure for the diagrams.
    """

    name: str
    index: int
    states: tuple[str, ...]
    initial: str
    final: frozenset[str]
    variables: tuple[Variable, ...]
    span: SourceSpan
    template: str | None = None
    composites: tuple[Composite, ...] = ()


@dataclass(frozen=True)
class Write:
    """A simultaneous assignment ``slot := fn(mem)`` (range-checked against ``type``)."""

    slot: int
    fn: Compiled
    type: Type
    target: str
    lo: int | None = field(init=False, default=None)
    hi: int | None = field(init=False, default=None)
    to_float: bool = field(init=False, default=False)

    def __post_init__(self) -> None:
        # precomputed so that firing a step does no isinstance checks
        if isinstance(self.type, IntType) and self.type.lo is not None:
            object.__setattr__(self, "lo", self.type.lo)
            object.__setattr__(self, "hi", self.type.hi)
        object.__setattr__(self, "to_float", isinstance(self.type, FloatType))


@dataclass(frozen=True)
class CommandOp:
    """A command operation ``name(args)`` of a transition."""

    name: str
    args: tuple[Compiled, ...]


@dataclass(frozen=True)
class InputSpec:
    """What a step consumes from the environment.

    Attributes:
        kind: ``"client"`` (a client event label), ``"client_value"`` (a receive on a client
            channel), or ``"fact"`` (motion finished/failed, driver fault).
        key: the label, channel, or fact key (``finished(hop)``, ``fault(knee)``, ``fault``).
        slot: for a value receive into a variable, its slot.
        const: for a constant-match value receive, the constant.
        type: the value's type for client channels.
    """

    kind: str
    key: str
    slot: int | None = None
    const: Value | None = None
    type: Type | None = None


@dataclass(frozen=True, eq=False)
class Transition:
    """A basic action ``(source, guard, operation, destination)`` of one machine.

    Attributes:
        id: its index in :attr:`Network.transitions` (declaration order).
        machine: the machine's index; ``machine_name`` its name.
        source, target: states.
        text: the transition as written (for reports); ``span`` its file:line.
        event: the event key it synchronises on (label, ``finished(m)``…), or None.
        guard: the compiled guard (None = true); ``guard_text`` its text.
        timer_ticks: ``after:`` converted to ticks (0 = untimed); ``after`` in [s].
        priority: explicit priority (higher fires first).
        writes: its own assignments.
        sends: ``(channel, message, type, const)`` per send.
        receives: ``(channel, slot or None, const or None)`` per receive.
        commands: its commands to the environment.
        timer_states: the states its timer counts in when it leaves a composite state (the
            leaves inside it; empty: its source), shared by the copies of ``timer_group``.
        timer_group: copies of one transition leaving a composite state share this number
            (and one timer); -1 for a plain transition.
        written: ``(source, target)`` as written when the flattening changed them (``On``,
            ``Off``), for the diagrams; None otherwise.
        outputs_sent: ``(channel, type, const)`` per send on a channel bound to the environment
            (``outputs:``; such a send is a ``send`` command), for a network file's type check.
    """

    id: int
    machine: int
    machine_name: str
    source: str
    target: str
    text: str
    span: SourceSpan
    event: str | None
    guard: Compiled | None
    guard_text: str
    timer_ticks: int
    after: float | None
    priority: int
    writes: tuple[Write, ...]
    sends: tuple[tuple[str, Compiled, Type, Value | None], ...]
    receives: tuple[tuple[str, int | None, Value | None], ...]
    commands: tuple[CommandOp, ...]
    timer_index: int = -1
    timer_states: frozenset[str] = frozenset()
    timer_group: int = -1
    written: tuple[str, str] | None = None
    outputs_sent: tuple[tuple[str, Type, Value | None], ...] = ()

    def describe(self) -> str:
        """``machine: text (file:line)``."""
        return f"{self.machine_name}: {self.text} ({self.span})"


@dataclass(frozen=True, eq=False)
class Step:
    """One action of the composition: a basic action alone, or an interaction.

    Attributes:
        id: its index in :attr:`Network.steps`, which is the firing order.
        members: the transitions that fire together (at most one per machine).
        sources: ``(machine slot, source state)`` per member.
        targets: ``(machine slot, target state)`` per member.
        guards: every condition (member guards, constant matches of rendezvous).
        timers: ``(timer index, ticks)`` of timed members.
        writes: assignments and distributed assignments ``r := m`` (read in the pre-state).
        commands: ``(machine name, command)`` per command.
        input: what it consumes from the environment, if anything.
        priority: the largest member priority.
        label: a short description (``controller L2->L3 + leg_right S->T``).
    """

    id: int
    members: tuple[Transition, ...]
    sources: tuple[tuple[int, str], ...]
    targets: tuple[tuple[int, str], ...]
    guards: tuple[Compiled, ...]
    timers: tuple[tuple[int, int], ...]
    writes: tuple[Write, ...]
    commands: tuple[tuple[str, CommandOp], ...]
    input: InputSpec | None
    priority: int
    label: str
    reset_timers: tuple[int, ...] = field(default=())

    def describe(self) -> str:
        """Every member's ``machine: text (file:line)``, joined with `` + ``."""
        return " + ".join(t.describe() for t in self.members)


@dataclass(frozen=True, eq=False)
class Property:
    """A declared invariant (``never:``) or ``always_can_reach:`` goal."""

    kind: str
    text: str
    span: SourceSpan
    fn: Compiled


@dataclass(frozen=True, eq=False)
class Network:
    """A composed, checked behaviour: ready for :class:`~.engine.Engine` and :func:`~.check`.

    Attributes:
        file: the config file's name.
        rate_hz: the control rate the timers were converted with [Hz] (None if untimed).
        machines: in declaration order.
        variables: every data variable and sensor, by memory slot.
        sensors: the sensors (a subset of ``variables``).
        transitions: every basic transition, in declaration order.
        steps: the composed actions, in firing order.
        client_events: client labels (no value) → None; client channels → their type.
        motions: motion names that ``motion.play`` (clips) or ``pose.goto`` (poses) may start.
        fact_keys: every fact key a transition waits on.
        outputs: channels bound to the environment (sent by the network).
        invariants, reach: declared properties.
        initial_memory: the memory at tick 0.
        timed: ``(transition id, machine slot, source states, guard, ticks)`` per timer index:
            the timer counts while the machine is in one of the source states (one, or the
            leaves of the composite state its transition leaves) and the guard holds.
        budget_states: the config's checker budget (``check: {max_states: …}``), or None.
        budget_seconds: the config's time budget [s] (``check: {max_seconds: …}``), or None.
        budget_memory: the config's memory budget [bytes] (``check: {max_memory: …}``), or None.
        abstract_values: per int slot (sensor or variable) that every expression only compares
            with constants, the values the checker explores (one per interval between those
            constants, and the bounds); other slots are explored over their whole range.
        frames_tracked: frames that ``ik.track`` may track (each raises ``finished(frame)``
            once its target is reached, ``failed(frame)`` if it goes out of reach).
        peers: the peer rigs declared under ``inputs: {peers: […]}``, whose ``lost(peer)`` /
            ``joined(peer)`` facts transitions may wait for (a network file binds them).
        params: the parameters (``params:``) with the values the network was built with
            (overrides applied).
        assumptions: the ``assume:`` conditions (each held at load) and where they are.
        possibly: ``possibly:`` conditions (some reachable state satisfies each).
        responses: ``whenever:`` properties (bounded response, leads-to), checked in engine
            mode (:mod:`.timed`).
        failures: ids of transitions that model a failure of the environment (a network's
            peer going silent, :mod:`.rig_network`): whether a machine can ever move again is
            judged on the edges without them (a wait only a failure ends is a deadlock);
            ``failure_text`` says what is assumed then ("no peer is lost").
        ends_within: per motion, pose or tracked frame, the most ticks after its start by
            which its ``finished``/``failed`` comes (``ends_within:``, an assumption the
            engine-mode search makes; others may never end).
    """

    file: str
    rate_hz: float | None
    machines: tuple[Machine, ...]
    variables: tuple[Variable, ...]
    sensors: tuple[Variable, ...]
    transitions: tuple[Transition, ...]
    steps: tuple[Step, ...]
    client_events: dict[str, Type | None]
    motions: frozenset[str]
    fact_keys: frozenset[str]
    outputs: frozenset[str]
    invariants: tuple[Property, ...]
    reach: tuple[Property, ...]
    initial_memory: tuple[Value, ...]
    timed: tuple[tuple[int, int, frozenset[str], Compiled | None, int], ...]
    budget_states: int | None
    warnings: tuple[str, ...] = ()
    budget_seconds: float | None = None
    budget_memory: float | None = None
    abstract_values: Mapping[int, tuple[Value, ...]] = field(default_factory=dict)
    slot_names: tuple[str, ...] = ()
    frames_tracked: frozenset[str] = frozenset()
    peers: tuple[str, ...] = ()
    params: Mapping[str, Param] = field(default_factory=dict)
    assumptions: tuple[tuple[str, SourceSpan], ...] = ()
    possibly: tuple[Property, ...] = ()
    responses: tuple[Response, ...] = ()
    ends_within: Mapping[str, int] = field(default_factory=dict)
    failures: frozenset[int] = frozenset()
    failure_text: str = ""

    def machine(self, name: str) -> Machine:
        """The machine called ``name`` (KeyError if none)."""
        for m in self.machines:
            if m.name == name:
                return m
        raise KeyError(name)

    def steps_from(self, states: Sequence[Value]) -> tuple[Step, ...]:
        """The steps whose every member's source state is current (in firing order)."""
        return tuple(s for s in self.steps if all(states[i] == src for i, src in s.sources))
