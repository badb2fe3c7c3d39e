"""Plugging servos into ``motiond sim``'s buses one at a time, as set-up does with real ones.

``motiond sim CONFIG --unplugged`` starts with every servo unplugged (no power, nothing on the
line: it answers nothing, as a servo whose cable is out); lines on its standard input plug them
in and out by joint or servo name::

    plug shoulder      # its cable in: it powers up (boots) and answers
    unplug shoulder    # its cable out
    plug all
    plugs              # which servo is plugged in

A servo plugged in boots as a real one does (EEPROM from what it last kept, RAM defaults,
its boot time before it answers), so one set up while plugged keeps its new ID and baud rate when
plugged in again.  ``unplug`` with ``key=value`` words or none is still the adapter-unplug fault
(``unplug for=2``): a servo is named by a bare word.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass

from motiond.sim_backend import SimulatedBus
from motiond.sim_backend.servo import SimServo

__all__ = ["PLUG_HELP", "PluggedServo", "Plugs"]

PLUG_HELP = "'plug JOINT|all', 'unplug JOINT|all' (a servo's cable in or out), 'plugs'"


@dataclass(frozen=True)
class PluggedServo:
    """One servo the plug commands can name.

    Attributes:
        bus: The bus's name.
        servo: The config's servo name.
        joint: The joint it drives, or None.
        sim: The simulated servo.
    """

    bus: str
    servo: str
    joint: str | None
    sim: SimServo

    def names(self) -> tuple[str, ...]:
        """The names it answers to (joint and servo)."""
        return tuple(n for n in (self.joint, self.servo) if n)


class Plugs:
    """The servos of ``motiond sim``'s buses and the lines that plug them in and out.

    Args:
        servos: Every servo that can be named.
        buses: The simulated buses, by name (their clock says when a servo is plugged).
        lock: The lock serialising access to the buses (the pty servers').
    """

    def __init__(
        self,
        servos: Sequence[PluggedServo],
        buses: dict[str, SimulatedBus],
        lock: threading.Lock,
    ) -> None:
        self.servos = list(servos)
        self.buses = buses
        self.lock = lock

    def unplug_all(self) -> None:
        """Every servo's cable out (``--unplugged``)."""
        with self.lock:
            for s in self.servos:
                s.sim.power(False, self.buses[s.bus].clock.now())

    def _named(self, name: str) -> list[PluggedServo] | None:
        if name == "all":
            return list(self.servos)
        hits = [s for s in self.servos if name in s.names()]
        return hits or None

    def describe(self) -> str:
        """One line per servo: plugged in or not, and where it answers."""
        lines = []
        for s in self.servos:
            state = "plugged in" if s.sim.powered else "unplugged"
            name = s.joint or s.servo
            lines.append(f"{s.bus} {name} (servo {s.servo}, {s.sim.info.name}): {state}, "
                         f"answers as ID {s.sim.id}")  # fmt: skip
        return "\n".join(lines) or "no named servos (a bare bus list: use 'plug all')"

    def line(self, text: str) -> str | None:
        """What ``text`` did when it is a plug command, else None (not one of ours)."""
        words = text.split()
        if not words or words[0] not in ("plug", "unplug", "plugs"):
            return None
        if words[0] == "plugs":
            return self.describe() if len(words) == 1 else "error: 'plugs' takes no argument"
        if words[0] == "unplug" and (len(words) == 1 or "=" in text or words[1].isdigit()):
            return None  # the adapter-unplug fault (unplug for=2)
        if len(words) != 2:
            return f"error: {words[0]} takes one joint or servo name, or all"
        found = self._named(words[1])
        if found is None:
            known = [s.joint or s.servo for s in self.servos]
            return (f"error: no joint or servo {words[1]!r}; the rig's are: "
                    + ", ".join(known) + " (or all)")  # fmt: skip
        on = words[0] == "plug"
        changed = []
        with self.lock:
            for s in found:
                if s.sim.powered != on:
                    s.sim.power(on, self.buses[s.bus].clock.now())
                    changed.append(s.joint or s.servo)
        verb = "plugged in" if on else "unplugged"
        if not changed:
            return f"{words[1]}: already {verb}"
        return f"{verb}: {', '.join(changed)}"
