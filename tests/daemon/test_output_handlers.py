"""ESM outputs are dispatched through a registry: every command of
``controllers/esm/commands.py`` names its handler, the daemon maps each to a method once, and a
mismatch either way stops it.

Oracles: the registry itself (``OUTPUTS``: the names the engine may emit, with their handler
names), the log entries and servo registers an output leaves behind on a loop over ideal buses.
"""

from __future__ import annotations

from typing import Any

import pytest

from motiond.controllers.esm import COMMANDS
from motiond.controllers.esm.commands import OUTPUTS, SEND, CommandSignature
from motiond.daemon.behaviour import load_behaviour
from motiond.daemon.loop_behaviour import (
    OUTPUT_HANDLERS,
    BehaviourStage,
    HandlerMismatch,
    output_handlers,
)
from tests.daemon.rig_support import Running, start


def test_every_registered_output_has_its_handler_and_every_handler_an_output() -> None:
    assert set(OUTPUTS) == set(COMMANDS) | {SEND}
    assert set(OUTPUT_HANDLERS) == set(OUTPUTS)
    for command, signature in OUTPUTS.items():
        assert OUTPUT_HANDLERS[command] is getattr(BehaviourStage, f"_output_{signature.handler}")
    named = {s.handler for s in OUTPUTS.values()}
    methods = {n.removeprefix("_output_") for n in dir(BehaviourStage) if n.startswith("_output_")}
    assert methods == named


def test_a_registered_command_without_a_handler_stops_the_daemon() -> None:
    blink = CommandSignature(0, 1, "blink the lamp", handler="blink")
    with pytest.raises(HandlerMismatch, match=r"lamp\.blink \(handler 'blink'\)") as mismatch:
        output_handlers({**OUTPUTS, "lamp.blink": blink}, BehaviourStage)
    message = str(mismatch.value)
    assert "lamp.blink (handler 'blink')" in message
    assert "without a handler in motiond.daemon.loop_behaviour.BehaviourStage" in message
    assert "_output_<handler>(self, name, args, t)" in message


def test_a_handler_that_no_command_names_stops_the_daemon() -> None:
    class WithStray(BehaviourStage):
        def _output_blink(self, name: str, args: tuple[object, ...], t: float) -> None:
            """A handler nobody registered."""

    with pytest.raises(HandlerMismatch, match=r"no output .* names: _output_blink"):
        output_handlers(OUTPUTS, WithStray)
    # registering it makes the pair whole again
    blink = CommandSignature(0, 0, "blink the lamp", handler="blink")
    table = output_handlers({**OUTPUTS, "lamp.blink": blink}, WithStray)
    assert table["lamp.blink"] is WithStray._output_blink


def _luxo() -> tuple[Running, list[tuple[str, dict[str, Any]]]]:
    run = start("luxo")
    run.loop.attach_behaviour(load_behaviour(run.rig))
    log: list[tuple[str, dict[str, Any]]] = []

    def record(tick: int, t: float, kind: str, data: Any) -> int:
        log.append((kind, dict(data)))
        return len(log)

    run.loop.log_event = record
    run.step(5)
    return run, log


def test_notify_and_a_channel_send_are_logged_and_an_unknown_output_is_named() -> None:
    run, log = _luxo()
    loop = run.loop
    loop.network.dispatch("client.notify", ("hello", 3), loop.state.time)
    loop.network.dispatch(SEND, ("lamp_out", 1.5), loop.state.time)
    loop.network.dispatch(
        "lamp.blink", (), loop.state.time
    )  # no such output: said so, nothing raised
    assert log[-3:] == [
        ("notify", {"command": "client.notify", "args": ["hello", "3"]}),
        ("notify", {"command": "send", "args": ["lamp_out", "1.5"]}),
        ("unsupported", {"command": "lamp.blink", "args": []}),
    ]


def test_torque_outputs_reach_the_servos() -> None:
    run, _ = _luxo()
    bus = run.buses["main"]
    assert bus.torque_on.all()
    run.loop.network.dispatch("torque.off", (), run.loop.state.time)
    assert not bus.torque_on.any()
    run.loop.network.dispatch("torque.on", (), run.loop.state.time)
    assert bus.torque_on.all()
