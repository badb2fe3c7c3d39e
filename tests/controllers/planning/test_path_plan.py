"""Potential-field paths end to end: TRILHA's planar path (clearance, length against an
independent Dijkstra on the grid, timing, the long axis) and the L-3 arm around its desk and
block (the joint trajectory's FK by an independent modified-DH chain follows the path, every
link clears every obstacle, the limits hold), and the refusals."""

from __future__ import annotations

import heapq
import math
from pathlib import Path

import numpy as np
import pytest

from motiond.controllers.config_source import load_yaml_text, parse_quantity
from motiond.controllers.local import (
    KinematicModel,
    forward_kinematics,
    frame_poses,
    load_kinematics,
)
from motiond.controllers.motion.base import JointLimits, Motion, MotionError
from motiond.controllers.planning.graph_search import shortest_path
from motiond.controllers.planning.obstacles import (
    Box,
    HalfSpace,
    Obstacle,
    Sphere,
    parse_obstacles,
    point_margins,
)
from motiond.controllers.planning.path_plan import PathOptions, PlannedPath, plan_path
from motiond.controllers.planning.point_path import PointPlan
from motiond.controllers.planning.scenes import Scene, plan_scene, trilha

CONFIGS = Path(__file__).resolve().parents[3] / "configs"
ARM = (CONFIGS / "arm.yaml").read_text()
ARM_JOINTS = ("waist", "shoulder", "elbow", "wrist_pitch", "wrist_roll")
MOVED = ARM_JOINTS[:4]  # the wrist roll turns about the tool's own axis: it stays
HOME = np.radians([0.0, -80.0, 80.0, 40.0, 0.0, 0.0])
READY = np.radians([0.0, -20.0, 60.0, -30.0, 0.0, 0.0])
RAISED = np.radians([0.0, -45.0, 70.0, 0.0, 0.0, 0.0])  # the tool at [0.201, 0, 0.147] m
BEYOND_THE_BLOCK = (0.13, -0.18, 0.10)  # behind the block as seen from the arm's front


ArmFixture = tuple[KinematicModel, tuple[Obstacle, ...]]

# ------------------------------------------------------------------------------ oracles


def _dijkstra_length(free: np.ndarray, start: tuple[int, ...], goal: tuple[int, ...]) -> float:
    """The shortest 8-/26-connected path over ``free`` cells, in cell units (heapq)."""
    d = free.ndim
    offsets = [
        o for o in np.ndindex(*([3] * d)) if any(x != 1 for x in o)
    ]  # every neighbour but self
    steps = [(tuple(x - 1 for x in o), math.sqrt(sum((x - 1) ** 2 for x in o))) for o in offsets]
    best = {start: 0.0}
    heap = [(0.0, start)]
    while heap:
        dist, cell = heapq.heappop(heap)
        if cell == goal:
            return dist
        if dist > best[cell]:
            continue
        for off, length in steps:
            nb = tuple(c + o for c, o in zip(cell, off, strict=True))
            if all(0 <= x < n for x, n in zip(nb, free.shape, strict=True)) and free[nb]:
                nd = dist + length
                if nd < best.get(nb, math.inf):
                    best[nb] = nd
                    heapq.heappush(heap, (nd, nb))
    return math.inf


