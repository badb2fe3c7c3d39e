"""The minimum-effort problem transcribed: a finite-dimensional cost and constraints in ``y``.

The thesis (ch. 7, §7.2) samples x(t) and F(t), writes the dynamics as equality constraints
``m·ẍ_i + b·ẋ_i − F_i = 0`` with finite differences and minimises ``Δt·Σ F_i²``.  Here the
trajectory of each moving joint is a clamped cubic B-spline (C², :mod:`.effort_spline`), so
q, q̇ and q̈ are exact linear maps of its control points ``c``; the torque at a time is the
rig's inverse dynamics there, and the effort is integrated by Gauss–Legendre quadrature::

    J(c) = ∫₀ᵀ τ(t)ᵀ W τ(t) dt ≈ Σ_p w_p Σ_j W_j τ_j(t_p)²,   τ(t_p) = ID(q(t_p), q̇(t_p), q̈(t_p))

The boundary states ``q(0) = q₀, q̇(0) = v₀, q(T) = q₁, q̇(T) = v₁`` and the via points
``q(t_v) = q_v`` are linear equalities ``E c = r``, eliminated once: ``c = c_p + N y`` with
``N`` an orthonormal basis of E's null space, so every method works on the free ``y``.  The
limits are inequalities ``g(y) ≥ 0``, each scaled by its limit so that 1 is the whole range:

* position, velocity and acceleration: on the control points of the spline and of its
  derivatives (linear in y; by the convex-hull property they bound the whole curve — for q̈,
  piecewise linear, the bound is exact at the knots and in between);
* torque: ``|τ_j(t_p)| ≤ (1 − margin)·τ_max,j`` at the quadrature points and the knots for
  every actuated joint with a finite limit (moving or holding: a held joint feels the others'
  motion); the plan checks the torque again on a dense grid.

Cost and gradient are exact for the transcription; the Hessian is the Gauss–Newton one,
``2·Σ w W JᵀJ`` (J = ∂τ/∂y), positive semi-definite — the exact Hessian of the thesis' cost in
``(τ, y)`` projected onto the dynamics' null space (:mod:`.effort_projection`).  The cost is
divided by ``scale`` (the start guess's, so 1 means "as much effort as the min-jerk move").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from motiond.controllers.local.model import KinematicModel
from motiond.controllers.motion.base import Vector

from .effort_dynamics import torque_derivatives, torques
from .effort_spline import UniformSpline, gauss_points

__all__ = ["LIMIT_TOLERANCE", "EffortProblem", "Evaluation"]

Matrix = npt.NDArray[np.float64]

LIMIT_TOLERANCE = 1e-6
"""Slack on the scaled position/velocity/acceleration rows (a fraction of the limit): a start
or goal exactly at a limit is then strictly inside, as the barrier method needs."""


@dataclass(frozen=True)
class Evaluation:
    """The problem at one ``y``.

    Attributes:
        cost: scaled effort (1 = the scale).
        constraints: ``g(y)`` (≥ 0 is feasible), scaled.
        tau: ``(P, n)`` torques at the evaluation points [N·m | N].
        grad: ∇cost (None when derivatives were not asked).
        hess: Gauss–Newton Hessian of the cost.
        jac: ∂g/∂y, ``(rows, len(y))``.
    """

    cost: float
    constraints: Vector
    tau: Matrix
    grad: Vector | None = None
    hess: Matrix | None = None
    jac: Matrix | None = None


class EffortProblem:
    """The transcribed problem for one move (build it with the planner's checked inputs).

    Args:
        model: the rig's tree.
        columns: indices into the model's q of the moving joints (m of them).
        base: all model positions [rad | m], ``(n,)``; the other joints stay there.
        spline: the trajectory space.
        boundary: ``(q0, v0, q1, v1)``, each ``(m,)``.
        via: ``(t [s], q (m,))`` points the trajectory passes through.
        lower, upper, velocity, acceleration: the moving joints' limits, ``(m,)``.
        torque_limit: ``(n,)`` per model joint [N·m | N], ``inf`` for none.
        weights: ``W``, ``(m,)``.
        per_segment: Gauss points per segment.
        torque_margin: fraction of the torque limit kept in reserve.
        corridor: ``(d, spline, control)``: keep ``|q(t_p) − q_ref(t_p)| ≤ d`` [rad | m] at
            the evaluation points, ``q_ref`` the trajectory of ``control`` on ``spline`` (the
            min-jerk move).
    """

    def __init__(
        self,
        model: KinematicModel,
        columns: Sequence[int],
        base: Vector,
        spline: UniformSpline,
        boundary: tuple[Vector, Vector, Vector, Vector],
        via: Sequence[tuple[float, Vector]],
        lower: Vector,
        upper: Vector,
        velocity: Vector,
        acceleration: Vector,
        torque_limit: Vector,
        weights: Vector,
        *,
        per_segment: int = 3,
        torque_margin: float = 0.01,
        corridor: tuple[float, UniformSpline, Matrix] | None = None,
    ) -> None:
        self.model = model
        self.columns = np.asarray(columns, dtype=np.intp)
        self.base = np.asarray(base, dtype=np.float64)
        self.spline = spline
        self.weights = np.asarray(weights, dtype=np.float64)
        self.scale = 1.0
        self.evaluations = 0
        m = self.columns.size
        self.m = m
        q0, v0, q1, v1 = boundary
        T = spline.duration
        rows = [spline.basis([0.0], 0), spline.basis([0.0], 1)]
        rows += [spline.basis([T], 0), spline.basis([T], 1)]
        rhs = [q0, v0, q1, v1]
        for t, qv in via:
            rows.append(spline.basis([t], 0))
            rhs.append(qv)
        E = np.vstack(rows)
        R = np.vstack(rhs)
        _, sv, Vt = np.linalg.svd(E)
        rank = int(np.sum(sv > 1e-10 * sv[0]))
        self.null: Matrix = Vt[rank:].T  # (K, K')
        self.particular: Matrix = np.asarray(np.linalg.lstsq(E, R, rcond=None)[0], np.float64)
        self.free = self.null.shape[1]
        nodes, w = gauss_points(spline, per_segment)
        knots = np.linspace(0.0, T, spline.segments + 1)
        self.times: Vector = np.concatenate([nodes, knots])
        self.quadrature: Vector = np.concatenate([w, np.zeros(knots.size)])
        B = [spline.basis(self.times, d) for d in range(3)]
        self.bn = [b @ self.null for b in B]  # (P, K') each
        self.bp = [b @ self.particular for b in B]  # (P, m) each
        self._linear_rows(lower, upper, velocity, acceleration)
        if corridor is not None:
            d, ref_spline, ref_control = corridor
            self._corridor_rows(d, ref_spline.basis(self.times, 0) @ ref_control)
        lim = np.asarray(torque_limit, dtype=np.float64)
        self.limited = np.flatnonzero(np.isfinite(lim) & model.actuated)
        self.torque_bound: Vector = (1.0 - torque_margin) * lim[self.limited]
        self.rows = np.union1d(self.columns, self.limited)
        self.cost_rows = np.searchsorted(self.rows, self.columns)
        self.limit_rows = np.searchsorted(self.rows, self.limited)
        self._cache: tuple[bytes, bool, Evaluation] | None = None

    # ------------------------------------------------------------------ setup
    def _linear_rows(self, lower: Vector, upper: Vector, vel: Vector, acc: Vector) -> None:
        """Scaled hull rows ``G y + h ≥ 0`` for position, velocity and acceleration."""
        G: list[Matrix] = []
        h: list[Vector] = []
        labels: list[tuple[int, str]] = []
        span = upper - lower
        maps = [
            (np.eye(self.spline.size), lower, upper, span, "position"),
            (self.spline.derivative_map(1), -vel, vel, vel, "velocity"),
            (self.spline.derivative_map(2), -acc, acc, acc, "acceleration"),
        ]
        K1 = self.free
        m = self.m
        for D, lo, hi, unit, what in maps:
            DN = D @ self.null  # (rows, K')
            Dp = D @ self.particular  # (rows, m)
            keep = np.linalg.norm(DN, axis=1) > 1e-12 * max(1.0, float(np.abs(D).max()))
            for j in range(m):
                for sign, bound in ((1.0, lo[j]), (-1.0, hi[j])):
                    rows = np.zeros((int(keep.sum()), K1 * m))
                    rows[:, j::m] = sign * DN[keep] / unit[j]
                    G.append(rows)
                    h.append(sign * (Dp[keep, j] - bound) / unit[j] + LIMIT_TOLERANCE)
                    side = "lower" if sign > 0 else "upper"
                    labels += [(j, f"the {side} {what} limit")] * rows.shape[0]
        self.linear_jac: Matrix = np.vstack(G) if G else np.zeros((0, K1 * m))
        self.linear_offset: Vector = np.concatenate(h) if h else np.zeros(0)
        self.linear_labels = labels

    def _corridor_rows(self, d: float, q_ref: Matrix) -> None:
        """Rows ``(d ∓ (q(t_p) − q_ref))/d ≥ 0`` appended to the linear ones."""
        m, K1 = self.m, self.free
        G, h = [self.linear_jac], [self.linear_offset]
        keep = np.linalg.norm(self.bn[0], axis=1) > 1e-12
        for j in range(m):
            for sign in (1.0, -1.0):
                rows = np.zeros((int(keep.sum()), K1 * m))
                rows[:, j::m] = -sign * self.bn[0][keep] / d
                G.append(rows)
                h.append(1.0 - sign * (self.bp[0][keep, j] - q_ref[keep, j]) / d)
                self.linear_labels += [
                    (j, f"the corridor of {d:.3g} around the min-jerk path")
                ] * rows.shape[0]
        self.linear_jac = np.vstack(G)
        self.linear_offset = np.concatenate(h)

    def rescale(self, cost: float) -> None:
        """Divide the cost by ``cost`` from now on (the start's: 1 = its effort; at least 10⁻²⁴)."""
        self.scale *= max(cost, 1e-24)
        self._cache = None

    # ------------------------------------------------------------------ maps
    def control(self, y: Vector) -> Matrix:
        """Control points ``(K, m)`` of the moving joints for ``y``."""
        return self.particular + self.null @ y.reshape(self.free, self.m)

    def fit(self, q: Matrix) -> Vector:
        """``y`` whose trajectory is closest (least squares) to positions ``q`` ``(P, m)``
        at the evaluation times, within the equalities."""
        rhs = q - self.bp[0]
        Y = np.linalg.lstsq(self.bn[0], rhs, rcond=None)[0]
        return np.asarray(Y.ravel(), dtype=np.float64)

    def states(self, y: Vector) -> tuple[Matrix, Matrix, Matrix]:
        """Full-model ``(q, q̇, q̈)`` at the evaluation points, ``(P, n)`` each."""
        Y = y.reshape(self.free, self.m)
        P = self.times.size
        n = self.model.n
        out = []
        for d in range(3):
            full = np.tile(self.base, (P, 1)) if d == 0 else np.zeros((P, n))
            full[:, self.columns] = self.bp[d] + self.bn[d] @ Y
            out.append(full)
        return out[0], out[1], out[2]

    @property
    def constraint_count(self) -> int:
        """Number of inequality rows."""
        return self.linear_offset.size + 2 * self.limited.size * self.times.size

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, y: Vector, derivatives: bool = True) -> Evaluation:
        """Cost, constraints (and their derivatives) at ``y``; the last one is cached."""
        key = y.tobytes()
        if (
            self._cache is not None
            and self._cache[0] == key
            and (self._cache[1] or not derivatives)
        ):
            return self._cache[2]
        self.evaluations += 1
        q, qd, qdd = self.states(y)
        w = self.quadrature[:, None] * self.weights[None, :]  # (P, m)
        g_lin = self.linear_jac @ y + self.linear_offset
        if not derivatives:
            tau = torques(self.model, q, qd, qdd)
            ev = Evaluation(
                cost=float(np.sum(w * tau[:, self.columns] ** 2)) / self.scale,
                constraints=np.concatenate([g_lin, self._torque_rows(tau)]),
                tau=tau,
            )
            self._cache = (key, False, ev)
            return ev
        d = torque_derivatives(self.model, q, qd, qdd, self.columns)
        tau = d.tau
        r = self.rows
        # J[p, i, a, j] = ∂τ_r[i](t_p)/∂Y[a, j]
        J = (
            np.einsum("pij,pa->piaj", d.dq[:, r, :], self.bn[0])
            + np.einsum("pij,pa->piaj", d.dqd[:, r, :], self.bn[1])
            + np.einsum("pij,pa->piaj", d.dqdd[:, r, :], self.bn[2])
        ).reshape(q.shape[0], r.size, -1)
        Jc = J[:, self.cost_rows, :]  # (P, m, D)
        tc = tau[:, self.columns]
        cost = float(np.sum(w * tc**2)) / self.scale
        grad = 2.0 * np.einsum("pj,pjd->d", w * tc, Jc) / self.scale
        Jw = (np.sqrt(2.0 * w / self.scale)[:, :, None] * Jc).reshape(-1, Jc.shape[2])
        hess = Jw.T @ Jw
        Jl = J[:, self.limit_rows, :] / self.torque_bound[None, :, None]  # (P, L, D)
        Jl2 = Jl.reshape(-1, Jl.shape[2])
        jac = np.vstack([self.linear_jac, -Jl2, Jl2])
        ev = Evaluation(
            cost=cost,
            constraints=np.concatenate([g_lin, self._torque_rows(tau)]),
            tau=tau,
            grad=grad,
            hess=hess,
            jac=jac,
        )
        self._cache = (key, True, ev)
        return ev

    def _torque_rows(self, tau: Matrix) -> Vector:
        """``1 − τ/τ_b`` then ``1 + τ/τ_b`` for every (point, limited joint), flattened."""
        s = (tau[:, self.limited] / self.torque_bound[None, :]).ravel()
        return np.concatenate([1.0 - s, 1.0 + s])

    def describe_row(self, row: int, tau: Matrix) -> tuple[str, str]:
        """``(joint, what)`` for a constraint row, for error messages."""
        nl = self.linear_offset.size
        if row < nl:
            j, what = self.linear_labels[row]
            return self.model.dof_names[int(self.columns[j])], what
        k = (row - nl) % (self.limited.size * self.times.size)
        p, li = divmod(k, self.limited.size)
        j = int(self.limited[li])
        name = self.model.dof_names[j]
        return name, (
            f"torque {tau[p, j]:.4g} N·m at t = {self.times[p]:.3f} s against the limit "
            f"±{self.torque_bound[li]:.4g} N·m"
        )
