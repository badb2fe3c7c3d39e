"""Safety shaping of the loop's commands: soft limits, rate limits, derating, torque limits.

Pure array functions on preallocated buffers (``out=`` everywhere, nothing allocated per tick);
the loop calls them between feedforward and write.  Derating: above ``temperature_derate`` a
joint's velocity and torque limits shrink linearly to ``derate_floor`` at
``temperature_shutdown`` (where the joint is disabled); the same for low input voltage.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from motiond.daemon.rig_config import JointConfig, SafetyConfig

__all__ = ["JointArrays", "derating", "shape_commands"]

FloatArray = npt.NDArray[np.float64]


class JointArrays:
    """Per-joint limit vectors of the actuated joints, in loop order (built once).

    Attributes:
        lower, upper: soft position limits [rad or m].
        velocity: velocity limits [rad/s or m/s].
        acceleration: acceleration limits [rad/s² or m/s²].
        torque: effort limits [N·m or N].
    """

    def __init__(self, joints: tuple[JointConfig, ...]) -> None:
        self.lower = np.array([j.soft_lower for j in joints])
        self.upper = np.array([j.soft_upper for j in joints])
        self.velocity = np.array([j.limits.velocity for j in joints])
        self.acceleration = np.array([j.limits.acceleration for j in joints])
        self.torque = np.array([j.limits.torque for j in joints])
        self.direction = np.array([float(j.direction) for j in joints])
        self.gear = np.array([j.gear_ratio for j in joints])
        self.offset = np.array([j.offset for j in joints])
        self._a = np.zeros(len(joints))  # scratch buffers for the shaping functions
        self._b = np.zeros(len(joints))


def derating(
    temperature: FloatArray,
    voltage: FloatArray,
    safety: SafetyConfig,
    limits: JointArrays,
    out: FloatArray,
) -> FloatArray:
    """Derating factor per joint in [floor, 1] from temperature [°C] and voltage [V].

    Unknown values (NaN: not read yet) do not derate. Values past the shutdown thresholds give
    the floor; the loop disables those joints separately.
    """
    floor = safety.derate_floor
    t_span = safety.temperature_shutdown - safety.temperature_derate
    v_span = safety.voltage_low_derate - safety.voltage_low_shutdown
    # Temperature: 1 at derate, floor at shutdown.
    np.subtract(temperature, safety.temperature_derate, out=out)
    out /= t_span
    np.nan_to_num(out, copy=False, nan=0.0)
    np.clip(out, 0.0, 1.0, out=out)
    out *= floor - 1.0
    out += 1.0
    # Voltage: 1 at derate_below, floor at shutdown_below (computed in place via a ufunc chain).
    vf = np.subtract(safety.voltage_low_derate, voltage, out=limits._a)
    vf /= v_span
    np.nan_to_num(vf, copy=False, nan=0.0)
    np.clip(vf, 0.0, 1.0, out=vf)
    vf *= floor - 1.0
    vf += 1.0
    np.minimum(out, vf, out=out)
    return out


def shape_commands(
    reference: FloatArray,
    previous: FloatArray,
    feedforward: FloatArray,
    limits: JointArrays,
    derate: FloatArray,
    dt: float,
    command: FloatArray,
    effort: FloatArray,
) -> None:
    """Shape one tick's position command and feedforward effort.

    Args:
        reference: wanted joint positions [rad or m].
        previous: last tick's commanded positions [rad or m].
        feedforward: wanted effort per joint [N·m or N].
        limits: the joints' limits.
        derate: derating factor per joint (scales velocity and torque limits).
        dt: the tick period [s].
        command: out — positions inside the soft limits, moving at most ``v·derate·dt``.
        effort: out — feedforward clipped to ``±torque·derate``.
    """
    np.clip(reference, limits.lower, limits.upper, out=command)
    # Rate limit around the previous command (the first command equals the present pose).
    step, neg = limits._a, limits._b
    np.multiply(limits.velocity, derate, out=step)
    step *= dt
    np.negative(step, out=neg)
    np.subtract(command, previous, out=command)
    np.clip(command, neg, step, out=command)
    command += previous
    np.clip(command, limits.lower, limits.upper, out=command)
    np.multiply(limits.torque, derate, out=step)
    np.negative(step, out=neg)
    np.clip(feedforward, neg, step, out=effort)
