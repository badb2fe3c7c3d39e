"""Where names resolve: inside one machine, and network-wide (invariants)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from .expr import ExprProblem, Ref, SlotUses
from .model import Machine, Variable
from .syntax import Name
from .types import EnumType

__all__ = ["MachineScope", "NetworkScope"]


class MachineScope:
    """A machine's own variables, ``state`` (its own state) and the sensors.

    Guards read only the machine's own variables and the latched inputs (ESM.md choice):
    channels are the only coupling between machines.
    """

    def __init__(
        self,
        machine: Machine,
        sensors: Mapping[str, Variable],
        machine_names: Sequence[str],
        symbols: Sequence[str],
        uses: SlotUses | None = None,
    ) -> None:
        self.uses = uses  # how expressions read each slot (for the checker's abstraction)
        self.machine = machine
        self.vars = {v.name: v for v in machine.variables}
        self.sensors = sensors
        self.machine_names = machine_names
        self.symbols = symbols
        self.state_type = EnumType(machine.states)

    def resolve(self, name: Name) -> Ref | None:
        """See :class:`~.expr.Scope`."""
        if len(name.parts) > 1:
            if name.parts[0] in self.machine_names:
                raise ExprProblem(
                    f"{name.text!r}: a machine reads only its own variables; send the value "
                    "on a channel (c!x in the other machine, c?y here)",
                    name.col,
                    name.text,
                )
            return None
        word = name.parts[0]
        if word == "state":
            return Ref(self.machine.index, self.state_type, "state", self.machine.name)
        var = self.vars.get(word)
        if var is not None:
            return Ref(var.slot, var.type, "var", var.qualified)
        sensor = self.sensors.get(word)
        if sensor is not None:
            return Ref(sensor.slot, sensor.type, "sensor", sensor.name)
        if word in self.machine_names and word != self.machine.name:
            raise ExprProblem(
                f"{word!r} is another machine: a machine reads only its own state and "
                "variables; let it report its state on a channel",
                name.col,
                word,
            )
        if word == self.machine.name:
            return Ref(self.machine.index, self.state_type, "state", self.machine.name)
        return None

    def known_names(self) -> Sequence[str]:
        """See :class:`~.expr.Scope`."""
        return ["state", *self.vars, *self.sensors]

    def known_symbols(self) -> Sequence[str]:
        """See :class:`~.expr.Scope`."""
        return self.symbols


class NetworkScope:
    """Invariants: ``machine`` (its state), ``machine.var``, and the sensors."""

    def __init__(
        self,
        machines: Sequence[Machine],
        sensors: Mapping[str, Variable],
        symbols: Sequence[str],
        uses: SlotUses | None = None,
    ) -> None:
        self.uses = uses  # how expressions read each slot (for the checker's abstraction)
        self.machines = {m.name: m for m in machines}
        self.sensors = sensors
        self.symbols = symbols

    def resolve(self, name: Name) -> Ref | None:
        """See :class:`~.expr.Scope`."""
        head = name.parts[0]
        machine = self.machines.get(head)
        if len(name.parts) == 1:
            if machine is not None:
                return Ref(machine.index, EnumType(machine.states), "state", machine.name)
            sensor = self.sensors.get(head)
            if sensor is not None:
                return Ref(sensor.slot, sensor.type, "sensor", sensor.name)
            return None
        if machine is None or len(name.parts) != 2:
            return None
        for var in machine.variables:
            if var.name == name.parts[1]:
                return Ref(var.slot, var.type, "var", var.qualified)
        return None

    def known_names(self) -> Sequence[str]:
        """See :class:`~.expr.Scope`."""
        names = list(self.machines) + list(self.sensors)
        for m in self.machines.values():
            names += [v.qualified for v in m.variables]
        return names

    def known_symbols(self) -> Sequence[str]:
        """See :class:`~.expr.Scope`."""
        return self.symbols
