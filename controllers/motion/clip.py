"""Keyframe clips: joint-space keyframes with per-key timing and per-segment interpolation.

A clip is a piecewise polynomial through its keyframes.  Segment ``k`` runs from key ``k`` to
key ``k + 1`` and is interpolated by the kind given on the key it *arrives at*:

============  ===========================================================  ==========
kind          what                                                         continuity
============  ===========================================================  ==========
``linear``    constant speed; velocity steps at the keys                   C⁰
``min_jerk``  smoothstep (quintic), at rest at both keys                   C²
``cubic``     cubic spline through a run of cubic segments (scipy),        C² inside a
              at rest at the run's ends; may overshoot between keys        run, C¹ at ends
``pchip``     monotone piecewise-cubic Hermite (scipy's PCHIP slopes, at    C¹
              rest at the run's ends): never leaves the range of its keys
============  ===========================================================  ==========

Consecutive segments of the same spline kind form one run.  Every segment is checked
exactly (roots of the derivative polynomials) against the joints' position, velocity and
acceleration limits when the clip is built, so a clip that loads can be played as written.
(Linear segments are checked for position and speed only: their corners are velocity steps,
which the safety stage's rate limiter smooths.)
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from enum import Enum

import numpy as np
import numpy.typing as npt
from scipy.interpolate import CubicHermiteSpline, CubicSpline, PchipInterpolator

from .base import JointLimits, MotionError, Vector
from .polynomial import (
    abs_max_on_unit_interval_batch,
    evaluate_quintic,
    range_on_unit_interval_batch,
    sample_quintic,
)

__all__ = ["Interpolation", "KeyframeClip"]

_TOL = 1e-9


class Interpolation(str, Enum):
    """How a segment gets from one key to the next (see the module table)."""

    LINEAR = "linear"
    MIN_JERK = "min_jerk"
    CUBIC = "cubic"
    PCHIP = "pchip"


class KeyframeClip:
    """A clip through keyframes; satisfies :class:`~.base.Motion`.

    Args:
        joint_names: the joints the clip drives (columns of ``positions``).
        times: key times [s], strictly increasing, the first 0.
        positions: (keys, joints) key positions [rad].
        interpolations: one kind per segment (``len(times) - 1``): segment ``k`` arrives at
            key ``k + 1``.
        limits: when given, the limits of ``joint_names`` (any order, extra joints allowed):
            the clip is checked against them.
        name: the clip's name (for messages).
        loop: the clip is meant to be looped: its last key must equal its first.

    Raises:
        MotionError: bad timing, shapes, or a limit the clip would exceed; names the key
            (``key``: the index of the key the offending segment arrives at) and the joint.
    """

    def __init__(
        self,
        joint_names: Sequence[str],
        times: npt.ArrayLike,
        positions: npt.ArrayLike,
        interpolations: Sequence[Interpolation | str],
        *,
        limits: JointLimits | None = None,
        name: str = "clip",
        loop: bool = False,
    ) -> None:
        self.name = name
        self.loop = loop
        self.effort = ""
        """``"min"``: the clip asks for minimum-effort in-betweens (``effort: min``): the keys
        are kept, the motion between them is planned on the rig's dynamics by whoever holds
        the model (the daemon); as given, it interpolates as its ``interpolations`` say."""
        self._names = tuple(joint_names)
        n = len(self._names)
        t = np.asarray(times, dtype=np.float64)
        Q = np.asarray(positions, dtype=np.float64)
        if t.ndim != 1 or t.size < 2:
            raise MotionError(f"clip {name}: needs at least two keys (got {t.size})")
        if Q.shape != (t.size, n):
            raise MotionError(
                f"clip {name}: positions must be (keys, joints) = ({t.size}, {n}); got {Q.shape}"
            )
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(Q))):
            raise MotionError(f"clip {name}: key times and positions must be finite")
        if t[0] != 0.0:
            raise MotionError(f"clip {name}: the first key must be at 0 s (got {t[0]})", key=0)
        for k in range(1, t.size):
            if not t[k] > t[k - 1]:
                raise MotionError(
                    f"clip {name}: key {k} at {t[k]:.6g} s is not after key {k - 1} "
                    f"at {t[k - 1]:.6g} s; key times must increase",
                    key=k,
                )
        if len(interpolations) != t.size - 1:
            raise MotionError(
                f"clip {name}: needs one interpolation per segment ({t.size - 1}); "
                f"got {len(interpolations)}"
            )
        kinds = tuple(Interpolation(k) for k in interpolations)
        if loop:
            gap = np.flatnonzero(np.abs(Q[-1] - Q[0]) > 1e-9)
            if gap.size:
                j = int(gap[0])
                raise MotionError(
                    f"clip {name}: a looping clip must end where it starts; joint "
                    f"{self._names[j]} ends at {Q[-1, j]:.6g} rad but starts at {Q[0, j]:.6g}",
                    joint=self._names[j],
                    key=t.size - 1,
                )
        self.times = t
        self.positions = Q
        self.interpolations = kinds
        self.limits = limits.subset(self._names) if limits is not None else None
        self._h = np.diff(t)
        self._breaks = t.tolist()
        self._hs = self._h.tolist()
        self._coef = _segment_coefficients(t, Q, kinds)  # (segments, 6, joints)
        for arr in (self.times, self.positions, self._h, self._coef):
            arr.flags.writeable = False
        if self.limits is not None:
            self._check_limits(self.limits)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names, in the order of sampled vectors."""
        return self._names

    @property
    def duration(self) -> float:
        """Time of the last key [s]."""
        return float(self.times[-1])

    def done(self, t: float) -> bool:
        """True from the last key's time on."""
        return t >= self.duration

    def sample(self, t: float) -> tuple[Vector, Vector, Vector]:
        """q [rad], q̇ [rad/s], q̈ [rad/s²] at ``t`` [s] (clamped to the clip)."""
        k = min(max(bisect.bisect_right(self._breaks, t) - 1, 0), len(self._breaks) - 2)
        h = self._hs[k]
        return sample_quintic(self._coef[k], min(max((t - self._breaks[k]) / h, 0.0), 1.0), h)

    def sample_grid(self, t: npt.ArrayLike) -> tuple[Vector, Vector, Vector]:
        """Vectorised :meth:`sample`: ``t`` of shape (M,) gives three (M, N) arrays."""
        tt = np.asarray(t, dtype=np.float64)
        k = np.clip(np.searchsorted(self.times, tt, side="right") - 1, 0, self._h.size - 1)
        h = self._h[k][:, None]
        s = np.clip((tt - self.times[k])[:, None] / h, 0.0, 1.0)
        c = np.moveaxis(self._coef[k], 1, 0)  # (6, M, N)
        q, dq, ddq = evaluate_quintic(c, s, 1.0)
        return q, dq / h, ddq / (h * h)

    def time_scaled(self, scale: float) -> KeyframeClip:
        """The same clip played ``scale`` times as long (> 1 slower), re-checked against limits.

        Raises:
            MotionError: a non-positive scale, or the faster clip exceeds a limit.
        """
        if not (math.isfinite(scale) and scale > 0.0):
            raise MotionError(f"clip {self.name}: time scale must be > 0 (got {scale!r})")
        return KeyframeClip(
            self._names,
            self.times * scale,
            self.positions,
            self.interpolations,
            limits=self.limits,
            name=self.name,
            loop=self.loop,
        )

    def _check_limits(self, lim: JointLimits) -> None:
        k_order = np.arange(6, dtype=np.float64)[:, None]
        for k, kind in enumerate(self.interpolations):
            c = self._coef[k]
            h = float(self._h[k])
            dc = (c * k_order)[1:]
            ddc = (dc * k_order[:-1])[1:]
            q_lo, q_hi = range_on_unit_interval_batch(c)
            v_peak = abs_max_on_unit_interval_batch(dc) / h
            a_peak = abs_max_on_unit_interval_batch(ddc) / (h * h)
            where = (
                f"clip {self.name}: segment key {k} → key {k + 1} "
                f"({kind.value}, {self.times[k]:.6g}–{self.times[k + 1]:.6g} s)"
            )
            for j, joint in enumerate(self._names):
                lo, hi = float(q_lo[j]), float(q_hi[j])
                if lo < lim.lower[j] - _TOL or hi > lim.upper[j] + _TOL:
                    bad = hi if hi > lim.upper[j] + _TOL else lo
                    hint = (
                        "; use pchip, which never overshoots its keys"
                        if kind is Interpolation.CUBIC
                        else ""
                    )
                    raise MotionError(
                        f"{where}: joint {joint} reaches {bad:.6g} rad "
                        f"({math.degrees(bad):.1f}°), outside its limits "
                        f"[{math.degrees(lim.lower[j]):.1f}°, {math.degrees(lim.upper[j]):.1f}°]"
                        + hint,
                        joint=joint,
                        key=k + 1,
                    )
                v = float(v_peak[j])
                if v > lim.velocity[j] * (1 + _TOL):
                    raise MotionError(
                        f"{where}: joint {joint} reaches {v:.4g} rad/s, above its velocity "
                        f"limit {lim.velocity[j]:.4g} rad/s; give the segment more time",
                        joint=joint,
                        key=k + 1,
                    )
                if kind is Interpolation.LINEAR:
                    continue
                a = float(a_peak[j])
                if a > lim.acceleration[j] * (1 + _TOL):
                    raise MotionError(
                        f"{where}: joint {joint} reaches {a:.4g} rad/s², above its acceleration "
                        f"limit {lim.acceleration[j]:.4g} rad/s²; give the segment more time",
                        joint=joint,
                        key=k + 1,
                    )


