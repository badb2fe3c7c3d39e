"""Bring-up behaviours the mutation run found unchecked (docs/testing.md, drivers/bus_bring_up.py):
a servo that refuses an item of the health block's Indirect Address map is named with the item
it refused, as the e-Manual names it.

Oracle: the simulator's firmware — the item whose write it refused (its control table's name,
"Indirect Address 1" at 168 on an XL330) and the value that was asked (the address of the
register mapped there).
"""

from __future__ import annotations

import pytest

from motiond.drivers import ServoRejected
from motiond.sim_backend.control_table import ItemSpec, WriteRefusal

from .conftest import build_rig


def test_a_refused_health_map_write_names_the_item_the_servo_refused() -> None:
    rig = build_rig("XL330-M288", 2, configure=False)
    firmware = rig.sim.servo(2).firmware
    own_rules = firmware.check_item
    refused: list[tuple[str, int]] = []

    def refuse_health_slots(item: ItemSpec, value: int) -> WriteRefusal | None:
        # A firmware that refuses to map the health registers (all below 160 on an X servo);
        # the layout check's own mapping (Indirect Address 1, 2 = 168, 170) is taken.
        if item.name.startswith("Indirect Address") and value < 160:
            refused.append((item.name, value))
            return WriteRefusal.RANGE
        return own_rules(item, value)

    firmware.check_item = refuse_health_slots  # type: ignore[method-assign]
    with pytest.raises(ServoRejected, match=r"^bus sim, servo ID 2: ") as err:
        rig.bus.configure()
    assert len(refused) == 1  # the first refusal stops the bring-up
    name, value = refused[0]
    assert name == "Indirect Address 1"  # the e-Manual's first slot (168)
    assert f"{name} = {value}: servo answered data range error" in str(err.value)
