"""Servo buses through the official SDKs, in SI units, with every servo's health.

This layer imports no other motiond layer; every unit conversion (ticks to joint radians —
each joint's offset, direction and gear ratio, :class:`JointCalibration` — raw current to
amperes, …) happens here and nowhere else.  The daemon drives :class:`Bus` (implemented by
:class:`ServoBus`) in joint units and reads into caller-owned :class:`BusState` buffers; see
``docs/drivers.md``.
"""

from .bus import (
    Bus,
    BusConfig,
    BusState,
    BusStats,
    ServoConfig,
    ServoIdentity,
    ServoTools,
    StartupReport,
)
from .errors import (
    BusTimeout,
    ChecksumError,
    ConfigurationError,
    CorruptPacket,
    DriverError,
    ModelMismatch,
    PortLost,
    ServoHardwareError,
    ServoRejected,
    UnknownRegister,
    UnsupportedOperation,
)
from .faults import Fault
from .models import Capabilities, CommandMode, ModelSpec, Protocol, model_by_name, model_by_number
from .ports import Clock, SerialLike
from .servo_bus import ServoBus
from .stiffness import STALL_TORQUE, position_stiffness
from .units import JointCalibration, UnitConverter
from .wire import PingReply

__all__ = [
    "STALL_TORQUE",
    "Bus",
    "BusConfig",
    "BusState",
    "BusStats",
    "BusTimeout",
    "Capabilities",
    "ChecksumError",
    "Clock",
    "CommandMode",
    "ConfigurationError",
    "CorruptPacket",
    "DriverError",
    "Fault",
    "JointCalibration",
    "ModelMismatch",
    "ModelSpec",
    "PingReply",
    "PortLost",
    "Protocol",
    "SerialLike",
    "ServoBus",
    "ServoConfig",
    "ServoHardwareError",
    "ServoIdentity",
    "ServoRejected",
    "ServoTools",
    "StartupReport",
    "UnitConverter",
    "UnknownRegister",
    "UnsupportedOperation",
    "model_by_name",
    "model_by_number",
    "position_stiffness",
]
