"""The control-table item names each servo family uses for the firmware's own variables."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["ItemNames", "names_of"]


@dataclass(frozen=True)
class ItemNames:
    """Item names of one family (``None``: the family has no such item)."""

    model_number: str
    firmware: str
    id: str
    baud: str
    return_delay: str
    status_level: str
    torque_enable: str
    goal_position: str
    present_position: str
    present_velocity: str
    present_temperature: str
    present_voltage: str
    moving: str
    max_voltage: str
    min_voltage: str
    temperature_limit: str
    registered: str | None
    lock: str | None
    hardware_error: str | None
    shutdown: str | None


DXL2 = ItemNames(
    model_number="Model Number",
    firmware="Firmware Version",
    id="ID",
    baud="Baud Rate",
    return_delay="Return Delay Time",
    status_level="Status Return Level",
    torque_enable="Torque Enable",
    goal_position="Goal Position",
    present_position="Present Position",
    present_velocity="Present Velocity",
    present_temperature="Present Temperature",
    present_voltage="Present Input Voltage",
    moving="Moving",
    max_voltage="Max Voltage Limit",
    min_voltage="Min Voltage Limit",
    temperature_limit="Temperature Limit",
    registered="Registered Instruction",
    lock=None,
    hardware_error="Hardware Error Status",
    shutdown="Shutdown",
)

DXL1 = ItemNames(
    model_number="Model Number",
    firmware="Firmware Version",
    id="ID",
    baud="Baud Rate",
    return_delay="Return Delay Time",
    status_level="Status Return Level",
    torque_enable="Torque Enable",
    goal_position="Goal Position",
    present_position="Present Position",
    present_velocity="Present Speed",
    present_temperature="Present Temperature",
    present_voltage="Present Voltage",
    moving="Moving",
    max_voltage="Max Voltage Limit",
    min_voltage="Min Voltage Limit",
    temperature_limit="Temperature Limit",
    registered="Registered",
    lock="Lock",
    hardware_error=None,
    shutdown="Shutdown",
)

FEETECH = ItemNames(
    model_number="Model_Number",
    firmware="Firmware_Major_Version",
    id="ID",
    baud="Baud_Rate",
    return_delay="Return_Delay_Time",
    status_level="Response_Status_Level",
    torque_enable="Torque_Enable",
    goal_position="Goal_Position",
    present_position="Present_Position",
    present_velocity="Present_Velocity",
    present_temperature="Present_Temperature",
    present_voltage="Present_Voltage",
    moving="Moving",
    max_voltage="Max_Voltage_Limit",
    min_voltage="Min_Voltage_Limit",
    temperature_limit="Max_Temperature_Limit",
    registered=None,
    lock="Lock",
    hardware_error="Status",
    shutdown=None,
)


def names_of(family: str) -> ItemNames:
    """The names of ``family`` (``"dxl2"``, ``"dxl1"`` or ``"feetech"``)."""
    return {"dxl2": DXL2, "dxl1": DXL1, "feetech": FEETECH}[family]
