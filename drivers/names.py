"""The register names the drivers' code uses, as constants: the one table of names.

Each model's control table (the SDK's ``.model`` files for Dynamixel, :mod:`.tables` for the
rest) maps these names to an address, a width and an encoding; code outside the tables names a
register only through this module, so a misspelt name is an import-time ``AttributeError`` (and
a mypy error), not a ``KeyError`` in the middle of a tick.  The names are the vendors'
(e-Manual spelling; Feetech's items are mapped onto them in :mod:`.tables`).
"""

from __future__ import annotations

from typing import Final

__all__ = [
    "BAUD_RATE", "BUS_WATCHDOG", "CURRENT_LIMIT", "GOAL_CURRENT", "GOAL_POSITION", "GOAL_PWM",
    "GOAL_VELOCITY", "HARDWARE_ERROR_STATUS", "HOMING_OFFSET", "INDIRECT_ADDRESS_1",
    "INDIRECT_DATA_1", "LOCK", "MAX_POSITION_LIMIT", "MAX_TORQUE", "MIN_POSITION_LIMIT",
    "MIN_VOLTAGE_LIMIT", "MOVING", "OPERATING_MODE", "POSITION_P_GAIN", "POSITION_TRAJECTORY",
    "PRESENT_CURRENT", "PRESENT_INPUT_VOLTAGE", "PRESENT_LOAD", "PRESENT_POSITION", "PRESENT_PWM",
    "PRESENT_TEMPERATURE", "PRESENT_VELOCITY", "PROFILE_ACCELERATION", "PROFILE_VELOCITY",
    "RETURN_DELAY_TIME", "SERVO_ID", "SHUTDOWN", "STATUS_RETURN_LEVEL", "TORQUE_ENABLE",
    "TORQUE_LIMIT", "VELOCITY_TRAJECTORY",
]  # fmt: skip

# identity and communication
SERVO_ID: Final = "ID"
"""The servo's bus ID (EEPROM)."""
BAUD_RATE: Final = "Baud Rate"
"""The line rate as an index into the model's table (EEPROM; :mod:`.motor_setup`)."""
RETURN_DELAY_TIME: Final = "Return Delay Time"
STATUS_RETURN_LEVEL: Final = "Status Return Level"
BUS_WATCHDOG: Final = "Bus Watchdog"
LOCK: Final = "Lock"
"""Feetech's EEPROM lock (0: EEPROM writable)."""

# configuration (EEPROM)
OPERATING_MODE: Final = "Operating Mode"
HOMING_OFFSET: Final = "Homing Offset"
MIN_POSITION_LIMIT: Final = "Min Position Limit"
MAX_POSITION_LIMIT: Final = "Max Position Limit"
MIN_VOLTAGE_LIMIT: Final = "Min Voltage Limit"
CURRENT_LIMIT: Final = "Current Limit"
SHUTDOWN: Final = "Shutdown"
MAX_TORQUE: Final = "Max Torque"
"""Dynamixel 1.0 (AX, MX): the power-on value of Torque Limit (EEPROM)."""
INDIRECT_ADDRESS_1: Final = "Indirect Address 1"
INDIRECT_DATA_1: Final = "Indirect Data 1"

# control (RAM)
TORQUE_ENABLE: Final = "Torque Enable"
TORQUE_LIMIT: Final = "Torque Limit"
"""Dynamixel 1.0 (AX, MX): the output limit an alarm shutdown sets to 0 (RAM)."""
POSITION_P_GAIN: Final = "Position P Gain"
GOAL_PWM: Final = "Goal PWM"
GOAL_CURRENT: Final = "Goal Current"
GOAL_VELOCITY: Final = "Goal Velocity"
PROFILE_ACCELERATION: Final = "Profile Acceleration"
PROFILE_VELOCITY: Final = "Profile Velocity"
GOAL_POSITION: Final = "Goal Position"

# state
MOVING: Final = "Moving"
PRESENT_PWM: Final = "Present PWM"
PRESENT_CURRENT: Final = "Present Current"
PRESENT_LOAD: Final = "Present Load"
PRESENT_VELOCITY: Final = "Present Velocity"
PRESENT_POSITION: Final = "Present Position"
VELOCITY_TRAJECTORY: Final = "Velocity Trajectory"
POSITION_TRAJECTORY: Final = "Position Trajectory"
PRESENT_INPUT_VOLTAGE: Final = "Present Input Voltage"
PRESENT_TEMPERATURE: Final = "Present Temperature"
HARDWARE_ERROR_STATUS: Final = "Hardware Error Status"