def _segment_coefficients(
    t: Vector, Q: npt.NDArray[np.float64], kinds: tuple[Interpolation, ...]
) -> npt.NDArray[np.float64]:
    """Per-segment ascending coefficients (segments, 6, joints) in normalised ``s = τ/h``."""
    n_seg, n = len(kinds), Q.shape[1]
    h = np.diff(t)
    coef = np.zeros((n_seg, 6, n))
    k = 0
    while k < n_seg:
        kind = kinds[k]
        d = Q[k + 1] - Q[k]
        if kind is Interpolation.LINEAR:
            coef[k, 0], coef[k, 1] = Q[k], d
            k += 1
            continue
        if kind is Interpolation.MIN_JERK:
            coef[k, 0], coef[k, 3], coef[k, 4], coef[k, 5] = Q[k], 10 * d, -15 * d, 6 * d
            k += 1
            continue
        end = k
        while end < n_seg and kinds[end] is kind:
            end += 1
        x, y = t[k : end + 1], Q[k : end + 1]
        if kind is Interpolation.CUBIC:
            pp: CubicSpline | CubicHermiteSpline = CubicSpline(x, y, axis=0, bc_type="clamped")
        else:
            # Keys a subnormal step apart overflow scipy's harmonic mean of the secant slopes;
            # the overflow gives a zero slope there, which is what PCHIP wants.
            with np.errstate(over="ignore"):
                slopes = PchipInterpolator(x, y, axis=0).derivative()(x)
            slopes[0] = 0.0  # at rest at the run's ends; zero slopes keep PCHIP monotone
            slopes[-1] = 0.0
            pp = CubicHermiteSpline(x, y, slopes, axis=0)
        c = np.asarray(pp.c)  # (4, m, n) descending powers of τ
        hh = h[k:end][:, None]
        for i in range(4):
            coef[k:end, i] = c[3 - i] * hh**i
        k = end
    return coef
