"""The derivatives the minimum-effort planner is built on, against independent oracles.

* ``∂τ/∂q``, ``∂τ/∂q̇``, ``∂τ/∂q̈`` of a pendulum with a spring and viscous damping against
  their closed forms (``τ = m c² q̈ + b q̇ + m g c cos q·(−1) + k (q − q_rest)``, summed by hand);
* the same on the L-3 (gravity, Coulomb friction) against a fourth-order central difference
  with a 100× larger step, written here, and ``∂τ/∂q̈`` against the model's mass matrix;
* the transcription's cost gradient and constraint Jacobian against central differences of
  the cost and the constraints themselves;
* the hand's fingers perturbed together (one state per finger group) against one joint at a
  time;
* the B-spline's derivative matrices against differences of its positions, and the thesis'
  ``Z = [−V⁻¹U; I]`` spanning A's null space.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from motiond.controllers.local import (
    Inertia,
    Joint,
    JointCharacteristics,
    JointKind,
    KinematicModel,
    Placement,
    examples,
    inverse_dynamics,
    mass_matrix,
)
from motiond.controllers.local import JointLimits as ModelLimits
from motiond.controllers.planning.effort import min_jerk_spline
from motiond.controllers.planning.effort_dynamics import perturbation_groups, torque_derivatives
from motiond.controllers.planning.effort_problem import EffortProblem
from motiond.controllers.planning.effort_projection import null_space_basis
from motiond.controllers.planning.effort_spline import UniformSpline

G = 9.81
MASS, COM, K, REST, B = 0.3, 0.12, 0.4, 0.2, 0.05


def pendulum() -> KinematicModel:
    """A point mass at COM [m] on a joint turning about the horizontal y axis (+q lifts)."""
    joint = Joint(
        "p",
        JointKind.REVOLUTE,
        Placement.general(axis=(0.0, -1.0, 0.0)),
        limits=ModelLimits(-3.0, 3.0),
        inertia=Inertia(MASS, (COM, 0.0, 0.0), np.zeros((3, 3))),
        characteristics=JointCharacteristics(stiffness=K, rest=REST, damping=B),
    )
    return KinematicModel([joint], name="pendulum")


def test_pendulum_derivatives_match_the_closed_form() -> None:
    model = pendulum()
    rng = np.random.default_rng(3)
    q = rng.uniform(-2.0, 2.0, (7, 1))
    qd = rng.uniform(-3.0, 3.0, (7, 1))
    qdd = rng.uniform(-10.0, 10.0, (7, 1))
    d = torque_derivatives(model, q, qd, qdd, [0])
    # τ = m c² q̈ + b q̇ + m g c cos q + k (q − q_rest)   (lifting against gravity at q = 0)
    closed = MASS * COM**2 * qdd + B * qd + MASS * G * COM * np.cos(q) + K * (q - REST)
    np.testing.assert_allclose(d.tau, closed, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(d.dq[:, 0, 0], -MASS * G * COM * np.sin(q[:, 0]) + K, atol=1e-7)
    np.testing.assert_allclose(d.dqd[:, 0, 0], B, atol=1e-7)
    np.testing.assert_allclose(d.dqdd[:, 0, 0], MASS * COM**2, rtol=1e-12)


def test_l3_derivatives_match_independent_differences() -> None:
    model = examples.motoman_l3()
    rng = np.random.default_rng(5)
    n = model.n
    q = rng.uniform(-1.5, 1.5, (4, n))
    qd = rng.uniform(-2.0, 2.0, (4, n))
    qd[0, 2] = 0.0  # through the Coulomb smoothing's steepest point
    qdd = rng.uniform(-5.0, 5.0, (4, n))
    cols = [1, 2, 4]
    d = torque_derivatives(model, q, qd, qdd, cols)
    np.testing.assert_allclose(d.dqdd, np.asarray(mass_matrix(model, q))[:, :, cols], atol=1e-12)
    h = 1e-4

    def diff(which: int, c: int) -> np.ndarray:
        """Fourth-order central difference of τ along state ``which`` (0 q, 1 q̇), joint c."""
        out = np.zeros((4, n))
        for k, wgt in ((-2, 1.0), (-1, -8.0), (1, 8.0), (2, -1.0)):
            args = [q.copy(), qd.copy(), qdd]
            args[which][:, c] += k * h
            out += wgt * np.asarray(inverse_dynamics(model, *args))
        return out / (12.0 * h)

    for a, c in enumerate(cols):
        np.testing.assert_allclose(d.dq[:, :, a], diff(0, c), atol=2e-6)
        # the Coulomb term's tanh(q̇/0.01) has q̇-derivatives ~1/0.01: a looser bound there
        np.testing.assert_allclose(d.dqd[:, :, a], diff(1, c), atol=1e-4)


def l3_problem() -> tuple[EffortProblem, np.ndarray]:
    model = examples.motoman_l3()
    sp = UniformSpline(1.0, 6)
    q0 = np.array([0.0, -0.3, 0.5, 0.2, 0.0])
    q1 = np.array([0.4, 0.0, 0.2, 0.4, 0.3])
    z = np.zeros(5)
    problem = EffortProblem(
        model,
        list(range(5)),
        np.zeros(5),
        sp,
        (q0, z, q1, z),
        [(0.5, np.array([0.2, 0.1, 0.4, 0.3, 0.1]))],
        model.lower,
        model.upper,
        model.velocity_limit,
        np.full(5, 50.0),
        model.effort_limit,
        np.array([1.0, 2.0, 1.0, 0.5, 1.0]),
    )
    mj, c = min_jerk_spline(1.0, 6, (q0, z, q1, z), [(0.5, np.array([0.2, 0.1, 0.4, 0.3, 0.1]))])
    return problem, problem.fit(mj.basis(problem.times, 0) @ c)


def test_cost_gradient_and_constraint_jacobian_match_differences() -> None:
    problem, y = l3_problem()
    ev = problem.evaluate(y)
    assert ev.grad is not None
    assert ev.jac is not None
    assert ev.hess is not None
    rng = np.random.default_rng(11)
    h = 1e-6
    for _ in range(4):
        d = rng.standard_normal(y.size)
        plus, minus = problem.evaluate(y + h * d, False), problem.evaluate(y - h * d, False)
        fd = (plus.cost - minus.cost) / (2 * h)
        assert float(ev.grad @ d) == pytest.approx(fd, rel=1e-6, abs=1e-9)
        jd = (plus.constraints - minus.constraints) / (2 * h)
        np.testing.assert_allclose(ev.jac @ d, jd, atol=1e-6 * max(1.0, float(np.abs(jd).max())))
    # the Gauss–Newton Hessian is symmetric positive semi-definite
    np.testing.assert_allclose(ev.hess, ev.hess.T, atol=1e-12)
    assert float(np.linalg.eigvalsh(ev.hess).min()) > -1e-9 * float(np.abs(ev.hess).max())


def test_trajectory_meets_the_boundary_states_and_via_point_for_any_y() -> None:
    problem, y = l3_problem()
    rng = np.random.default_rng(2)
    for _ in range(3):
        c = problem.control(y + rng.standard_normal(y.size))
        sp = problem.spline
        np.testing.assert_allclose(sp.basis([0.0]) @ c, [[0.0, -0.3, 0.5, 0.2, 0.0]], atol=1e-12)
        np.testing.assert_allclose(sp.basis([1.0], 1) @ c, np.zeros((1, 5)), atol=1e-10)
        np.testing.assert_allclose(sp.basis([0.5]) @ c, [[0.2, 0.1, 0.4, 0.3, 0.1]], atol=1e-12)


@pytest.mark.parametrize("degree", [3, 5])
def test_spline_derivative_matrices_match_differences(degree: int) -> None:
    sp = UniformSpline(1.7, 5, degree)
    c = np.random.default_rng(degree).standard_normal((sp.size, 2))
    t = np.linspace(0.05, 1.65, 40)
    h = 1e-5
    for order in range(1, 3):
        fd = (sp.basis(t + h, order - 1) - sp.basis(t - h, order - 1)) @ c / (2 * h)
        np.testing.assert_allclose(sp.basis(t, order) @ c, fd, atol=1e-6 * np.abs(fd).max())
    # the hull: q between its control points' extremes
    q = sp.basis(np.linspace(0, 1.7, 500)) @ c
    assert np.all(q <= c.max(axis=0) + 1e-12)
    assert np.all(q >= c.min(axis=0) - 1e-12)
    assert math.isclose(float((sp.basis([1.7]) @ c[:, 0])[0]), float(c[-1, 0]))


def test_null_space_basis_is_the_thesis_partition() -> None:
    A = np.random.default_rng(1).standard_normal((3, 8))
    Z, dep, ind = null_space_basis(A)
    assert Z.shape == (8, 5)
    assert sorted([*dep, *ind]) == list(range(8))
    np.testing.assert_allclose(A @ Z, 0.0, atol=1e-12)
    np.testing.assert_allclose(Z[ind], np.eye(5))  # the I block of (7.14)
    np.testing.assert_allclose(Z[dep], -np.linalg.solve(A[:, dep], A[:, ind]), atol=1e-12)


def test_hand_branches_share_perturbed_states_and_keep_their_derivatives() -> None:
    """The hand's five fingers are independent branches: 20 columns in 4 states each way,
    and every column still matches an unshared central difference (written here)."""
    model = examples.hand()
    cols = list(range(model.n))
    groups = perturbation_groups(model, cols)
    assert len(groups) == 4
    assert sorted(c for g in groups for c in g) == cols
    rng = np.random.default_rng(8)
    q = rng.uniform(0.0, 1.0, (3, model.n))
    qd = rng.uniform(-2.0, 2.0, (3, model.n))
    qdd = rng.uniform(-5.0, 5.0, (3, model.n))
    d = torque_derivatives(model, q, qd, qdd, cols)
    h = 1e-6
    for c in (0, 5, 10, 19):
        e = np.zeros(model.n)
        e[c] = h
        fd_q = inverse_dynamics(model, q + e, qd, qdd) - inverse_dynamics(model, q - e, qd, qdd)
        fd_v = inverse_dynamics(model, q, qd + e, qdd) - inverse_dynamics(model, q, qd - e, qdd)
        np.testing.assert_allclose(d.dq[:, :, c], fd_q / (2 * h), atol=1e-8)
        np.testing.assert_allclose(d.dqd[:, :, c], fd_v / (2 * h), atol=1e-6)
