"""Minimum-effort trajectories (thesis ch. 7) against independent oracles.

* the closed form: one joint, no gravity, rest to rest over T — ``τ = I·q̈`` and the minimum of
  ``∫τ² dt`` is the cubic ``q₀ + Δ(3s² − 2s³)`` with cost ``12·I²·Δ²/T³`` (I from the model's
  mass matrix); every method reaches it;
* the methods agree on the optimal cost within 1 % on the L-3 and a finger of the hand;
* the optimum never costs more than the min-jerk move (the goto's quintic, by
  ``quintic_coefficients``);
* every limit holds on a dense grid, the torque by ``inverse_dynamics`` itself;
* bad input is refused with a :class:`MotionError` naming the joint.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
from hypothesis import given, settings
from hypothesis import strategies as st

from motiond.controllers.local import (
    Friction,
    Inertia,
    Joint,
    JointKind,
    KinematicModel,
    Placement,
    examples,
    inverse_dynamics,
    mass_matrix,
)
from motiond.controllers.local import JointLimits as ModelLimits
from motiond.controllers.motion.base import JointLimits, Motion, MotionError
from motiond.controllers.motion.polynomial import evaluate_quintic, quintic_coefficients
from motiond.controllers.planning.effort import (
    DEFAULT_CORRIDOR,
    METHODS,
    EffortPlan,
    min_effort_through_keys,
    min_jerk_spline,
    plan_min_effort,
)


def single_joint(viscous: float = 0.0) -> KinematicModel:
    """One revolute joint, no gravity: τ = I·q̈ + b·q̇ (b = ``viscous``)."""
    joint = Joint(
        "j",
        JointKind.REVOLUTE,
        Placement.general(),
        limits=ModelLimits(-3.0, 3.0, velocity=10.0),
        inertia=Inertia.box(0.5, (0.2, 0.05, 0.05), (0.1, 0.0, 0.0)),
        friction=Friction(viscous=viscous),
    )
    return KinematicModel([joint], gravity=(0.0, 0.0, 0.0), name="one")


def model_limits(model: KinematicModel, names: tuple[str, ...], acc: float) -> JointLimits:
    idx = [model.dof_index(n) for n in names]
    return JointLimits.build(
        names, model.lower[idx], model.upper[idx], model.velocity_limit[idx], acc
    )


L3 = examples.motoman_l3()
L3_NAMES = L3.dof_names
L3_LIMITS = model_limits(L3, L3_NAMES, 200.0)
L3_Q0 = np.array([0.0, -0.3, 0.5, 0.2, 0.0])
L3_Q1 = np.array([0.4, 0.0, 0.2, 0.4, 0.3])

HAND = examples.hand()
FINGER = tuple(n for n in HAND.dof_names if n.startswith("index"))
FINGER_LIMITS = JointLimits.build(
    FINGER,
    HAND.lower[[HAND.dof_index(n) for n in FINGER]],
    HAND.upper[[HAND.dof_index(n) for n in FINGER]],
    8.0,
    200.0,
)
FINGER_Q0 = np.zeros(4)
FINGER_Q1 = np.array([0.2, 1.2, 1.4, 1.0])


def full_torques(
    model: KinematicModel, plan: EffortPlan, names: tuple[str, ...], t: np.ndarray
) -> np.ndarray:
    """τ along the plan by the rig's inverse dynamics, the others at 0 (the base)."""
    q, qd, qdd = plan.sample_grid(t)
    idx = [model.dof_index(n) for n in names]
    Q, V, A = (np.zeros((t.size, model.n)) for _ in range(3))
    Q[:, idx], V[:, idx], A[:, idx] = q, qd, qdd
    return np.asarray(inverse_dynamics(model, Q, V, A))


def assert_limits_hold(
    model: KinematicModel,
    plan: EffortPlan,
    names: tuple[str, ...],
    limits: JointLimits,
    torque_limits: np.ndarray,
) -> None:
    """Every limit on a 4000-point grid (inside (0, T]: q̈ is the move's there)."""
    t = np.linspace(0.0, plan.duration, 4001)[1:]
    q, qd, qdd = plan.sample_grid(t)
    span = limits.upper - limits.lower
    assert np.all(q >= limits.lower - 1e-5 * span)
    assert np.all(q <= limits.upper + 1e-5 * span)
    assert np.all(np.abs(qd) <= limits.velocity * (1 + 1e-5))
    assert np.all(np.abs(qdd) <= limits.acceleration * (1 + 1e-5))
    tau = full_torques(model, plan, names, t)
    idx = [model.dof_index(n) for n in names]
    assert np.all(np.abs(tau[:, idx]) <= torque_limits * (1 + 1e-9))


