"""A Sync Write of goals before start-up is refused with what to do, and nothing is sent: the
goal registers (which, where, how many bytes) are laid out by ``configure()`` (before, the
write failed deep inside with ``IndexError: list assignment index out of range``).

Oracle: the instruction packets the simulator counts.
"""

from __future__ import annotations

import numpy as np
import pytest

from motiond.drivers import ConfigurationError

from .conftest import build_rig


@pytest.mark.parametrize("model", ["XL330-M288", "STS3215", "AX-12A"])
def test_goals_written_before_configure_are_refused_and_nothing_is_sent(model: str) -> None:
    rig = build_rig(model, 2, configure=False)
    sent = rig.sim.packets
    with pytest.raises(ConfigurationError, match=r"bus sim: call configure\(\) before write"):
        rig.bus.write_commands(np.zeros(2))
    assert rig.sim.packets == sent
    rig.bus.configure()
    rig.bus.enable_torque()
    rig.bus.write_commands(np.zeros(2))  # then taken
    assert rig.sim.packets > sent
