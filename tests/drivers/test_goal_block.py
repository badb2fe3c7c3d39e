"""The Sync Write block of each mode's goal registers (``startup.goal_block``) against the
vendors' control tables: Dynamixel X carries its profiles inside Goal Current..Goal Position,
Dynamixel Y keeps them elsewhere (e-Manual control tables; the SDK's .model files)."""

from __future__ import annotations

import pytest

from motiond.drivers import CommandMode
from motiond.drivers.models import all_models, model_by_name
from motiond.drivers.startup import goal_block


def test_xm430_current_based_position_carries_its_profiles_with_the_goal() -> None:
    # e-Manual XM430-W350: Goal Current 102 (2 B), Goal Velocity 104, Profile Acceleration 108,
    # Profile Velocity 112, Goal Position 116 (4 B each)
    names, address, length = goal_block(
        model_by_name("XM430-W350"), CommandMode.CURRENT_BASED_POSITION
    )
    assert names == (
        "Goal Current", "Goal Velocity", "Profile Acceleration", "Profile Velocity",
        "Goal Position",
    )  # fmt: skip
    assert (address, length) == (102, 18)


@pytest.mark.parametrize("name", ["YM070-210-M001", "YM080-230-A099"])
def test_dynamixel_y_current_based_position_leaves_its_profiles_out_of_the_goal(name: str) -> None:
    # e-Manual YM070/YM080: Profile Acceleration 240, Profile Velocity 244 — far from Goal
    # Current 526 (2 B), Goal Velocity 528, Goal Position 532 (4 B each)
    names, address, length = goal_block(model_by_name(name), CommandMode.CURRENT_BASED_POSITION)
    assert names == ("Goal Current", "Goal Velocity", "Goal Position")
    assert (address, length) == (526, 10)


@pytest.mark.parametrize("mode", list(CommandMode))
def test_every_catalogued_goal_block_is_filled_by_its_registers(mode: CommandMode) -> None:
    """No byte of the block is a register nobody asked for (it would be written as 0)."""
    for model in map(model_by_name, all_models()):
        t = model.table
        if mode is CommandMode.CURRENT_BASED_POSITION and "Goal Current" not in t:
            continue
        if mode is CommandMode.CURRENT and "Goal Current" not in t:
            continue
        names, address, length = goal_block(model, mode)
        if mode in (CommandMode.POSITION, CommandMode.EXTENDED_POSITION):
            assert names == ("Goal Position",)
        if not names:
            assert (address, length) == (0, 0)
            continue
        flat = sorted(b for n in names for b in range(t[n].address, t[n].address + t[n].size))
        assert flat == list(range(address, address + length)), (model.name, names)
