"""Unit conversions the mutation run (tests/bench/mutation_run.py) found unchecked: the goal
current, the present load, the joint stiffness through a gear, a negative gear ratio, the
temperature reading, the input voltage (0.1 V a unit, e-Manual Present Input Voltage), and
that calibrations and converters cannot be changed once made.  Seed 26: the motor current for
a joint torque is the inverse of the torque read from a current, and refused without a torque
constant (units.py:250); the joint torque per raw current unit the tick multiplies each
Present Current by is unit · k_t · gear with the joint's sign (units.py:239).

Oracles: the control tables' units (PROTOCOL.md §3.5: XL330 current 1 mA per unit, XM430
2.69 mA; Present Load 0.1 % of maximum torque per unit) written out as closed forms; the rig
config's convention (configuration.md): joint = direction · shaft / gear, so a torque scales
by the gear and a stiffness by its square; a reversed servo frame (Drive Mode bit 0) flips
the sign of current and load as of position.
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from motiond.drivers import ConfigurationError, JointCalibration, UnitConverter

TAU = 2 * math.pi


def conv(
    direction: int = 1, gear: float = 1.0, current_unit: float = 0.001, reverse: bool = False
) -> UnitConverter:
    """A 4096-tick servo: 0.229 rpm, ``current_unit`` [A], load 0.1 % per unit, 0.1 V."""
    cal = JointCalibration(direction=direction, gear_ratio=gear)
    return UnitConverter(
        4096.0, cal, 0.229 * TAU / 60, current_unit, 0.001, 0.1, 0.5, 2048, reverse=reverse
    )


@pytest.mark.parametrize(
    ("direction", "reverse", "sign"), [(1, False, 1), (-1, False, -1), (1, True, -1), (-1, True, 1)]
)
@pytest.mark.parametrize(("unit", "amps", "raw"), [(0.001, 0.5, 500), (0.00269, 1.0, 372)])
def test_goal_current_is_amps_over_the_unit_with_the_joint_sign(
    direction: int, reverse: bool, sign: int, unit: float, amps: float, raw: int
) -> None:
    c = conv(direction, current_unit=unit, reverse=reverse)
    assert c.current_raw(amps) == sign * raw  # 1 mA / 2.69 mA per unit (XL330 / XM430)
    assert c.current_raw(-amps) == -sign * raw
    assert c.current_raw(0.0) == 0
    assert c.current(c.current_raw(amps)) == pytest.approx(amps, abs=unit / 2)


@pytest.mark.parametrize(
    ("direction", "reverse", "sign"), [(1, False, 1), (-1, False, -1), (1, True, -1)]
)
def test_present_load_is_a_tenth_of_a_percent_per_unit_with_the_joint_sign(
    direction: int, reverse: bool, sign: int
) -> None:
    c = conv(direction, reverse=reverse)
    assert c.load(300) == pytest.approx(sign * 0.3, rel=1e-12)
    assert c.load(-1000) == pytest.approx(-sign * 1.0, rel=1e-12)
    assert c.load(7) == pytest.approx(sign * 0.007, rel=1e-12)
    assert c.load(0) == 0.0


@pytest.mark.parametrize("gear", [3.0, 0.5, 7.25])
def test_the_joint_stiffness_is_the_shaft_stiffness_times_the_gear_squared(gear: float) -> None:
    # τ_joint = g·τ_shaft and θ_shaft = g·q: K_joint = g²·K_shaft (not g^g)
    cal = JointCalibration(gear_ratio=gear)
    assert cal.joint_stiffness(2.0) == pytest.approx(2.0 * gear * gear, rel=1e-12)


@pytest.mark.parametrize("gear", [-1.0, -0.5, -3.0, math.inf, math.nan])
def test_a_gear_ratio_that_is_not_a_positive_number_is_refused(gear: float) -> None:
    with pytest.raises(ConfigurationError, match=r"gear_ratio must be a positive number"):
        JointCalibration(gear_ratio=gear)


def test_the_temperature_is_one_degree_per_unit() -> None:
    c = conv()
    assert c.temperature(42) == 42.0
    assert UnitConverter.temperature(0) == 0.0
    assert isinstance(c.temperature(70), float)


def test_calibrations_and_converters_cannot_be_changed_once_made() -> None:
    # The bus and the daemon share them across threads and cache values derived from them.
    c = conv()
    with pytest.raises(
        dataclasses.FrozenInstanceError, match="cannot assign to field 'gear_ratio'"
    ):
        c.calibration.gear_ratio = 2.0  # type: ignore[misc]
    with pytest.raises(
        dataclasses.FrozenInstanceError, match="cannot assign to field 'current_unit'"
    ):
        c.current_unit = 0.5  # type: ignore[misc]


@pytest.mark.parametrize(("raw", "volts"), [(0, 0.0), (50, 5.0), (74, 7.4), (120, 12.0)])
def test_the_input_voltage_is_raw_times_its_unit(raw: int, volts: float) -> None:
    assert conv().voltage(raw) == pytest.approx(volts, abs=1e-12)  # 0.1 V a unit


@pytest.mark.parametrize(("direction", "gear"), [(1, 1.0), (1, 3.5), (-1, 2.0), (1, 0.5)])
@pytest.mark.parametrize("servo_torque", [0.4, -1.3])
def test_a_joint_torque_is_the_servo_torque_through_the_gear(
    direction: int, gear: float, servo_torque: float
) -> None:
    # configuration.md: joint = direction · shaft / gear, so by virtual work τ_joint · dq =
    # τ_servo · dθ gives τ_joint = direction · τ_servo · gear
    cal = JointCalibration(direction=direction, gear_ratio=gear)
    assert cal.joint_torque(servo_torque) == pytest.approx(direction * servo_torque * gear)
    dtheta = 1e-3  # [rad] a small shaft motion: the same work at both ends
    dq = cal.joint_from_servo(dtheta) - cal.joint_from_servo(0.0)
    assert cal.joint_torque(servo_torque) * dq == pytest.approx(servo_torque * dtheta)


@pytest.mark.parametrize(("direction", "gear", "reverse"), [(1, 1.0, False), (-1, 2.5, False),
                                                            (1, 0.5, True)])  # fmt: skip
@pytest.mark.parametrize("raw", [400, -123])
def test_the_current_for_a_joint_torque_inverts_the_torque_of_a_current(
    direction: int, gear: float, reverse: bool, raw: int
) -> None:
    """τ_joint = I · k_t · gear (I in the joint's sign convention, k_t at the shaft: the
    module docstring's power balance through the gear), so the current for a torque is
    τ / (k_t · gear) — closed form, and the inverse of :meth:`torque` of a raw current."""
    # seed 26: units.py:250 'if self.torque_constant is None' -> 'if not ... is None'
    c = conv(direction, gear, reverse=reverse)  # k_t = 0.5 N·m/A
    tau = c.torque(raw)
    assert c.current_for_torque(tau) == pytest.approx(c.current(raw), rel=1e-12)
    assert c.current_for_torque(1.0) == pytest.approx(1.0 / (0.5 * gear), rel=1e-12)
    assert c.current_for_torque(0.0) == 0.0


def test_the_current_for_a_torque_is_refused_without_a_torque_constant() -> None:
    """A converter without a torque constant cannot turn a torque into a current: refused
    with a message saying what to configure (not a TypeError from the arithmetic)."""
    c = dataclasses.replace(conv(), torque_constant=None)
    with pytest.raises(ConfigurationError, match=r"no torque constant for this servo"):
        c.current_for_torque(1.0)
    assert math.isnan(c.torque(100))


@pytest.mark.parametrize(("direction", "gear", "reverse", "sign"),
                         [(1, 1.0, False, 1), (-1, 2.5, False, -1), (1, 0.5, True, -1),
                          (-1, 3.0, True, 1)])  # fmt: skip
@pytest.mark.parametrize("unit", [0.001, 0.00269])
def test_the_joint_torque_per_raw_current_unit_is_unit_times_kt_times_gear(
    direction: int, gear: float, reverse: bool, sign: int, unit: float
) -> None:
    """The factor the tick turns each Present Current into a joint torque with
    (bus_core.set_converters): one raw unit is ``unit`` amperes (1 mA XL330, 2.69 mA XM430,
    PROTOCOL.md §3.5) times k_t [N·m/A] at the shaft times the gear, with the joint's sign —
    the same as :meth:`torque` of one unit; NaN without a sensor or a torque constant."""
    # seed 26: units.py:239 'current_unit * self.torque_constant' -> 'current_unit - ...'
    c = conv(direction, gear, current_unit=unit, reverse=reverse)  # k_t = 0.5 N·m/A
    assert c.torque_per_raw_current == pytest.approx(sign * unit * 0.5 * gear, rel=1e-12)
    assert c.torque_per_raw_current * 250 == pytest.approx(c.torque(250), rel=1e-12)
    assert math.isnan(dataclasses.replace(c, torque_constant=None).torque_per_raw_current)
    assert math.isnan(dataclasses.replace(c, current_unit=None).torque_per_raw_current)


@pytest.mark.parametrize("offset", [math.inf, -math.inf, math.nan])
def test_an_offset_that_is_not_finite_is_refused(offset: float) -> None:
    """A joint's ``offset`` is a shaft angle the calibration read [rad]: an infinite or NaN
    one (a broken calibration file) would make every position NaN — refused when the
    calibration is made, naming the field, not carried into the tick."""
    # coverage read (wave 2): units.py:71 never reached under the fast set
    with pytest.raises(ConfigurationError, match=r"offset must be finite"):
        JointCalibration(offset=offset)
    assert JointCalibration(offset=-3.0).offset == -3.0  # any finite angle is taken


@pytest.mark.parametrize("zero", [0, 2048])
def test_vectorised_multi_turn_positions_are_not_folded(zero: int) -> None:
    """An extended-position servo reads several turns (multi-turn raw counts, e-Manual
    Extended Position Control Mode): the vectorised conversion the tick uses gives the same
    joint positions as the scalar one — ``(ticks − zero) · 2π / rev`` through the joint's
    calibration, three turns reading three turns, not folded into half a turn."""
    # coverage read (wave 2): units.py:271 'if not self.multi_turn' — its multi-turn branch
    # (271->274) never taken under the fast set
    cal = JointCalibration(offset=0.25, direction=-1, gear_ratio=2.0)
    c = dataclasses.replace(conv(-1, 2.0), calibration=cal, zero_ticks=zero, multi_turn=True)
    ticks = [zero + 3 * 4096, zero - 5000, zero + 1, zero + 2049, zero]
    expect = [-((t - zero) * TAU / 4096 - 0.25) / 2.0 for t in ticks]
    assert list(c.positions(ticks)) == pytest.approx(expect, abs=1e-12)
    assert list(c.positions(ticks)) == pytest.approx([c.position(t) for t in ticks], abs=1e-12)
