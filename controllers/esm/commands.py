"""Commands a behaviour hands to the environment (local controllers, drivers, clients).

A transition's ``ns.verb(args)`` operation is collected when the step fires and returned in the
tick's outputs; it never blocks (ESM.md "Output").  Arguments that name a variable of the
machine are replaced by its value; any other bare name (a motion, a part, a pose) is passed
as a symbol.  A send on a channel bound to the environment (``outputs:``) becomes a
``Command("send", (channel, value))``.

Every output is registered here with the name of its ``handler``: the environment that runs
the network (the daemon) maps each handler name to the code that executes it, builds that
mapping once and refuses to start when an output has no handler or a handler names no output
(``motiond.daemon.loop_behaviour``). Adding an output command is one entry here and one
handler there.
"""

from __future__ import annotations

from dataclasses import dataclass

from .types import Value

__all__ = ["COMMANDS", "OUTPUTS", "SEND", "Command", "CommandSignature"]


@dataclass(frozen=True)
class CommandSignature:
    """How many arguments a command takes, what it is for, and who executes it.

    Attributes:
        min_args: fewest arguments.
        max_args: most arguments (None: no limit).
        summary: what it does (for error messages and listings).
        handler: the name of the environment's handler that executes it (several commands may
            share one: ``torque.on`` and ``torque.off``).
    """

    min_args: int
    max_args: int | None
    summary: str
    handler: str


COMMANDS: dict[str, CommandSignature] = {
    "motion.play": CommandSignature(
        1, 1, "start a motion (clip, gait step); raises finished/failed", handler="start_motion"
    ),
    "motion.stop": CommandSignature(0, 1, "stop one motion, or every motion", "stop_motion"),
    "ik.track": CommandSignature(
        2, None, "make a part's tip track a target (part, target…)", handler="track"
    ),
    "ik.stop": CommandSignature(0, 1, "stop IK tracking of one part, or of all", "stop_tracking"),
    "pose.goto": CommandSignature(1, 1, "move to a named pose", handler="start_motion"),
    "plan.goto": CommandSignature(
        1,
        1,
        "move to a named pose with the least effort (planned off the tick, thesis ch. 7); "
        "raises finished/failed of the pose",
        handler="plan_goto",
    ),
    "plan.path": CommandSignature(
        2,
        2,
        "move a frame to a named target around the obstacles (planned off the tick, thesis "
        "ch. 8: frame, target); raises finished/failed of the frame",
        handler="plan_path",
    ),
    "torque.on": CommandSignature(0, 1, "enable torque (all joints, or one part)", "torque"),
    "torque.off": CommandSignature(0, 1, "disable torque (all joints, or one part)", "torque"),
    "client.notify": CommandSignature(
        1, 2, "tell the clients something (label[, value])", handler="notify"
    ),
}
"""The commands a transition may call: name → signature."""

SEND = "send"
"""The command a send on a channel bound to the environment becomes (not callable by name)."""

OUTPUTS: dict[str, CommandSignature] = {
    **COMMANDS,
    SEND: CommandSignature(2, 2, "a send on an environment channel (channel, value)", "notify"),
}
"""Every command a tick may output: :data:`COMMANDS` and :data:`SEND`."""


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
