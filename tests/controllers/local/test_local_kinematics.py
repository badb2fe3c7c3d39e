"""Forward kinematics and Jacobians: the Motoman L-3 closed form (§10.3), the three placement
forms giving one model, finite-difference Jacobians, trees vs separate chains, batches."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from motiond.controllers.local import (
    Frame,
    Inertia,
    Joint,
    JointKind,
    KinematicModel,
    ModelError,
    Placement,
    forward_kinematics,
    frame_jacobian,
    frame_pose,
    frame_poses,
    mass_matrix,
)
from motiond.controllers.local.examples import hand, luxo, motoman_l3, seven_dof_arm
from motiond.controllers.local.frames import inverse_transform, rotation_x, translation, vee

DEG = math.pi / 180
L1, L2 = 0.12, 0.10
joint_angles = arrays(np.float64, 5, elements=st.floats(-math.pi, math.pi))


@given(joint_angles)
def test_motoman_l3_matches_the_closed_form(q: np.ndarray) -> None:
    model = motoman_l3(L1, L2)
    T = frame_pose(model, forward_kinematics(model, q), "j5")
    t1, t2, t3, t4, t5 = q
    c1, s1 = math.cos(t1), math.sin(t1)
    c234, s234 = math.cos(t2 + t3 + t4), math.sin(t2 + t3 + t4)
    c5, s5 = math.cos(t5), math.sin(t5)
    reach = L1 * math.cos(t2) + L2 * math.cos(t2 + t3)
    expected = np.array(
        [
            [c1 * c234 * c5 - s1 * s5, -c1 * c234 * s5 - s1 * c5, c1 * s234, c1 * reach],
            [s1 * c234 * c5 + c1 * s5, -s1 * c234 * s5 + c1 * c5, s1 * s234, s1 * reach],
            [-s234 * c5, s234 * s5, c234, -L1 * math.sin(t2) - L2 * math.sin(t2 + t3)],
            [0, 0, 0, 1],
        ]
    )
    assert np.allclose(T, expected, atol=1e-12)


def _l3_in(form: str) -> KinematicModel:
    """The L-3 written as modified DH, standard DH, or general placements (same inertias)."""
    mod = motoman_l3(L1, L2)
    mod_rows = [(0, 0), (0, -90 * DEG), (L1, 0), (L2, 0), (0, 90 * DEG)]  # (a_{i-1}, α_{i-1})
    joints = []
    for i, base in enumerate(mod.joints):
        if form == "modified":
            placement = base.placement
            inertia = base.inertia
        elif form == "general":
            a, alpha = mod_rows[i]
            placement = Placement.general((a, 0, 0), rotation_x(alpha))
            inertia = base.inertia
        else:  # standard DH: link i carries (a_i, α_i) = the next modified row's
            a, alpha = mod_rows[i + 1] if i + 1 < len(mod_rows) else (0.0, 0.0)
            placement = Placement.dh(a, alpha, 0.0, 0.0)
            # the standard link frame i = modified frame i · Tx(a_i) Rx(α_i)
            std_T_mod = inverse_transform(placement.after)
            inertia = base.inertia.transformed(std_T_mod)
        joints.append(Joint(base.name, base.kind, placement, base.parent, inertia=inertia))
    return KinematicModel(joints, [Frame("tip", "j5")], name=form)


@settings(max_examples=40)
@given(joint_angles)
def test_three_placement_forms_give_one_model(q: np.ndarray) -> None:
    models = {form: _l3_in(form) for form in ("modified", "standard", "general")}
    kins = {form: forward_kinematics(m, q) for form, m in models.items()}
    tip = {form: frame_pose(models[form], kins[form], "tip") for form in models}
    assert np.allclose(tip["modified"], tip["standard"], atol=1e-12)
    assert np.allclose(tip["modified"], tip["general"], atol=1e-12)
    # every joint frame agrees between modified DH and general placements
    assert np.allclose(
        frame_poses(models["modified"], kins["modified"]),
        frame_poses(models["general"], kins["general"]),
        atol=1e-12,
    )
    # the joint axes and origins (the joint frames) agree for all three
    for form in ("standard", "general"):
        assert np.allclose(kins[form].axes, kins["modified"].axes, atol=1e-12)
        J = frame_jacobian(models[form], kins[form], "tip")
        assert np.allclose(J, frame_jacobian(models["modified"], kins["modified"], "tip"))
        assert np.allclose(mass_matrix(models[form], q), mass_matrix(models["modified"], q))


def _fd_jacobian(model: KinematicModel, q: np.ndarray, frame: str, local: bool) -> np.ndarray:
    h = 1e-6
    T0 = frame_pose(model, forward_kinematics(model, q), frame)
    J = np.zeros((6, model.n))
    for j in range(model.n):
        e = np.zeros(model.n)
        e[j] = h
        Tp = frame_pose(model, forward_kinematics(model, q + e), frame)
        Tm = frame_pose(model, forward_kinematics(model, q - e), frame)
        dT = (Tp - Tm) / (2 * h)
        v, W = dT[:3, 3], dT[:3, :3] @ T0[:3, :3].T
        if local:
            v, W = T0[:3, :3].T @ v, T0[:3, :3].T @ W @ T0[:3, :3]
        J[:3, j], J[3:, j] = v, vee(W)
    return J


MODELS = {"luxo": luxo(), "l3": motoman_l3(), "hand": hand(), "arm7": seven_dof_arm()}


@pytest.mark.parametrize("name", sorted(MODELS))
@pytest.mark.parametrize("local", [False, True])
def test_jacobians_match_finite_differences(name: str, local: bool) -> None:
    model = MODELS[name]
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = rng.uniform(-1.5, 1.5, model.n)
        kin = forward_kinematics(model, q)
        for frame in model.frame_names:
            J = frame_jacobian(model, kin, frame, local=local)
            assert np.allclose(J, _fd_jacobian(model, q, frame, local), atol=1e-7), frame


def test_luxo_virtual_translations_move_the_base() -> None:
    model = luxo()
    q = model.q_from({"base_x": 0.1, "base_y": -0.2, "base_z": 0.05, "base_yaw": 0.3})
    T = frame_pose(model, forward_kinematics(model, q), "base_yaw")
    # thesis §10.4: 0T1 = [Rz(θ1) | (p1x, p1y, p1z)] (plus the 0.03 m base height d1)
    assert np.allclose(T[:3, 3], [0.1, -0.2, 0.08])
    assert np.allclose(
        T[:3, :3],
        np.array(
            [[math.cos(0.3), -math.sin(0.3), 0], [math.sin(0.3), math.cos(0.3), 0], [0, 0, 1]]
        ),
    )
    assert list(model.actuated) == [False, False, False, True, True, True, True]


def test_hand_tree_matches_separate_finger_chains() -> None:
    tree = hand()
    rng = np.random.default_rng(3)
    q = rng.uniform(-1, 1, tree.n)
    kin = forward_kinematics(tree, q)
    palm = frame_pose(tree, kin, "palm")
    for f, finger in enumerate(("little", "ring", "middle", "index", "thumb")):
        joints = [j for j in tree.joints if j.name.startswith(finger)]
        first = joints[0]
        # the finger alone, its first placement composed with the palm's
        alone = [
            Joint(first.name, first.kind, Placement.from_transform(palm @ first.placement.before)),
            *joints[1:],
        ]
        chain = KinematicModel(alone, [f for f in tree.extra_frames if f.name == f"{finger}_tip"])
        qf = q[4 * f : 4 * f + 4]
        ck = forward_kinematics(chain, qf)
        tip = f"{finger}_tip"
        assert np.allclose(frame_pose(chain, ck, tip), frame_pose(tree, kin, tip))
        Jtree = frame_jacobian(tree, kin, tip)
        assert np.allclose(Jtree[:, 4 * f : 4 * f + 4], frame_jacobian(chain, ck, tip))
        others = np.delete(Jtree, np.s_[4 * f : 4 * f + 4], axis=1)
        assert np.all(others == 0.0)


def test_hand_thumb_placement_is_the_thesis_matrix() -> None:
    model = hand()
    q = model.q_from({"thumb_1": 0.4})
    kin = forward_kinematics(model, q)
    T = inverse_transform(frame_pose(model, kin, "palm")) @ frame_pose(model, kin, "thumb_1")
    c, s = math.cos(0.4), math.sin(0.4)
    assert np.allclose(T[:3, :3], np.array([[0, 0, -1], [s, c, 0], [c, -s, 0]]))  # 0T1(D5) of §10.6


def test_batch_forward_kinematics_equals_one_by_one() -> None:
    model = hand()
    rng = np.random.default_rng(5)
    Q = rng.uniform(-1, 1, (7, model.n))
    batch = frame_poses(model, forward_kinematics(model, Q))
    kin_b = forward_kinematics(model, Q)
    for i in range(len(Q)):
        kin = forward_kinematics(model, Q[i])
        assert np.allclose(batch[i], frame_poses(model, kin))
        assert np.allclose(
            frame_jacobian(model, kin_b, "thumb_tip")[i], frame_jacobian(model, kin, "thumb_tip")
        )


def test_fixed_joint_is_welded_to_its_parent() -> None:
    # a fixed joint in the middle of a chain: same poses as composing the placement by hand
    j1 = Joint(
        "a",
        JointKind.REVOLUTE,
        Placement.general((0, 0, 0.1)),
        inertia=Inertia.box(1, (0.1, 0.1, 0.1)),
    )
    bracket = Joint(
        "bracket",
        JointKind.FIXED,
        Placement.general((0.2, 0, 0), rotation_x(0.5)),
        parent="a",
        inertia=Inertia.box(0.5, (0.05, 0.05, 0.05), (0.01, 0, 0)),
    )
    j2 = Joint("b", JointKind.PRISMATIC, Placement.general((0, 0.1, 0)), parent="bracket")
    welded = KinematicModel([j1, bracket, j2])
    assert welded.dof_names == ("a", "b")
    composed = KinematicModel(
        [
            Joint(
                "a",
                JointKind.REVOLUTE,
                Placement.general((0, 0, 0.1)),
                inertia=Inertia.combined(
                    [
                        Inertia.box(1, (0.1, 0.1, 0.1)),
                        Inertia.box(0.5, (0.05, 0.05, 0.05), (0.01, 0, 0)).transformed(
                            translation(0.2)
                            @ np.block(
                                [
                                    [rotation_x(0.5), np.zeros((3, 1))],
                                    [np.zeros((1, 3)), np.ones((1, 1))],
                                ]
                            )
                        ),
                    ]
                ),
            ),
            Joint(
                "b",
                JointKind.PRISMATIC,
                Placement.from_transform(
                    translation(0.2)
                    @ np.block(
                        [[rotation_x(0.5), np.zeros((3, 1))], [np.zeros((1, 3)), np.ones((1, 1))]]
                    )
                    @ translation(0, 0.1, 0)
                ),
                parent="a",
            ),
        ]
    )
    q = np.array([0.7, 0.03])
    kw, kc = forward_kinematics(welded, q), forward_kinematics(composed, q)
    assert np.allclose(frame_pose(welded, kw, "b"), frame_pose(composed, kc, "b"))
    assert np.allclose(mass_matrix(welded, q), mass_matrix(composed, q))


def test_model_errors_name_the_joint() -> None:
    with pytest.raises(ModelError, match=r"'x'.*parent 'nope'"):
        KinematicModel([Joint("x", parent="nope")])
    with pytest.raises(ModelError, match="cycle"):
        KinematicModel([Joint("a", parent="b"), Joint("b", parent="a")])
    with pytest.raises(ModelError, match="twice"):
        KinematicModel([Joint("a"), Joint("a")])
    with pytest.raises(ModelError, match=r"no frame 'tipp'.*frames: base"):
        motoman_l3().frame_index("tipp")
    with pytest.raises(ValueError, match="5 values"):
        forward_kinematics(motoman_l3(), np.zeros(4))
