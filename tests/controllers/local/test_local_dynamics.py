"""Dynamics against independent oracles: M q̈ + h, the potential's gradient, Lagrange's
Coriolis term, power balance, forward∘inverse, energy conservation, closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from motiond.controllers.local import (
    Friction,
    Inertia,
    Joint,
    JointCharacteristics,
    JointLimits,
    KinematicModel,
    Placement,
    Wrench,
    bias_torques,
    coriolis_torques,
    external_joint_torques,
    forward_dynamics,
    forward_kinematics,
    gravity_torques,
    inverse_dynamics,
    kinetic_energy,
    mass_matrix,
    passive_torques,
    potential_energy,
    rk4_step,
    semi_implicit_euler_step,
    total_energy,
)
from motiond.controllers.local.examples import hand, luxo, motoman_l3, seven_dof_arm
from motiond.controllers.local.rnea_scalar import ScalarModel, mass_matrix_single

MODELS = {"luxo": luxo(), "l3": motoman_l3(), "hand": hand(), "arm7": seven_dof_arm()}
NAMES = sorted(MODELS)


def _state(model: KinematicModel, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return (
        rng.uniform(-1.2, 1.2, model.n),
        rng.uniform(-2, 2, model.n),
        rng.uniform(-3, 3, model.n),
    )


@pytest.mark.parametrize("name", NAMES)
def test_rnea_equals_mass_matrix_times_qdd_plus_bias(name: str) -> None:
    model = MODELS[name]
    for seed in range(4):
        q, qd, qdd = _state(model, seed)
        M = mass_matrix(model, q)
        assert np.allclose(M, M.T, atol=1e-15)
        assert np.linalg.eigvalsh(M).min() > 0
        h = inverse_dynamics(model, q, qd, np.zeros(model.n), passive=False)
        tau = inverse_dynamics(model, q, qd, qdd, passive=False)
        assert np.allclose(tau, M @ qdd + h, atol=1e-12)
        # the columns of M are RNEA with unit accelerations and no velocity/gravity
        for j in range(model.n):
            e = np.zeros(model.n)
            e[j] = 1.0
            col = inverse_dynamics(
                model, q, np.zeros(model.n), e, gravity=np.zeros(3), passive=False
            )
            assert np.allclose(col, M[:, j], atol=1e-12)


def _grad(f: object, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    assert callable(f)
    out = np.zeros_like(q)
    for j in range(len(q)):
        e = np.zeros_like(q)
        e[j] = h
        out[j] = (f(q + e) - f(q - e)) / (2 * h)
    return out


@pytest.mark.parametrize("name", NAMES)
def test_gravity_torques_are_the_gradient_of_potential_energy(name: str) -> None:
    model = MODELS[name]
    for seed in range(3):
        q, _, _ = _state(model, seed)
        grad = _grad(lambda x: potential_energy(model, x, springs=False), q)
        assert np.allclose(gravity_torques(model, q), grad, atol=1e-8)
        # with springs: the static holding torque is the full potential's gradient
        q_out = q * 3.0  # also outside the limits, so limit springs act
        hold = inverse_dynamics(model, q_out, np.zeros(model.n), np.zeros(model.n))
        assert np.allclose(hold, _grad(lambda x: potential_energy(model, x), q_out), atol=1e-7)


@pytest.mark.parametrize("name", NAMES)
def test_coriolis_term_matches_lagrange(name: str) -> None:
    # C(q, q̇) q̇ = Ṁ q̇ − ½ ∂(q̇ᵀ M q̇)/∂q
    model = MODELS[name]
    h = 1e-6
    for seed in range(3):
        q, qd, _ = _state(model, seed)
        Mdot = (mass_matrix(model, q + h * qd) - mass_matrix(model, q - h * qd)) / (2 * h)
        dT = _grad(lambda x, v=qd: kinetic_energy(model, x, v), q)
        assert np.allclose(coriolis_torques(model, q, qd), Mdot @ qd - dT, atol=1e-8)


@pytest.mark.parametrize("name", NAMES)
def test_power_balance(name: str) -> None:
    # dE/dt = τ·q̇ + (non-conservative passive torques)·q̇ along the motion the torque causes
    model = MODELS[name]
    h = 1e-6
    for seed in range(3):
        q, qd, _ = _state(model, seed)
        tau = np.random.default_rng(seed + 50).uniform(-0.5, 0.5, model.n)
        qdd = forward_dynamics(model, q, qd, tau)
        dE = (
            total_energy(model, q + h * qd, qd + h * qdd)
            - total_energy(model, q - h * qd, qd - h * qdd)
        ) / (2 * h)
        conservative = -(model.stiffness * (q - model.rest)) - model.limit_stiffness * (
            np.minimum(q - model.lower, 0) + np.maximum(q - model.upper, 0)
        )
        dissipative = passive_torques(model, q, qd) - conservative
        assert np.isclose(dE, (tau + dissipative) @ qd, rtol=1e-6, atol=1e-9)
        assert dissipative @ qd <= 0.0


@pytest.mark.parametrize("name", NAMES)
def test_forward_after_inverse_is_identity(name: str) -> None:
    model = MODELS[name]
    tip = model.frame_names[-1]
    wrench = [Wrench(tip, force=np.array([0.3, -0.2, -1.0]), moment=np.array([0.01, 0, 0.02]))]
    for seed in range(3):
        q, qd, qdd = _state(model, seed)
        tau = inverse_dynamics(model, q, qd, qdd, external=wrench)
        assert np.allclose(forward_dynamics(model, q, qd, tau, external=wrench), qdd, atol=1e-8)
        # the wrench enters as Jᵀw
        kin = forward_kinematics(model, q)
        plain = inverse_dynamics(model, q, qd, qdd)
        assert np.allclose(tau, plain - external_joint_torques(model, kin, wrench), atol=1e-12)
        local = [Wrench(tip, force=np.array([0.1, 0.2, 0.3]), local=True)]
        assert np.allclose(
            inverse_dynamics(model, q, qd, qdd, external=local),
            plain - external_joint_torques(model, kin, local),
            atol=1e-12,
        )


def test_payload_wrench_equals_payload_mass() -> None:
    model = luxo()
    q = model.q_from({"shoulder": -0.5, "elbow": 1.0, "head_tilt": 0.3})
    m = 0.05
    heavier = model.with_payload("head", Inertia(m))
    weight = [Wrench("head", force=m * model.gravity)]
    assert np.allclose(
        gravity_torques(heavier, q),
        inverse_dynamics(
            model, q, np.zeros(model.n), np.zeros(model.n), external=weight, passive=False
        ),
    )
    assert not np.allclose(gravity_torques(heavier, q), gravity_torques(model, q))


def _simulate(
    model: KinematicModel, step: object, q: np.ndarray, dt: float, steps: int
) -> list[float]:
    assert callable(step)
    qd = np.zeros(model.n)
    energies = [float(total_energy(model, q, qd))]
    for _ in range(steps):
        q, qd = step(model, q, qd, np.zeros(model.n), dt, passive=False)
        energies.append(float(total_energy(model, q, qd)))
    return energies


def _free_chain() -> KinematicModel:
    base = motoman_l3()
    return KinematicModel(
        [Joint(j.name, j.kind, j.placement, j.parent, inertia=j.inertia) for j in base.joints],
        name="free_l3",
    )


def test_rk4_conserves_energy_of_a_free_chain() -> None:
    model = _free_chain()
    q0 = np.array([0.3, -0.8, 1.2, 0.5, 0.2])
    E = _simulate(model, rk4_step, q0, 2e-3, 250)  # 0.5 s of a swinging 5R arm
    E_half = _simulate(model, rk4_step, q0, 1e-3, 500)
    scale = abs(float(potential_energy(model, q0))) + 1e-3
    drift = max(abs(e - E[0]) for e in E)
    drift_half = max(abs(e - E_half[0]) for e in E_half)
    assert drift < 1e-5 * scale
    # fourth order: halving dt cuts the energy error by ~16
    assert drift / drift_half > 10.0
    # and the motion is not trivial: the arm swings through a good part of its energy
    q, qd = q0, np.zeros(model.n)
    peak = 0.0
    for _ in range(250):
        q, qd = rk4_step(model, q, qd, np.zeros(model.n), 2e-3, passive=False)
        peak = max(peak, float(kinetic_energy(model, q, qd)))
    assert peak > 0.05 * scale


def test_semi_implicit_euler_is_first_order_and_bounded_on_a_pendulum() -> None:
    model = _free_chain()
    q0 = np.array([0.3, -0.8, 1.2, 0.5, 0.2])
    coarse = _simulate(model, semi_implicit_euler_step, q0, 1e-3, 250)
    fine = _simulate(model, semi_implicit_euler_step, q0, 5e-4, 500)
    e_coarse = max(abs(e - coarse[0]) for e in coarse)
    e_fine = max(abs(e - fine[0]) for e in fine)
    assert 1.5 < e_coarse / e_fine < 3.0  # first order
    # with a constant mass matrix the method is symplectic: no drift over many periods
    pendulum = KinematicModel(
        [
            Joint(
                "p", placement=Placement.general(axis=(0, 1, 0)), inertia=Inertia(0.3, (0.25, 0, 0))
            )
        ]
    )
    E = np.array(_simulate(pendulum, semi_implicit_euler_step, np.array([0.5]), 5e-3, 2000))
    err = np.abs(E - E[0])  # 10 s: about ten periods
    assert err[1000:].max() < 1.2 * err[:1000].max()
    assert err.max() < 0.01 * 0.3 * G * 0.25  # of the swing energy m·g·l


def test_rk4_accepts_a_state_feedback_torque() -> None:
    # a PD "servo" around q = 0 with damping: the arm settles; energy decreases monotonically
    model = _free_chain()
    q, qd = np.array([0.3, -0.8, 1.2, 0.5, 0.2]), np.zeros(5)

    def servo(qs: np.ndarray, vs: np.ndarray) -> np.ndarray:
        tau: np.ndarray = -0.05 * qs - 0.002 * vs
        return tau

    def energy(qs: np.ndarray, vs: np.ndarray) -> float:
        return float(kinetic_energy(model, qs, vs)) + 0.025 * float(qs @ qs)  # ½·k·q²

    last = energy(q, qd) + float(potential_energy(model, q))
    for _ in range(150):
        q, qd = rk4_step(model, q, qd, servo, 1e-3, passive=False)
        now = energy(q, qd) + float(potential_energy(model, q))
        assert now <= last + 1e-9
        last = now


G = 9.81


def test_single_pendulum_closed_form() -> None:
    # point mass m at l on a joint turning about world y; x → (cos q, 0, −sin q)
    m, ln = 0.3, 0.25
    model = KinematicModel(
        [Joint("p", placement=Placement.general(axis=(0, 1, 0)), inertia=Inertia(m, (ln, 0, 0)))]
    )
    for q, qd, qdd in [(0.3, 1.0, -2.0), (-1.2, 0.0, 0.5), (2.5, -3.0, 1.0)]:
        tau = inverse_dynamics(model, [q], [qd], [qdd])
        assert np.isclose(tau[0], m * ln * ln * qdd - m * G * ln * math.cos(q))
        assert np.isclose(mass_matrix(model, [q])[0, 0], m * ln * ln)
        assert np.isclose(float(potential_energy(model, [q])), -m * G * ln * math.sin(q))
    # a uniform rod (box of length l) about its end: I = m l²/3
    rod = KinematicModel(
        [
            Joint(
                "p",
                placement=Placement.general(axis=(0, 1, 0)),
                inertia=Inertia.box(m, (ln, 0, 0), (ln / 2, 0, 0)),
            )
        ]
    )
    assert np.isclose(mass_matrix(rod, [0.4])[0, 0], m * ln * ln / 3)
    # small oscillations hanging down (q = π/2): period 2π√(l/g) of the point pendulum
    x, v, dt = np.array([math.pi / 2 + 0.01]), np.zeros(1), 5e-3
    crossings: list[float] = []
    prev = x[0] - math.pi / 2
    for k in range(500):
        x, v = rk4_step(model, x, v, np.zeros(1), dt)
        now = x[0] - math.pi / 2
        if prev > 0 >= now:
            crossings.append((k + 1) * dt - dt * now / (now - prev))
        prev = now
    period = crossings[1] - crossings[0]
    assert np.isclose(period, 2 * math.pi * math.sqrt(ln / G), rtol=1e-3)


def test_two_link_planar_arm_closed_form() -> None:
    m1, m2, l1, lc1, lc2 = 0.5, 0.3, 0.2, 0.1, 0.08
    I1, I2 = 0.002, 0.001
    model = KinematicModel(
        [
            Joint("s", inertia=Inertia(m1, (lc1, 0, 0), np.diag([0.001, 0.001, I1]))),
            Joint(
                "e",
                placement=Placement.general((l1, 0, 0)),
                parent="s",
                inertia=Inertia(m2, (lc2, 0, 0), np.diag([0.0005, 0.0007, I2])),
            ),
        ],
        gravity=(0.0, -G, 0.0),  # the arm moves in a vertical xy-plane
    )
    rng = np.random.default_rng(2)
    for _ in range(5):
        q, qd, qdd = rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2)
        c1, c2, c12, s2 = math.cos(q[0]), math.cos(q[1]), math.cos(q[0] + q[1]), math.sin(q[1])
        M = np.array(
            [
                [
                    m1 * lc1**2 + I1 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + I2,
                    m2 * (lc2**2 + l1 * lc2 * c2) + I2,
                ],
                [m2 * (lc2**2 + l1 * lc2 * c2) + I2, m2 * lc2**2 + I2],
            ]
        )
        hc = m2 * l1 * lc2 * s2
        C = np.array([-hc * (2 * qd[0] * qd[1] + qd[1] ** 2), hc * qd[0] ** 2])
        g = np.array([(m1 * lc1 + m2 * l1) * G * c1 + m2 * lc2 * G * c12, m2 * lc2 * G * c12])
        assert np.allclose(mass_matrix(model, q), M)
        assert np.allclose(coriolis_torques(model, q, qd), C)
        assert np.allclose(gravity_torques(model, q), g)
        assert np.allclose(inverse_dynamics(model, q, qd, qdd), M @ qdd + C + g)


def test_passive_torques_closed_form() -> None:
    joint = Joint(
        "j",
        limits=JointLimits(-0.5, 0.5),
        characteristics=JointCharacteristics(
            stiffness=2.0, rest=0.1, damping=0.3, limit_stiffness=50.0, limit_damping=4.0
        ),
        friction=Friction(coulomb=0.2, viscous=0.05, velocity_scale=0.01),
    )
    model = KinematicModel([joint])
    for q, qd in [(0.2, 1.0), (0.7, -0.5), (-0.9, 0.02), (0.0, 0.0)]:
        limit = 0.0
        if q > 0.5:
            limit = 50.0 * (q - 0.5) + 4.0 * qd
        elif q < -0.5:
            limit = 50.0 * (q + 0.5) + 4.0 * qd
        expected = -2.0 * (q - 0.1) - 0.3 * qd - limit - 0.2 * math.tanh(qd / 0.01) - 0.05 * qd
        assert np.isclose(passive_torques(model, [q], [qd])[0], expected)
    # an actuator must overcome them: RNEA with passive = rigid − passive
    qa, qda, qdda = np.array([0.7]), np.array([-0.5]), np.array([1.0])
    assert np.allclose(
        inverse_dynamics(model, qa, qda, qdda),
        inverse_dynamics(model, qa, qda, qdda, passive=False) - passive_torques(model, qa, qda),
    )


@pytest.mark.parametrize("name", NAMES)
def test_batch_forms_equal_one_by_one(name: str) -> None:
    model = MODELS[name]
    rng = np.random.default_rng(9)
    Q, QD, QDD = (rng.uniform(-1, 1, (6, model.n)) for _ in range(3))
    tau = inverse_dynamics(model, Q, QD, QDD)
    M = mass_matrix(model, Q)
    acc = forward_dynamics(model, Q, QD, tau)
    b = bias_torques(model, Q, QD)
    E = total_energy(model, Q, QD)
    assert tau.shape == (6, model.n)
    assert M.shape == (6, model.n, model.n)
    assert E.shape == (6,)
    w = [Wrench(model.frame_names[-1], force=np.array([0.0, 0.0, -0.5]))]
    tw = inverse_dynamics(model, Q, QD, QDD, external=w)
    for i in range(6):
        assert np.allclose(tau[i], inverse_dynamics(model, Q[i], QD[i], QDD[i]))
        assert np.allclose(M[i], mass_matrix(model, Q[i]))
        assert np.allclose(acc[i], QDD[i], atol=1e-8)
        assert np.allclose(b[i], bias_torques(model, Q[i], QD[i]))
        assert np.isclose(E[i], total_energy(model, Q[i], QD[i]))
        assert np.allclose(tw[i], inverse_dynamics(model, Q[i], QD[i], QDD[i], external=w))
    q1, v1 = rk4_step(model, Q, QD, tau, 1e-3)
    q2, v2 = rk4_step(model, Q[2], QD[2], tau[2], 1e-3)
    assert np.allclose(q1[2], q2)
    assert np.allclose(v1[2], v2)


@pytest.mark.parametrize("name", NAMES)
def test_scalar_and_vectorised_rnea_agree(name: str) -> None:
    # a single state runs the plain-float recursion, a batch of one the vectorised one
    model = MODELS[name]
    for seed in range(3):
        q, qd, qdd = _state(model, seed)
        single = inverse_dynamics(model, q, qd, qdd)
        batch = inverse_dynamics(model, q[None], qd[None], qdd[None])[0]
        assert np.allclose(single, batch, atol=1e-13)
        g = np.array([0.3, -1.0, 2.0])
        assert np.allclose(
            inverse_dynamics(model, q, qd, qdd, gravity=g),
            inverse_dynamics(model, q[None], qd[None], qdd[None], gravity=g)[0],
            atol=1e-13,
        )


@pytest.mark.parametrize("name", NAMES)
def test_composite_rigid_body_mass_matrix_agrees(name: str) -> None:
    # two independent constructions of M: COM Jacobians (vectorised) and CRBA (body frames)
    model = MODELS[name]
    sm = ScalarModel(model)
    for seed in range(3):
        q, _, _ = _state(model, seed)
        assert np.allclose(
            np.array(mass_matrix_single(sm, q.tolist())),
            mass_matrix(model, q[None])[0],
            atol=1e-14,
        )


def test_hand_dynamics_equal_separate_finger_chains() -> None:
    # the palm is fixed: each finger's block of M and its torques are those of the finger alone
    tree = hand()
    rng = np.random.default_rng(12)
    q, qd, qdd = (rng.uniform(-1, 1, tree.n) for _ in range(3))
    palm = tree.frame_offset[tree.frame_index("palm")]
    M = mass_matrix(tree, q)
    tau = inverse_dynamics(tree, q, qd, qdd)
    for f, finger in enumerate(("little", "ring", "middle", "index", "thumb")):
        joints = [j for j in tree.joints if j.name.startswith(finger)]
        first = joints[0]
        alone = KinematicModel(
            [
                Joint(
                    first.name,
                    first.kind,
                    Placement.from_transform(palm @ first.placement.before),
                    limits=first.limits,
                    inertia=first.inertia,
                    characteristics=first.characteristics,
                    friction=first.friction,
                ),
                *joints[1:],
            ]
        )
        s = slice(4 * f, 4 * f + 4)
        assert np.allclose(M[s, s], mass_matrix(alone, q[s]), atol=1e-15)
        assert np.allclose(np.delete(M[s], np.s_[4 * f : 4 * f + 4], axis=1), 0.0)
        assert np.allclose(tau[s], inverse_dynamics(alone, q[s], qd[s], qdd[s]), atol=1e-14)


@pytest.mark.parametrize("name", NAMES)
def test_dense_and_sparse_mass_matrix_forms_agree(name: str) -> None:
    # the model picks one form by its sparsity; both must give the same M (single and batch)
    from motiond.controllers.local.mass_matrix import _mass_matrix_dense, _mass_matrix_sparse

    model = MODELS[name]
    Q = np.random.default_rng(21).uniform(-1, 1, (3, model.n))
    for q in (Q, Q[0]):
        kin = forward_kinematics(model, q)
        assert np.allclose(
            _mass_matrix_dense(model, q, kin), _mass_matrix_sparse(model, q, kin), atol=1e-14
        )
    assert MODELS["hand"].sparse_mass_matrix
    assert not MODELS["l3"].sparse_mass_matrix


def test_locked_joints_stay_still_and_the_rest_moves_as_the_reduced_model() -> None:
    # Luxo on a desk: the virtual base translations held; the arm falls as the 4R arm alone
    model = luxo()
    q = model.q_from({"base_x": 0.1, "base_z": 0.02, "shoulder": -0.5, "elbow": 1.0})
    qd = model.q_from({"shoulder": 0.3, "head_tilt": -0.2})
    locked = ("base_x", "base_y", "base_z")
    qdd = forward_dynamics(model, q, qd, np.zeros(model.n), locked=locked)
    assert np.all(qdd[:3] == 0.0)
    arm = KinematicModel(
        [
            Joint(
                j.name,
                j.kind,
                j.placement
                if j.name != "base_yaw"
                else Placement.from_transform(
                    np.array([[1, 0, 0, 0.1], [0, 1, 0, 0.0], [0, 0, 1, 0.02], [0, 0, 0, 1.0]])
                    @ j.placement.before
                ),
                None if j.name == "base_yaw" else j.parent,
                j.offset,
                j.limits,
                j.inertia,
                j.characteristics,
                j.friction,
            )
            for j in model.joints[3:]
        ],
        model.extra_frames,
    )
    expected = forward_dynamics(arm, q[3:], qd[3:], np.zeros(4))
    assert np.allclose(qdd[3:], expected)
    q1, qd1 = semi_implicit_euler_step(model, q, qd, np.zeros(model.n), 1e-3, locked=locked)
    assert np.array_equal(q1[:3], q[:3])
    assert not np.allclose(q1[3:], q[3:])
    assert np.all(qd1[:3] == 0.0)
