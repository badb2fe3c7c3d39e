"""The electro-mechanical and thermal model of one servo's motor and gearbox (SI units).

A DC motor behind a gearbox, seen at the output shaft: armature current
``i = (u - ke·ω) / R`` (electrical time constant neglected), torque ``kt·i``, Coulomb and viscous
gearbox friction, reflected rotor inertia, and a first-order thermal model (I²R heating,
cooling to ambient). Parameters come from ``tables/motors.json``, which also holds each model's
ratings (stall, peak and continuous torque, no-load speed): the one table the daemon's load-time
feasibility check reads, so a config the check passes is one the simulated motors can hold.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass
from importlib import resources

__all__ = ["MotorParams", "motor_params"]


@dataclass(frozen=True)
class MotorParams:
    """One model's motor, at the output shaft.

    Attributes:
        voltage: Nominal supply [V].
        stall_torque: At the nominal voltage [N·m].
        stall_current: At the nominal voltage [A].
        no_load_speed: At the nominal voltage [rad/s].
        kt: Torque constant [N·m/A].
        resistance: Winding resistance [Ω].
        ke: Back-EMF constant [V·s/rad].
        inertia: Reflected rotor + gear inertia [kg·m²].
        coulomb: Gearbox Coulomb friction [N·m].
        viscous: Gearbox viscous friction [N·m·s/rad].
        thermal_resistance: Winding to ambient [K/W].
        thermal_capacity: [J/K].
        ambient: Ambient temperature [°C].
        overload_current: Current above which the overload integrator runs [A].
        overload_time: Seconds at 2× overload current before Overload Error [s].
        boot_time: Time from reboot/power-up until the servo answers [s].
        brownout_voltage: Below this supply the servo's logic resets [V].
        continuous_torque: What the servo may hold indefinitely [N·m] (the maker's rated
            torque, or an assumption: see ``continuous_source``).
        continuous_source: Where ``continuous_torque`` comes from.
    """

    voltage: float
    stall_torque: float
    stall_current: float
    no_load_speed: float
    kt: float
    resistance: float
    ke: float
    inertia: float
    coulomb: float
    viscous: float
    thermal_resistance: float
    thermal_capacity: float
    ambient: float
    overload_current: float
    overload_time: float
    boot_time: float
    brownout_voltage: float
    continuous_torque: float = 0.0
    continuous_source: str = ""

    @property
    def peak_torque(self) -> float:
        """The torque at the overload current [N·m]: above it the overload integrator runs."""
        return self.kt * self.overload_current

    def holding_current(self, torque: float) -> float:
        """Armature current [A] that gives ``torque`` [N·m] at the output at rest."""
        return abs(torque) / self.kt

    def steady_temperature(self, torque: float) -> float:
        """Winding temperature [°C] reached holding ``torque`` [N·m] indefinitely (I²R heating
        against the thermal resistance to ambient: the firmware's thermal model at rest)."""
        current = self.holding_current(torque)
        return self.ambient + self.thermal_resistance * current * current * self.resistance

    def current(self, voltage: float, velocity: float) -> float:
        """Armature current [A] at applied ``voltage`` [V] and output ``velocity`` [rad/s]."""
        return (voltage - self.ke * velocity) / self.resistance

    def friction(self, velocity: float, drive: float) -> float:
        """Gearbox friction torque [N·m] at ``velocity`` [rad/s], opposing the motion.

        At rest it opposes the net ``drive`` torque [N·m] up to the Coulomb level (stiction).
        """
        if velocity != 0.0:
            return -math.copysign(self.coulomb, velocity) - self.viscous * velocity
        return -max(-self.coulomb, min(self.coulomb, drive))


@functools.cache
def motor_params(model: str) -> MotorParams:
    """The motor of ``model`` (a name of :data:`motiond.sim_backend.models.SUPPORTED_MODELS`)."""
    text = resources.files(f"{__package__}.tables").joinpath("motors.json").read_text("utf-8")
    data = json.loads(text)
    p = dict(data["defaults"])
    p.update(data["models"][model])
    voltage = float(p["voltage"])
    stall_current = float(p["stall_current"])
    stall_torque = float(p["stall_torque"])
    no_load = float(p["no_load_speed_rpm"]) * 2.0 * math.pi / 60.0
    resistance = voltage / stall_current
    kt = stall_torque / stall_current
    ke = (voltage - resistance * float(p["no_load_current"])) / no_load
    inertia = float(p["mechanical_time_constant"]) * kt * ke / resistance
    return MotorParams(
        voltage=voltage,
        stall_torque=stall_torque,
        stall_current=stall_current,
        no_load_speed=no_load,
        kt=kt,
        resistance=resistance,
        ke=ke,
        inertia=inertia,
        coulomb=float(p["coulomb_fraction"]) * stall_torque,
        viscous=float(p["viscous_fraction"]) * stall_torque / no_load,
        thermal_resistance=float(p["thermal_resistance"]),
        thermal_capacity=float(p["thermal_capacity"]),
        ambient=float(p["ambient"]),
        overload_current=float(p["overload_current_fraction"]) * stall_current,
        overload_time=float(p["overload_time"]),
        boot_time=float(p["boot_time"]),
        brownout_voltage=float(p["brownout_fraction"]) * voltage,
        continuous_torque=float(
            p.get("continuous_torque", float(p["continuous_fraction"]) * stall_torque)
        ),
        continuous_source=str(p["continuous_source"]),
    )
