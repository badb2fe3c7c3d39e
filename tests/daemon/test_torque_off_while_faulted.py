"""A torque-off asked while a joint is rebooting or its bus is lost: the joint comes back limp.

docs/operations.md: ``Torque`` off makes the rig limp — someone is about to handle it.  A joint
whose servo is being rebooted (an overload) or whose bus is lost at that moment cannot be sent
the torque off; it used to be re-armed — goal := present, torque on, driven — once its servo
answered again, the rest of the rig limp.  Now it comes back ``off`` (its servo sent a torque
off for good measure), the reply names it, and a ``Reset`` or torque-on arms it as usual.
Ideal servos in virtual time (tests/daemon/ideal_bus.py).
"""

from __future__ import annotations

import numpy as np

from motiond.daemon.control_loop import JointStatus
from motiond.daemon.service import Reset, Torque
from tests.daemon.rig_support import start

OVERLOAD = 0x20  # Hardware Error Status bit 5


def test_a_joint_rebooting_at_a_torque_off_comes_back_limp() -> None:
    run = start("luxo")
    run.run_for(0.3)
    s = run.loop.state
    bus = run.buses["main"]
    i = s.names.index("elbow")
    slot = list(run.loop.buses.joint_indices("main")).index(i)
    bus.raise_error(bus.ids[slot], OVERLOAD)
    for _ in range(100):
        run.step()
        if bus.reboots:
            break
    assert s.status[i] == JointStatus.REBOOTING
    said = run.send(Torque(False))
    assert said.accepted
    assert said.reason == "torque off; elbow (rebooting): off once back, not re-armed"
    assert np.all(s.status[np.arange(len(s.names)) != i] == JointStatus.OFF)
    run.run_for(run.rig.safety.reboot_settle + 0.5)  # rebooted, answering again, healthy
    assert s.status[i] == JointStatus.OFF, s.status
    assert not bus.torque_on.any(), bus.torque_on  # the whole rig limp, the elbow too
    assert run.send(Torque(True)).accepted  # a torque-on arms it with the rest
    run.run_for(0.05)
    assert np.all(s.status == JointStatus.OK)
    assert bus.torque_on.all()


def test_a_joint_of_a_lost_bus_at_a_torque_off_comes_back_limp_and_reset_arms_it() -> None:
    run = start("luxo")
    run.run_for(0.2)
    s = run.loop.state
    bus = run.buses["main"]
    bus.unplugged = True
    run.run_for(0.2)
    assert np.all(s.status == JointStatus.LOST)
    said = run.send(Torque(False, ("elbow",)))
    assert said.reason == "torque off; elbow (lost): off once back, not re-armed"
    bus.unplugged = False
    run.run_for(run.rig.watchdog.port_retry + 0.2)  # reopened
    i = s.names.index("elbow")
    slot = list(run.loop.buses.joint_indices("main")).index(i)
    assert s.status[i] == JointStatus.OFF, s.status
    assert not bus.torque_on[slot]
    others = np.arange(len(s.names)) != i
    assert np.all(s.status[others] == JointStatus.OK)  # not asked: re-armed as before
    assert run.send(Reset()).accepted
    run.run_for(0.05)
    assert s.status[i] == JointStatus.OK  # a reset re-arms it
    assert bus.torque_on[slot]