# ---------------------------------------------------------------------- the closed form


@pytest.mark.parametrize("method", METHODS)
def test_single_joint_reaches_the_cubic(method: str) -> None:
    model = single_joint()
    limits = model_limits(model, ("j",), 100.0)
    T, q0, q1 = 1.5, -0.4, 1.1
    plan = plan_min_effort(
        model, ("j",), [q0], [q1], limits, duration=T, method=method, max_iterations=3000
    )
    inertia = float(mass_matrix(model, np.zeros(1))[0, 0])
    d = q1 - q0
    closed_cost = 12.0 * inertia**2 * d**2 / T**3
    assert plan.figures.cost == pytest.approx(
        closed_cost, rel=1e-3 if method != "steepest_projection" else 1e-2
    )
    t = np.linspace(0.0, T, 301)
    s = t / T
    cubic = q0 + d * (3 * s**2 - 2 * s**3)
    q, qd, _ = plan.sample_grid(t)
    tol = 1e-3 if method != "steepest_projection" else 1e-2
    assert np.max(np.abs(q[:, 0] - cubic)) <= tol * abs(d)
    assert np.max(np.abs(qd[:, 0] - d * (6 * s - 6 * s**2) / T)) <= 10 * tol * abs(d) / T
    # min-jerk (goto's quintic) costs 120/7·I²Δ²/T³ ≈ 1.43 × the cubic's
    assert plan.min_jerk.cost == pytest.approx(120.0 / 7.0 * inertia**2 * d**2 / T**3, rel=1e-6)


@settings(max_examples=8, deadline=None)
@given(
    d=st.floats(-2.0, 2.0).filter(lambda x: abs(x) > 0.05),
    T=st.floats(0.3, 3.0),
)
def test_any_single_joint_move_is_the_cubic(d: float, T: float) -> None:
    """Property: for any distance and duration, the default method's effort is the cubic's
    ``12 I² Δ²/T³`` and never above the min-jerk move's."""
    model = single_joint()
    limits = model_limits(model, ("j",), 1e3)
    inertia = float(mass_matrix(model, np.zeros(1))[0, 0])
    q0 = -1.0 if d > 0 else 1.0
    plan = plan_min_effort(model, ("j",), [q0], [q0 + d], limits, duration=T)
    assert plan.figures.cost == pytest.approx(12.0 * inertia**2 * d**2 / T**3, rel=1e-3)
    assert plan.figures.cost < plan.min_jerk.cost


def thesis_closed_form(m: float, b: float, T: float, x0: float, x1: float) -> np.ndarray:
    """The thesis' own example (§7.2, fig. 7.1): min ∫F² with m·ẍ + b·ẋ = F, rest to rest.

    Euler–Lagrange for (m ẍ + b ẋ)²: m² x⁗ − b² ẍ = 0, so x = A + B t + C e^{kt} + D e^{−kt}
    with k = b/m; the four boundary conditions fix A..D.  Returns the coefficients."""
    k = b / m
    rows = [
        [1.0, 0.0, 1.0, 1.0],
        [0.0, 1.0, k, -k],
        [1.0, T, math.exp(k * T), math.exp(-k * T)],
        [0.0, 1.0, k * math.exp(k * T), -k * math.exp(-k * T)],
    ]
    return np.linalg.solve(np.array(rows), np.array([x0, 0.0, x1, 0.0]))


