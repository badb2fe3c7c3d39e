"""Global control: executable, checked Extended State Machines (thesis ch. 9, ESM.md).

Public API (stable; see ``docs/global-control.md``)::

    network = load_network(doc_or_subdoc, rate_hz=100.0)    # raises ConfigError
    engine = Engine(network)
    result = engine.step([ClientEvent("walk"), MotionFinished("step_left")])
    result.outputs        # (Command("motion.play", ("step_right",), ...), ...)
    result.snapshot       # tick, states, variables, fired steps
    result.rejected       # client events not taken, with reasons
    report = check(network, mode="any")   # or "engine" / "both"; report.render()
    to_mermaid(network); to_dot(network); trace_to_mermaid(network, results)

Pure computation: no I/O, no clock (time advances by ticks).
"""

from __future__ import annotations

from .checker import DEFAULT_BUDGET, check
from .commands import COMMANDS, Command
from .diagrams import to_dot, to_mermaid, trace_to_mermaid
from .engine import (
    ClientEvent,
    DriverFault,
    Engine,
    Input,
    MotionFailed,
    MotionFinished,
    PeerJoined,
    PeerLost,
    Rejection,
    SensorSample,
    Snapshot,
    TickResult,
)
from .loader import load_network, load_network_text
from .model import Machine, Network, Step, Transition
from .report import CheckReport, Finding, TraceLine

__all__ = [
    "COMMANDS",
    "DEFAULT_BUDGET",
    "CheckReport",
    "ClientEvent",
    "Command",
    "DriverFault",
    "Engine",
    "Finding",
    "Input",
    "Machine",
    "MotionFailed",
    "MotionFinished",
    "Network",
    "PeerJoined",
    "PeerLost",
    "Rejection",
    "SensorSample",
    "Snapshot",
    "Step",
    "TickResult",
    "TraceLine",
    "Transition",
    "check",
    "load_network",
    "load_network_text",
    "to_dot",
    "to_mermaid",
    "trace_to_mermaid",
]
