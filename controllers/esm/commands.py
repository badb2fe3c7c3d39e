"""Commands a behaviour hands to the environment (local controllers, drivers, clients).

A transition's ``ns.verb(args)`` operation is collected when the step fires and returned in the
tick's outputs; it never blocks (ESM.md "Output").  Arguments that name a variable of the
machine are replaced by its value; any other bare name (a motion, a part, a pose) is passed
as a symbol.  A send on a channel bound to the environment (``outputs:``) becomes a
``Command("send", (channel, value))``.
"""

from __future__ import annotations

from dataclasses import dataclass

from .types import Value

__all__ = ["COMMANDS", "Command", "CommandSignature"]


@dataclass(frozen=True)
class CommandSignature:
    """How many arguments a command takes, and what it is for."""

    min_args: int
    max_args: int | None
    summary: str


COMMANDS: dict[str, CommandSignature] = {
    "motion.play": CommandSignature(
        1, 1, "start a motion (clip, gait step); raises finished/failed"
    ),
    "motion.stop": CommandSignature(0, 1, "stop one motion, or every motion"),
    "ik.track": CommandSignature(2, None, "make a part's tip track a target (part, target…)"),
    "ik.stop": CommandSignature(0, 1, "stop IK tracking of one part, or of all"),
    "pose.goto": CommandSignature(1, 1, "move to a named pose"),
    "torque.on": CommandSignature(0, 1, "enable torque (all joints, or one part)"),
    "torque.off": CommandSignature(0, 1, "disable torque (all joints, or one part)"),
    "client.notify": CommandSignature(1, 2, "tell the clients something (label[, value])"),
}
"""The commands the daemon understands: name → signature."""


@dataclass(frozen=True)
class Command:
    """One output of a tick.

    Attributes:
        name: the command, e.g. ``"motion.play"`` or ``"send"`` for an environment channel.
        args: its arguments, evaluated when the step fired.
        machine: the machine whose transition issued it.
        step: the id of the fired step (``network.steps[step]``).
    """

    name: str
    args: tuple[Value, ...]
    machine: str
    step: int

    def __str__(self) -> str:
        return f"{self.name}({', '.join(str(a) for a in self.args)})"