def _dh(alpha: float, a: float, theta: float, d: float) -> np.ndarray:
    """Craig's modified DH link transform RotX(α)·TransX(a)·RotZ(θ)·TransZ(d)."""
    ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    return np.array(
        [
            [ct, -st, 0.0, a],
            [st * ca, ct * ca, -sa, -sa * d],
            [st * sa, ct * sa, ca, ca * d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _arm_points(q: np.ndarray) -> dict[str, np.ndarray]:
    """Origins of the L-3's frames by the thesis' modified DH table (§10.3, arm.yaml's
    numbers), written out independently of the model: waist, elbow, wrist, gripper, tool."""
    h = math.pi / 2
    T = _dh(0.0, 0.0, q[0], 0.05)
    waist = T[:3, 3].copy()
    T = T @ _dh(-h, 0.0, q[1], 0.0)
    T = T @ _dh(0.0, 0.12, q[2], 0.0)
    elbow = T[:3, 3].copy()
    T = T @ _dh(0.0, 0.10, q[3], 0.0)
    wrist = T[:3, 3].copy()
    T = T @ _dh(h, 0.0, q[4], 0.0)
    gripper = (T @ np.array([0.0, 0.0, 0.03, 1.0]))[:3]
    tool = (T @ np.array([0.0, 0.0, 0.06, 1.0]))[:3]
    return {"waist": waist, "elbow": elbow, "wrist": wrist, "gripper": gripper, "tool": tool}


def _arm_limits() -> JointLimits:
    """The daemon's soft limits of the arm: each joint's range less its margin, its rates."""
    doc = load_yaml_text(ARM, "arm.yaml")
    names, lo, hi, vel, acc = [], [], [], [], []
    for name in ARM_JOINTS:
        j = doc.data["joints"][name]
        margin = parse_quantity(j["margin"], "angle")
        lim = j["limits"]
        names.append(name)
        lo.append(parse_quantity(lim["min"], "angle") + margin)
        hi.append(parse_quantity(lim["max"], "angle") - margin)
        vel.append(parse_quantity(lim["velocity"], "angular_velocity"))
        acc.append(parse_quantity(lim["acceleration"], "angular_acceleration"))
    return JointLimits.build(names, lo, hi, vel, acc)


# ------------------------------------------------------------------------------ fixtures


@pytest.fixture(scope="module")
def scene() -> Scene:
    return trilha()


@pytest.fixture(scope="module")
def trilha_plan(scene: Scene) -> PointPlan:
    return plan_scene(scene)


@pytest.fixture(scope="module")
def arm() -> ArmFixture:
    doc = load_yaml_text(ARM, "arm.yaml")
    return load_kinematics(doc, name="arm"), parse_obstacles(doc)


@pytest.fixture(scope="module")
def arm_plan(arm: ArmFixture) -> PlannedPath:
    model, obstacles = arm
    return plan_path(model, "tool", RAISED, BEYOND_THE_BLOCK, obstacles, limits=_arm_limits())


# ------------------------------------------------------------------------------ TRILHA


def test_trilha_keeps_its_clearance_everywhere(scene: Scene, trilha_plan: PointPlan) -> None:
    timed = trilha_plan.timed
    t = np.linspace(0.0, timed.duration, 20001)
    p = timed.sample(t)[0]
    gap = float(np.max(np.linalg.norm(np.diff(p, axis=0), axis=1)))
    margins = point_margins(scene.obstacles, p, scene.body_radius)
    assert float(margins.min()) >= 0.5 * gap  # clear between the samples too (1-Lipschitz)
    assert np.all(np.abs(p[:, 2] - scene.grid.origin[2]) < 1e-12)  # in the plane
    assert p[0] == pytest.approx(scene.start, abs=1e-9)
    assert p[-1] == pytest.approx(scene.goal, abs=1e-9)


def test_trilha_is_within_1_3_of_the_grids_shortest_path(
    scene: Scene, trilha_plan: PointPlan
) -> None:
    s = trilha_plan.search
    cells = _dijkstra_length(s.free, s.start_cell, s.goal_cell) * scene.grid.spacing
    ends = float(np.linalg.norm(scene.start - scene.grid.point(s.start_cell))) + float(
        np.linalg.norm(scene.goal - scene.grid.point(s.goal_cell))
    )
    shortest = cells + ends
    length = trilha_plan.timed.path.length
    assert length <= 1.3 * shortest
    assert length >= float(np.linalg.norm(scene.goal - scene.start))  # no shortcut through walls
    # the library's Dijkstra with α = 0 is that same shortest path
    _, cost = shortest_path(s.free, s.start_cell, s.goal_cell, spacing=scene.grid.spacing, alpha=0)
    assert cost == pytest.approx(cells, rel=1e-12)


def test_trilha_is_timed_within_its_limits_and_rests_at_both_ends(
    scene: Scene, trilha_plan: PointPlan
) -> None:
    timed = trilha_plan.timed
    t = np.linspace(0.0, timed.duration, 40001)
    p, v, a = timed.sample(t)
    dt = float(t[1] - t[0])
    assert v[1:-1] == pytest.approx(np.gradient(p, dt, axis=0)[1:-1], abs=2e-4)
    assert float(np.max(np.linalg.norm(v, axis=1))) <= scene.max_speed * (1 + 1e-6)
    assert float(np.max(np.linalg.norm(a, axis=1))) <= scene.max_acceleration * (1 + 1e-3)
    assert np.linalg.norm(v[0]) == 0.0
    assert np.linalg.norm(v[-1]) == pytest.approx(0.0, abs=1e-12)
    # one limit is reached: the duration is the shortest the limits allow
    peak_v = float(np.max(np.linalg.norm(v, axis=1))) / scene.max_speed
    peak_a = float(np.max(np.linalg.norm(a, axis=1))) / scene.max_acceleration
    assert max(peak_v, peak_a) > 0.98


def test_trilhas_body_keeps_its_long_axis_along_the_path(trilha_plan: PointPlan) -> None:
    timed = trilha_plan.timed
    for t in np.linspace(0.05, 0.95, 19) * timed.duration:
        T = timed.pose(float(t))
        v = timed.sample(np.array([t]))[1][0]
        assert T[:3, 0] == pytest.approx(v / np.linalg.norm(v), abs=1e-6)
        assert T[:3, 2] == pytest.approx([0.0, 0.0, 1.0], abs=1e-9)  # upright in the plane
        assert T[:3, :3].T @ T[:3, :3] == pytest.approx(np.eye(3), abs=1e-12)


def test_the_higher_potential_of_the_pillar_keeps_the_path_further_away(scene: Scene) -> None:
    """α weighs the potential: with α = 0 the path hugs the pillar's clearance; the default
    α keeps it further (the ch. 8 behaviour the per-obstacle potential is for)."""
    from motiond.controllers.planning.point_path import plan_point_path

    def pillar_gap(alpha: float) -> float:
        plan = plan_point_path(
            scene.grid, scene.obstacles, scene.start, scene.goal, radius=scene.body_radius,
            alpha=alpha, max_speed=scene.max_speed, blend=0.1, step=0.005,
        )  # fmt: skip
        p = plan.timed.path.position(np.linspace(0, plan.timed.path.length, 4001))
        return float(np.min(scene.obstacles[2].distance(p)))

    assert pillar_gap(20.0) > pillar_gap(0.0) + 0.005


# ------------------------------------------------------------------------------ the arm


def test_the_arm_plan_is_a_motion_of_the_joints_that_move_the_tool(arm_plan: PlannedPath) -> None:
    assert isinstance(arm_plan, Motion)
    assert arm_plan.joint_names == MOVED
    t = np.linspace(-0.5, arm_plan.duration + 0.5, 77)
    grid = arm_plan.sample_grid(t)
    for k, tk in enumerate(t):
        one = arm_plan.sample(float(tk))
        for a, b in zip(one, grid, strict=True):
            assert a == pytest.approx(b[k], abs=1e-12)
    assert arm_plan.sample(-1.0)[0] == pytest.approx(RAISED[:4], abs=1e-12)
    assert not arm_plan.done(0.5 * arm_plan.duration)
    assert arm_plan.done(arm_plan.duration)


def test_the_arm_plans_fk_follows_its_path_to_the_goal(arm_plan: PlannedPath) -> None:
    t = np.linspace(0.0, arm_plan.duration, 3001)
    Q = arm_plan.sample_grid(t)[0]
    tool = np.array([_arm_points(np.append(q, [0.0, 0.0]))["tool"] for q in Q])
    wanted = arm_plan.timed.sample(t)[0]
    assert float(np.max(np.linalg.norm(tool - wanted, axis=1))) <= 1e-3
    assert tool[0] == pytest.approx(_arm_points(RAISED)["tool"], abs=1e-9)
    assert tool[-1] == pytest.approx(BEYOND_THE_BLOCK, abs=1e-5)
    # it does go around: the first search's path let the forearm into the block's clearance,
    # so the frame was kept further away and the path is longer than the straight line
    assert arm_plan.report.repairs >= 1
    assert arm_plan.report.length > 1.1 * float(np.linalg.norm(tool[-1] - tool[0]))


def _arm_model_and_obstacles() -> ArmFixture:
    doc = load_yaml_text(ARM, "arm.yaml")
    return load_kinematics(doc, name="arm"), parse_obstacles(doc)


def test_every_link_of_the_arm_clears_every_obstacle_all_the_way(arm_plan: PlannedPath) -> None:
    _, obstacles = _arm_model_and_obstacles()
    t = np.linspace(0.0, arm_plan.duration, 4001)
    Q = arm_plan.sample_grid(t)[0]
    pts = [_arm_points(np.append(q, [0.0, 0.0])) for q in Q]
    links = [("waist", "elbow"), ("elbow", "wrist"), ("wrist", "gripper"), ("wrist", "tool")]
    u = np.linspace(0.0, 1.0, 41)[:, None]
    worst = math.inf
    travel = 0.0
    for i, p in enumerate(pts):
        for a, b in links:
            seg = p[a] + u * (p[b] - p[a])  # points every ≤ 3 mm along the link
            worst = min(worst, float(np.min(point_margins(obstacles, seg, 0.015))))
            if i:
                travel = max(travel, float(np.linalg.norm(p[b] - pts[i - 1][b])))
    # samples every ≤ travel of any link end and ≤ 3 mm along a link: half of each is the slack
    assert worst >= -0.5 * travel - 0.5 * 0.003
    assert arm_plan.report.body is not None
    assert arm_plan.report.body.margin >= 0.0


def test_the_arm_plan_keeps_the_joint_limits(arm_plan: PlannedPath) -> None:
    lim = _arm_limits().subset(MOVED)
    t = np.linspace(0.0, arm_plan.duration, 20001)
    q, qd, qdd = arm_plan.sample_grid(t)
    assert np.all(q >= lim.lower - 1e-9)
    assert np.all(q <= lim.upper + 1e-9)
    assert np.all(np.abs(qd) <= lim.velocity * (1 + 1e-6))
    assert np.all(np.abs(qdd) <= lim.acceleration * (1 + 1e-6))
    dt = float(t[1] - t[0])
    assert qd[1:-1] == pytest.approx(np.gradient(q, dt, axis=0)[1:-1], abs=2e-3)
    assert float(np.max(np.abs(qd[0]))) == pytest.approx(0.0, abs=1e-9)
    assert float(np.max(np.abs(qd[-1]))) == pytest.approx(0.0, abs=1e-9)


def test_the_arm_plans_report(arm_plan: PlannedPath) -> None:
    r = arm_plan.report
    assert r.potential.residual < 1e-8
    assert r.potential.converged
    assert r.ik_samples >= r.length / PathOptions().ik_step
    assert r.path_error <= PathOptions().path_tolerance
    assert r.grid.size <= PathOptions().max_cells
    assert arm_plan.path_points().shape[1] == 3


def test_from_home_the_folded_arm_unfolds_smoothly_past_its_elbow_limit(arm: ArmFixture) -> None:
    """From home (elbow 80°, its soft limit 95°) down to the desk's front: the least-motion
    IK folds the elbow first; weighted by the joints' distance from their limits, it hands
    over to shoulder and wrist before the limit instead of jumping (refused before)."""
    model, obstacles = arm
    lim = _arm_limits()
    plan = plan_path(model, "tool", HOME, (0.2, 0.0, 0.1), obstacles, limits=lim)
    t = np.linspace(0.0, plan.duration, 4001)
    q, qd, _ = plan.sample_grid(t)
    sub = lim.subset(plan.joint_names)
    assert np.all(q <= sub.upper + 1e-9)
    assert np.all(np.abs(qd) <= sub.velocity * (1 + 1e-6))
    end = _arm_points(np.append(q[-1], [0.0, 0.0]))["tool"]
    assert end == pytest.approx([0.2, 0.0, 0.1], abs=1e-5)
    assert plan.duration < 3.0  # no crawl through a near-singular stretch


def test_luxos_head_goes_around_a_ball_with_its_virtual_base_held() -> None:
    doc = load_yaml_text((CONFIGS / "luxo.yaml").read_text(), "luxo.yaml")
    model = load_kinematics(doc, name="luxo")
    ball = Sphere("ball", np.array([0.2, -0.05, 0.2]), 0.03, 0.01)
    desk = HalfSpace("desk", np.array([0.0, 0.0, 1.0]), -0.05, 0.01)
    # the lower arm 0.5 rad above horizontal (shoulder π/2 − 0.5 from upright), the forearm
    # 0.5 rad below, the shade tilted 0.5 rad up from the forearm (+ is up)
    q = model.q_from({"base_z": 0.02, "shoulder": math.pi / 2 - 0.5, "elbow": 1.0, "head": 0.5})
    virtual = ("base_x", "base_y", "base_z")
    plan = plan_path(model, "head", q, (0.15, -0.12, 0.25), (desk, ball), locked=virtual)
    assert plan.joint_names == ("base_yaw", "shoulder", "elbow")  # the head joint: at the head
    t = np.linspace(0.0, plan.duration, 801)
    Q = np.repeat(q[None, :], t.size, axis=0)
    Q[:, [model.dof_index(j) for j in plan.joint_names]] = plan.sample_grid(t)[0]
    origins = frame_poses(model, forward_kinematics(model, Q))[:, :, :3, 3]
    head = origins[:, model.frame_index("head")]
    assert float(np.max(np.linalg.norm(head - plan.timed.sample(t)[0], axis=1))) <= 1e-3
    assert head[-1] == pytest.approx([0.15, -0.12, 0.25], abs=1e-5)
    for a, b in (("elbow", "head"), ("head", "shade"), ("shoulder", "elbow")):
        A, B = origins[:, model.frame_index(a)], origins[:, model.frame_index(b)]
        assert float(np.min(ball.segment_distance(A, B))) >= 0.015 + 0.01 - 0.002


# ------------------------------------------------------------------------------ refusals


def test_a_goal_within_an_obstacles_clearance_is_refused_naming_it(arm: ArmFixture) -> None:
    model, obstacles = arm
    with pytest.raises(MotionError, match="within block's clearance"):
        plan_path(model, "tool", HOME, (0.2, -0.15, 0.05), obstacles)
    with pytest.raises(MotionError, match="within desk's clearance"):
        plan_path(model, "tool", HOME, (0.2, 0.05, 0.01), obstacles)


def test_a_goal_out_of_reach_is_refused(arm: ArmFixture) -> None:
    model, obstacles = arm
    with pytest.raises(MotionError, match="out of reach") as err:
        plan_path(model, "tool", HOME, (0.4, 0.0, 0.1), obstacles)
    assert "280.0 mm" in str(err.value)


def test_a_start_already_in_a_clearance_is_refused(arm: ArmFixture) -> None:
    model, obstacles = arm
    low = np.radians([0.0, 30.0, 0.0, 0.0, 0.0, 0.0])  # the upper arm pointing into the desk
    with pytest.raises(MotionError, match=r"at the start, link .* from desk"):
        plan_path(model, "tool", low, BEYOND_THE_BLOCK, obstacles)


def test_a_caged_goal_has_no_path(arm: ArmFixture) -> None:
    model, obstacles = arm
    c = np.array([0.12, 0.12, 0.12])
    walls = tuple(
        Box(f"cage{k}", c + 0.05 * s * np.eye(3)[k], np.where(np.eye(3)[k] > 0, 0.01, 0.11),
            np.eye(3), 0.005)
        for k in range(3)
        for s in (-1, 1)
    )  # fmt: skip
    with pytest.raises(MotionError, match="no collision-free path for frame 'tool'"):
        plan_path(model, "tool", HOME, c, obstacles + walls)


def test_a_body_clash_the_search_cannot_avoid_is_refused_naming_link_and_obstacle(
    arm: ArmFixture,
) -> None:
    """From ready the forearm points down at the wrist: the tool's path over the block is
    clear, the forearm is not."""
    model, obstacles = arm
    with pytest.raises(MotionError, match="the body is not") as err:
        plan_path(model, "tool", READY, BEYOND_THE_BLOCK, obstacles, options=PathOptions(repairs=0))
    assert "from block" in str(err.value)
    assert "→" in str(err.value)


def test_budgets_bound_the_work(arm: ArmFixture) -> None:
    model, obstacles = arm
    with pytest.raises(MotionError, match="budget"):
        plan_path(
            model, "tool", HOME, BEYOND_THE_BLOCK, obstacles, options=PathOptions(max_ik_samples=27)
        )
    with pytest.raises(MotionError, match="budget"):
        plan_path(
            model, "tool", RAISED, BEYOND_THE_BLOCK, obstacles,
            options=PathOptions(max_ik_iterations=30),
        )  # fmt: skip
    plan = plan_path(
        model, "tool", RAISED, (0.2, 0.1, 0.15), obstacles, options=PathOptions(max_cells=4096)
    )
    assert plan.report.grid.size <= 4096


def test_bad_requests_are_refused(arm: ArmFixture) -> None:
    model, obstacles = arm
    with pytest.raises(MotionError, match="no frame 'hand'"):
        plan_path(model, "hand", HOME, BEYOND_THE_BLOCK, obstacles)
    with pytest.raises(MotionError, match="6 finite values"):
        plan_path(model, "tool", HOME[:5], BEYOND_THE_BLOCK, obstacles)
    with pytest.raises(MotionError, match="3 finite numbers"):
        plan_path(model, "tool", HOME, (0.1, math.nan, 0.1), obstacles)
    with pytest.raises(MotionError, match="must be a finite number > 0"):
        PathOptions(max_speed=0.0)
    with pytest.raises(MotionError, match="already at the goal"):
        plan_path(model, "tool", HOME, _arm_points(HOME)["tool"], obstacles)
