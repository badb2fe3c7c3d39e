"""The exit's torque-off goes on past a bus that refuses it (docs/operations.md, exit paths:
the park, then torque off, "ignoring bus errors" — a servo that does not answer must not keep
the others, or the daemon, from stopping).

Oracle: the loop's event log and the ideal servos' torque registers, in virtual time; the
refusal is the drivers' own :class:`~motiond.drivers.DriverError`, raised by one bus's
``disable_torque`` (a servo that did not answer the Torque Enable write).
"""

from __future__ import annotations

import numpy as np

from motiond import drivers
from motiond.daemon.control_loop import JointStatus, LoopPhase
from motiond.daemon.service import Shutdown
from tests.daemon.rig_support import Running, start


def _events(run: Running) -> list[tuple[str, dict[str, object]]]:
    log: list[tuple[str, dict[str, object]]] = []

    def keep(tick: int, t: float, kind: str, data: object) -> int:
        log.append((kind, dict(data)))  # type: ignore[call-overload]
        return 0

    run.loop.log_event = keep
    return log


def _refusing(run: Running) -> list[object]:
    """Make luxo's bus refuse every torque off from now on; the calls it refused."""
    bus = run.buses["main"]
    refused: list[object] = []

    def refuse(ids: object = None) -> None:
        refused.append(ids)
        raise drivers.DriverError("servo 2 did not answer the torque off", bus="main")

    bus.disable_torque = refuse  # type: ignore[method-assign]
    return refused


def test_a_torque_off_the_bus_refuses_at_the_end_of_the_park_still_stops_the_rig() -> None:
    # the park's end: loop_shutdown.py:91 'ignore_errors=True'
    run = start("luxo")
    run.run_for(0.2)
    refused = _refusing(run)
    log = _events(run)
    assert run.send(Shutdown()).accepted
    run.run_for(run.rig.shutdown.park_duration + run.rig.shutdown.timeout + 0.5)
    s = run.loop.state
    assert s.phase is LoopPhase.STOPPED
    assert refused  # it was asked, and refused
    stopped = [d for k, d in log if k == "state" and d.get("state") == "stopped"]
    assert len(stopped) == 1, log
    assert str(stopped[0]["outcome"]).startswith("torque off"), stopped
    assert np.all(s.status != JointStatus.OK)  # none left driven in the loop's view


def test_the_last_resort_torque_off_goes_on_past_a_bus_that_refuses_it() -> None:
    """The runner's last resort (a second SIGINT, an exception during the shutdown) turns every
    servo off at once "ignoring bus errors": a refusal ends in ``stopped``, not in an
    exception out of the last resort."""
    # mutation: loop_shutdown.py:105 'ignore_errors=True' -> False (seed 29)
    run = start("luxo")
    run.run_for(0.2)
    refused = _refusing(run)
    log = _events(run)
    run.loop.emergency_stop_now("SIGINT (repeated: park skipped)")
    assert refused
    s = run.loop.state
    assert s.phase is LoopPhase.STOPPED
    reason = "SIGINT (repeated: park skipped)"
    assert log == [("state", {"state": "stopped", "reason": reason, "outcome": "torque off"})]
    assert np.all(s.status == JointStatus.OFF)