@pytest.mark.parametrize("method", ["barrier", "gradient_projection", "slsqp"])
@pytest.mark.parametrize("b", [0.01, 0.05])
def test_the_thesis_mass_with_friction_reaches_its_closed_form(method: str, b: float) -> None:
    """m ẍ + b ẋ = F (here I q̈ + b q̇ = τ, b·T/I = 1.8 and 8.8, where the cubic is off by
    0.3 % and 3.7 % of the move): the plan's path and effort against the Euler–Lagrange
    solution (the spline can only approach its exponentials)."""
    model = single_joint(viscous=b)
    inertia = float(mass_matrix(model, np.zeros(1))[0, 0])
    limits = model_limits(model, ("j",), 100.0)
    T, x0, x1 = 1.2, 0.2, 1.0
    plan = plan_min_effort(model, ("j",), [x0], [x1], limits, duration=T, method=method)
    A, B, C, D = thesis_closed_form(inertia, b, T, x0, x1)
    k = b / inertia
    t = np.linspace(0.0, T, 241)
    x = A + B * t + C * np.exp(k * t) + D * np.exp(-k * t)
    xd = B + k * C * np.exp(k * t) - k * D * np.exp(-k * t)
    xdd = k * k * (C * np.exp(k * t) + D * np.exp(-k * t))
    F = inertia * xdd + b * xd
    cost = float(scipy.integrate.simpson(F**2, x=t))
    q, _, _ = plan.sample_grid(t)
    assert np.max(np.abs(q[:, 0] - x)) <= 2e-3 * (x1 - x0)
    assert cost <= plan.figures.cost <= 1.005 * cost


def test_min_jerk_spline_is_the_gotos_quintic() -> None:
    T = 1.3
    q0, q1 = np.array([0.1, -0.2]), np.array([0.9, 0.4])
    v0, v1 = np.array([0.3, 0.0]), np.array([0.0, -0.5])
    sp, c = min_jerk_spline(T, 7, (q0, v0, q1, v1))
    t = np.linspace(0.0, T, 50)
    quintic = quintic_coefficients(q0, v0, np.zeros(2), q1, v1, np.zeros(2), T)
    ref = evaluate_quintic(quintic, (t / T)[:, None], T)
    for d in range(3):
        np.testing.assert_allclose(sp.basis(t, d) @ c, ref[d], atol=1e-9)


# ---------------------------------------------------------------------- the methods agree


CASES = {
    "l3": (L3, L3_NAMES, L3_Q0, L3_Q1, L3_LIMITS, 1.0),
    "finger": (HAND, FINGER, FINGER_Q0, FINGER_Q1, FINGER_LIMITS, 0.5),
}


@pytest.fixture(scope="module")
def solved() -> dict[tuple[str, str], EffortPlan]:
    out = {}
    for key, (model, names, q0, q1, limits, T) in CASES.items():
        for method in ("barrier", "gradient_projection", "slsqp"):
            out[key, method] = plan_min_effort(
                model, names, q0, q1, limits, duration=T, method=method, corridor=None
            )
    return out


@pytest.mark.parametrize("method", ["barrier", "slsqp"])  # gradient projection: ~600 iterations
def test_the_corridor_holds(method: str) -> None:
    """The default corridor: every joint within ~0.3 rad of the min-jerk move on a dense grid
    (the unconstrained L-3 optimum of this move strays 1 rad), and still cheaper than it."""
    free = plan_min_effort(L3, L3_NAMES, L3_Q0, L3_Q1, L3_LIMITS, duration=1.0, corridor=None)
    plan = plan_min_effort(L3, L3_NAMES, L3_Q0, L3_Q1, L3_LIMITS, duration=1.0, method=method)
    t = np.linspace(0.0, 1.0, 2001)
    zero = np.zeros(5)
    mj = evaluate_quintic(
        quintic_coefficients(L3_Q0, zero, zero, L3_Q1, zero, zero, 1.0), (t / 1.0)[:, None], 1.0
    )[0]
    assert np.max(np.abs(free.sample_grid(t)[0] - mj)) > 0.9
    # held at the quadrature points and knots; in between a cubic may bulge ≤ 1 % further
    assert np.max(np.abs(plan.sample_grid(t)[0] - mj)) <= DEFAULT_CORRIDOR * 1.01
    assert free.figures.cost < plan.figures.cost < plan.min_jerk.cost


@pytest.mark.parametrize("case", sorted(CASES))
def test_methods_agree_within_one_percent(
    solved: dict[tuple[str, str], EffortPlan], case: str
) -> None:
    costs = {m: solved[case, m].figures.cost for m in ("barrier", "gradient_projection", "slsqp")}
    best = min(costs.values())
    for method, cost in costs.items():
        assert cost <= 1.01 * best, (method, costs)
        assert solved[case, method].converged, method


