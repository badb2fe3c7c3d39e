"""One late reply does not end a calibration (daemon/calibrate_flow.py, ``PING_TRIES``).

``motiond calibrate`` pings each joint's servo before it asks for the zero pose; on a busy host
(or behind an adapter's latency timer) that one reply can come late.  Walking the README on the
simulator, the elbow's ping did, and the person's work on base_yaw and the shoulder was lost.
Luxo's line and physics in virtual time (tests/daemon/calibrate_support.py); the fault is the
simulator's own (its replies withheld for a number of packets); oracle: the file written and
the mounting offsets the simulated lamp was built with.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from motiond import drivers
from motiond.daemon.calibration_file import read_calibration
from motiond.daemon.commands.calibrate import calibrate_rig
from motiond.sim_backend import Fault as SimFault
from motiond.sim_backend import FaultKind
from tests.daemon.calibrate_support import MOUNTED, HandOperator, Lamp

HAND_ERROR = 0.02  # [rad] as tests/daemon/test_calibrate.py


@pytest.fixture(autouse=True)
def _state_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    monkeypatch.delenv("STATE_DIRECTORY", raising=False)


class _LateAtElbow(HandOperator):
    """The person, on a line where the elbow servo's next ``lost`` replies go missing just as
    its calibration starts (its ping)."""

    def __init__(self, lamp: Lamp, lost: int) -> None:
        super().__init__(lamp)
        self.lost = lost

    def say(self, text: str) -> None:
        super().say(text)
        if text == "— elbow —":
            sid = self.lamp.rig.servos["elbow"].id
            line = self.lamp.line
            line.faults.add(
                SimFault(FaultKind.SILENT, servo_id=sid, at_packet=line.packets, packets=self.lost)
            )


def test_a_lost_ping_reply_is_asked_again_and_the_calibration_completes(
    tmp_path: Path,
) -> None:
    lamp = Lamp()
    lamp.hold_all()
    cal, where, _ = calibrate_rig(lamp.rig, lamp.make_bus(lamp.rig), _LateAtElbow(lamp, 1))
    written = read_calibration(where)
    assert written == cal
    assert list(written.joints) == list(MOUNTED)
    offset, direction = MOUNTED["elbow"]
    assert written.joints["elbow"].offset == pytest.approx(offset, abs=HAND_ERROR)
    assert written.joints["elbow"].direction == direction


def test_a_servo_that_stays_silent_still_ends_it_naming_the_servo(tmp_path: Path) -> None:
    lamp = Lamp()
    lamp.hold_all()
    with pytest.raises(drivers.BusTimeout, match="servo ID 3"):
        calibrate_rig(lamp.rig, lamp.make_bus(lamp.rig), _LateAtElbow(lamp, 1000))
    assert not (tmp_path / "state" / "motiond" / "luxo.calibration.yaml").exists()


def test_a_guided_range_after_the_daemon_ran_disarms_its_bus_watchdog(tmp_path: Path) -> None:
    """The daemon arms each servo's Bus Watchdog (luxo: 100 ms) and leaves it armed when it
    stops.  The guided range steps the goal every 0.1 s, a read between: with torque on, the
    watchdog trips between two steps and then refuses every goal with a Range Error (the
    simulator as the e-Manual says).  Walking the README, ``calibrate --guided`` right after a
    daemon run failed so on the base's first steps."""
    lamp = Lamp()
    lamp.hold_all()
    head = lamp.line.servo(lamp.rig.servos["head"].id)
    head.table.set("Bus Watchdog", 5)  # 5 × 20 ms, as the daemon leaves it
    cal, _, _ = calibrate_rig(
        lamp.rig, lamp.make_bus(lamp.rig), HandOperator(lamp), joints=["head"], guided=lamp.sleep
    )
    lower, upper = lamp.limits["head"]
    assert cal.joints["head"].lower == pytest.approx(lower, abs=HAND_ERROR)
    assert cal.joints["head"].upper == pytest.approx(upper, abs=HAND_ERROR)
    assert not head.firmware.watchdog_tripped
    assert head.table.get("Bus Watchdog") == 0  # disarmed (the daemon arms it at its start)
    assert not head.torque_on