@pytest.mark.parametrize("case", sorted(CASES))
def test_never_above_min_jerk_and_limits_hold(
    solved: dict[tuple[str, str], EffortPlan], case: str
) -> None:
    model, names, q0, q1, limits, _ = CASES[case]
    tl = model.effort_limit[[model.dof_index(n) for n in names]]
    for method in ("barrier", "gradient_projection", "slsqp"):
        plan = solved[case, method]
        assert plan.figures.cost <= plan.min_jerk.cost
        assert_limits_hold(model, plan, names, limits, tl)
        q, qd, _ = plan.sample(0.0)
        np.testing.assert_allclose(q, q0, atol=1e-9)
        np.testing.assert_allclose(qd, 0.0, atol=1e-9)
        q, qd, qdd = plan.sample(plan.duration + 1.0)
        np.testing.assert_allclose(q, q1, atol=1e-9)
        np.testing.assert_allclose(qd, 0.0, atol=1e-9)
        np.testing.assert_allclose(qdd, 0.0)


@pytest.mark.parametrize("method", ["barrier", "gradient_projection", "slsqp"])
def test_an_active_torque_limit_holds(method: str) -> None:
    """The L-3's shoulder limited halfway between holding the ends and the min-jerk move's
    peak: the plan keeps to it."""
    free = plan_min_effort(L3, L3_NAMES, L3_Q0, L3_Q1, L3_LIMITS, duration=0.6)
    zero = np.zeros(5)
    hold = max(abs(inverse_dynamics(L3, q, zero, zero)[1]) for q in (L3_Q0, L3_Q1))
    tl = L3.effort_limit.copy()
    tl[1] = hold + 0.5 * (free.min_jerk.peak[1] - hold)
    assert hold < tl[1] < free.min_jerk.peak[1]
    plan = plan_min_effort(L3, L3_NAMES, L3_Q0, L3_Q1, L3_LIMITS, tl, duration=0.6, method=method)
    assert_limits_hold(L3, plan, L3_NAMES, L3_LIMITS, tl)
    assert plan.figures.peak[1] <= tl[1]


# ---------------------------------------------------------------------- the Motion


def test_plan_is_a_motion_and_samples_agree() -> None:
    plan = plan_min_effort(HAND, FINGER, FINGER_Q0, FINGER_Q1, FINGER_LIMITS, duration=0.5)
    assert isinstance(plan, Motion)
    assert plan.joint_names == FINGER
    assert plan.duration == 0.5
    assert not plan.done(0.49)
    assert plan.done(0.5)
    t = np.linspace(-0.1, 0.6, 71)
    grid = plan.sample_grid(t)
    for k, tk in enumerate(t):
        one = plan.sample(float(tk))
        for d in range(3):
            np.testing.assert_allclose(one[d], grid[d][k], atol=1e-9)
    # C²: q̈ continuous across the knots (finite differences of q̇ match q̈)
    tt = np.linspace(0.01, 0.49, 200)
    h = 1e-6
    _, v_plus, _ = plan.sample_grid(tt + h)
    _, v_minus, _ = plan.sample_grid(tt - h)
    _, _, acc = plan.sample_grid(tt)
    np.testing.assert_allclose((v_plus - v_minus) / (2 * h), acc, atol=1e-4 * np.abs(acc).max())
    summary = plan.summary()
    assert summary["method"] == "barrier"
    assert summary["saving"] == pytest.approx(plan.saving)


def test_figures_are_the_models_own_effort(solved: dict[tuple[str, str], EffortPlan]) -> None:
    """The reported effort and RMS torque, recomputed here with the rig's model (its sharp
    Coulomb term included — the optimiser works with it smoothed) by Simpson's rule."""
    plan = solved["l3", "barrier"]
    t = np.linspace(1e-12, plan.duration, 20001)  # from just after 0: q̈ is the move's there
    tau = full_torques(L3, plan, L3_NAMES, t)
    integral = scipy.integrate.simpson(tau**2, x=t, axis=0)
    assert plan.figures.cost == pytest.approx(float(np.sum(integral)), rel=1e-3)
    np.testing.assert_allclose(plan.figures.rms, np.sqrt(integral / plan.duration), rtol=1e-3)
    np.testing.assert_allclose(plan.figures.peak, np.abs(tau).max(axis=0), rtol=1e-3)


def test_keys_are_passed_and_cost_less_than_min_jerk_through_them() -> None:
    times = [0.0, 0.3, 0.7]
    poses = [[0.0, 0.0, 0.0, 0.0], [0.1, 0.9, 1.0, 0.6], [-0.1, 0.3, 0.4, 0.2]]
    plan = min_effort_through_keys(HAND, FINGER, times, poses, FINGER_LIMITS)
    for t, pose in zip(times, poses, strict=True):
        np.testing.assert_allclose(plan.sample(t - times[0])[0], pose, atol=1e-8)
    assert plan.figures.cost <= plan.min_jerk.cost
    assert plan.converged


def test_time_weight_chooses_a_duration() -> None:
    model = single_joint()
    limits = model_limits(model, ("j",), 100.0)
    inertia = float(mass_matrix(model, np.zeros(1))[0, 0])
    d = 1.0
    lam = 0.01
    plan = plan_min_effort(model, ("j",), [0.0], [d], limits, time_weight=lam)
    # 12 I² Δ²/T³ + λT is least at T = (36 I² Δ² / λ)^(1/4)
    best = (36.0 * inertia**2 * d**2 / lam) ** 0.25
    assert plan.duration == pytest.approx(best, rel=0.02)


# ---------------------------------------------------------------------- refusals


def test_bad_input_is_refused_with_a_clear_error() -> None:
    with pytest.raises(MotionError, match="start must be finite"):
        plan_min_effort(L3, L3_NAMES, [math.nan, 0, 0, 0, 0], L3_Q1, L3_LIMITS, duration=1.0)
    with pytest.raises(MotionError, match=r"joint j3: goal .* outside its limits") as info:
        plan_min_effort(L3, L3_NAMES, L3_Q0, [0, 0, 4.0, 0, 0], L3_LIMITS, duration=1.0)
    assert info.value.joint == "j3"
    with pytest.raises(MotionError, match="duration must be a finite number > 0 s"):
        plan_min_effort(L3, L3_NAMES, L3_Q0, L3_Q1, L3_LIMITS, duration=0.0)
    with pytest.raises(MotionError, match="duration must be a finite number > 0 s"):
        plan_min_effort(L3, L3_NAMES, L3_Q0, L3_Q1, L3_LIMITS, duration=math.inf)
    with pytest.raises(MotionError, match="unknown joint 'elbow'"):
        plan_min_effort(L3, ("j1", "elbow"), [0, 0], [0, 0], L3_LIMITS, duration=1.0)
    luxo = examples.luxo()
    with pytest.raises(MotionError, match="joint base_x is virtual") as info:
        plan_min_effort(
            luxo,
            ("base_x",),
            [0.0],
            [0.1],
            JointLimits.build(("base_x",), -1.0, 1.0, 1.0, 1.0),
            duration=1.0,
        )
    assert info.value.joint == "base_x"
    with pytest.raises(MotionError, match="unknown method"):
        plan_min_effort(L3, L3_NAMES, L3_Q0, L3_Q1, L3_LIMITS, duration=1.0, method="magic")
    with pytest.raises(MotionError, match="torque limit must be > 0"):
        plan_min_effort(L3, L3_NAMES, L3_Q0, L3_Q1, L3_LIMITS, [1, 1, -1, 1, 1], duration=1.0)


def test_a_goal_the_joint_cannot_hold_is_refused() -> None:
    tl = np.full(5, 2.0)
    tl[1] = 0.05  # the shoulder cannot hold the arm out
    with pytest.raises(MotionError, match=r"joint j2: holding the start needs .* N·m") as info:
        plan_min_effort(L3, L3_NAMES, L3_Q0, L3_Q1, L3_LIMITS, tl, duration=1.0)
    assert info.value.joint == "j2"


@pytest.mark.parametrize("method", ["barrier", "slsqp"])
def test_a_move_too_fast_for_the_torque_is_refused(method: str) -> None:
    """One joint, τ = I·q̈: over T the least peak torque of any rest-to-rest move of Δ is
    4·I·Δ/T² (bang-bang); below it nothing is feasible."""
    model = single_joint()
    limits = model_limits(model, ("j",), 1e4)
    inertia = float(mass_matrix(model, np.zeros(1))[0, 0])
    T, d = 0.5, 1.0
    bang_bang = 4.0 * inertia * d / T**2
    with pytest.raises(MotionError, match=r"joint j: no trajectory over 0\.5 s") as info:
        plan_min_effort(
            model, ("j",), [0.0], [d], limits, [0.8 * bang_bang], duration=T, method=method
        )
    assert info.value.joint == "j"
    # 1.6 × the bang-bang bound is feasible (the cubic needs 1.5 ×)
    plan = plan_min_effort(
        model, ("j",), [0.0], [d], limits, [1.6 * bang_bang], duration=T, method=method
    )
    assert plan.figures.peak[0] <= 1.6 * bang_bang
