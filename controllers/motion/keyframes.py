"""Keyframes from a recorded motion: the fewest keys whose clip stays within a tolerance.

A motion taught by hand is a dense record — every joint's measured position at a fixed rate.
:func:`simplify` chooses some of those samples as the keys of a :class:`~.clip.KeyframeClip`
such that **the clip as it will be replayed** — the same class, the same interpolation
(``cubic`` by default: one C² spline through the keys, at rest at both ends; a hand's motion is
smooth, and a spline follows it with the fewest keys and no flat spots at the keys, where
``pchip``, monotone, stops at every local extremum) — passes within ``tolerance`` of every
recorded sample, per joint:

1. **Seed** by Ramer–Douglas–Peucker on the samples as a function of time: a sample is a key
   when it lies farther than the tolerance from the straight line between its neighbouring
   keys (the deviation at the same time, each joint against its own tolerance, the worst of
   them).  That bounds a *linear* clip; the replayed one interpolates differently, so
2. **refine** against the replayed clip itself: sample it at every recorded time, and in each
   span between two keys where it strays beyond the tolerance make the worst sample a key;
   repeat until none strays.  The clip interpolates its keys, so this ends — at worst with
   every sample a key, the record itself.
3. **Check the limits**: the clip is built against the joints' position, velocity and
   acceleration limits (exactly, per segment); a segment that exceeds one gets its worst
   sample as a key, so it follows the record more closely.  A segment between two adjacent
   samples that still exceeds a limit is the taught motion itself being too fast: refused,
   naming the joint and the time.
4. **Prune**: each key of the result is dropped again if the clip without it still passes.

A joint whose samples reach a little past its position limit (a limp joint taken there by hand,
or resting on its stop: at most a quarter of its tolerance) is fitted a quarter of its tolerance
inside the limit, within the tolerance less that shift; one farther out is refused, naming the
joint, the value and the time.

The maximum deviation reported is measured, not promised: the final clip sampled at every
recorded time against the record.  :func:`clip_yaml` writes the clip in the clip file format
(``docs/motion.md``) with every number in full precision, so the file loads into the very clip
that was measured.  Pure computation: no clock, no I/O.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .base import JointLimits, MotionError
from .clip import Interpolation, KeyframeClip

__all__ = ["Keyframes", "clip_yaml", "simplify"]

FloatArray = npt.NDArray[np.float64]

_SPAN_SLACK = 1.0 + 1e-12
"""Deviations are compared to the tolerance with this relative slack (rounding only)."""


@dataclass(frozen=True)
class Keyframes:
    """The keys chosen from a record, and how well their clip follows it.

    Attributes:
        clip: the clip through the keys (times from 0 s), checked against the limits given.
        indices: the samples chosen as keys (increasing; the first and the last included).
        max_deviation: per joint, the largest |clip − sample| at the recorded times
            [rad or m] (≤ ``tolerance``).
        tolerance: per joint, the tolerance asked for [rad or m].
        samples: how many samples the record had.
    """

    clip: KeyframeClip
    indices: tuple[int, ...]
    max_deviation: FloatArray
    tolerance: FloatArray
    samples: int

    @property
    def keys(self) -> int:
        """How many keys the clip has."""
        return len(self.indices)


def _tolerances(tolerance: float | Sequence[float] | FloatArray, n: int) -> FloatArray:
    given = np.asarray(tolerance, dtype=np.float64)
    if given.shape not in ((), (n,)):
        raise MotionError(f"tolerance: give one for every joint or one per joint ({n})")
    tol: FloatArray = np.broadcast_to(given, (n,)).copy()
    bad = np.flatnonzero(~(np.isfinite(tol) & (tol > 0.0)))
    if bad.size:
        raise MotionError(f"tolerance must be finite and > 0 (got {tol[bad[0]]!r})")
    return tol


def _rdp(t: FloatArray, q: FloatArray) -> list[int]:
    """Ramer–Douglas–Peucker on ``q`` (samples, joints, already divided by the tolerances) as
    a function of ``t``: the indices of the keys whose linear interpolation passes within 1."""
    m = t.size
    keep = np.zeros(m, dtype=np.bool_)
    keep[0] = keep[-1] = True
    stack = [(0, m - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        s = (t[a + 1 : b] - t[a]) / (t[b] - t[a])
        line = q[a] + s[:, None] * (q[b] - q[a])
        err = np.max(np.abs(q[a + 1 : b] - line), axis=1)
        worst = int(np.argmax(err))
        if err[worst] > 1.0:
            i = a + 1 + worst
            keep[i] = True
            stack.append((a, i))
            stack.append((i, b))
    return [int(i) for i in np.flatnonzero(keep)]


class _Fitter:
    """Builds the clip of a set of keys and measures it against the record."""

    def __init__(
        self,
        names: tuple[str, ...],
        t: FloatArray,
        q: FloatArray,
        tol: FloatArray,
        kind: Interpolation,
        limits: JointLimits | None,
        name: str,
    ) -> None:
        self.names, self.t, self.q, self.tol = names, t, q, tol
        self.kind, self.limits, self.name = kind, limits, name

    def clip(self, keys: Sequence[int], *, checked: bool) -> KeyframeClip:
        idx = np.asarray(keys, dtype=np.intp)
        return KeyframeClip(
            self.names,
            self.t[idx],
            self.q[idx],
            [self.kind] * (idx.size - 1),
            limits=self.limits if checked else None,
            name=self.name,
        )

    def errors(self, clip: KeyframeClip) -> FloatArray:
        """Per sample, the worst joint's |clip − sample| / tolerance."""
        replayed = clip.sample_grid(self.t)[0]
        err: FloatArray = np.max(np.abs(replayed - self.q) / self.tol, axis=1)
        return err

    def fits(self, keys: Sequence[int]) -> bool:
        """The clip of ``keys`` passes within the tolerance (its limits not checked)."""
        return bool(np.max(self.errors(self.clip(keys, checked=False))) <= _SPAN_SLACK)

    def settle(self, keys: list[int]) -> list[int]:
        """``keys`` with samples added until their clip passes within the tolerance and
        within the limits (steps 2 and 3 of the module docstring)."""
        while True:
            err = self.errors(self.clip(keys, checked=False))
            added = [
                w
                for a, b in itertools.pairwise(keys)
                if (w := _worst_between(err, a, b)) >= 0 and err[w] > _SPAN_SLACK
            ]
            if added:
                keys = sorted({*keys, *added})
                continue
            try:
                self.clip(keys, checked=True)
            except MotionError as exc:
                k = exc.key if exc.key is not None and 0 < exc.key < len(keys) else 1
                a, b = keys[k - 1], keys[k]
                w = _worst_between(err, a, b)
                if w < 0:
                    w = (a + b) // 2 if b - a >= 2 else -1
                if w < 0:
                    raise _too_fast(self.name, self.t, self.q, a, b, exc) from None
                keys = sorted({*keys, w})
                continue
            return keys

    def fits_without(self, keys: list[int], i: int) -> bool:
        """The clip of ``keys`` without its ``i``-th key still passes within the tolerance
        (its limits not checked).  A cubic spline is global: measured whole.  The other
        kinds are local — a pchip slope depends on the key's two neighbours only, a linear or
        min-jerk segment on its own two keys — so dropping key ``i`` changes the segments
        from key ``i - 2`` to key ``i + 2`` at most, and a clip through keys ``i - 3`` …
        ``i + 3`` has the same segments there (its own ends, at rest, are farther out, or are
        the clip's ends): measured there only."""
        if self.kind is Interpolation.CUBIC:
            return self.fits(keys[:i] + keys[i + 1 :])
        window = keys[max(0, i - 3) : i] + keys[i + 1 : i + 4]
        a, b = keys[max(0, i - 2)], keys[min(len(keys) - 1, i + 2)]
        idx = np.asarray(window, dtype=np.intp)
        t0 = self.t[idx[0]]
        clip = KeyframeClip(self.names, self.t[idx] - t0, self.q[idx], [self.kind] * (idx.size - 1))
        replayed = clip.sample_grid(self.t[a : b + 1] - t0)[0]
        err = np.max(np.abs(replayed - self.q[a : b + 1]) / self.tol)
        return bool(err <= _SPAN_SLACK)

    def prune(self, keys: list[int]) -> list[int]:
        """``keys`` without those the clip passes within the tolerance without (step 4)."""
        i = 1
        while i < len(keys) - 1:
            if self.fits_without(keys, i):
                keys = keys[:i] + keys[i + 1 :]
            else:
                i += 1
        return keys


def _worst_between(err: FloatArray, a: int, b: int) -> int:
    """The sample strictly between keys ``a`` and ``b`` with the largest error (-1: none)."""
    if b - a < 2:
        return -1
    return a + 1 + int(np.argmax(err[a + 1 : b]))


def simplify(
    names: Sequence[str],
    times: npt.ArrayLike,
    samples: npt.ArrayLike,
    tolerance: float | Sequence[float] | FloatArray,
    *,
    limits: JointLimits | None = None,
    interpolation: Interpolation | str = Interpolation.CUBIC,
    name: str = "taught",
) -> Keyframes:
    """The keys of a recorded motion (see the module docstring).

    Args:
        names: the joints, the columns of ``samples``.
        times: the sample times [s], strictly increasing (shifted to start at 0 s).
        samples: (samples, joints) measured positions [rad or m].
        tolerance: the largest deviation allowed, one for every joint or one per joint
            [rad or m], > 0.
        limits: the joints' limits (any order, extra joints allowed): the clip is checked
            against them; None: no check.
        interpolation: how the clip interpolates between keys (every segment the same).
        name: the clip's name.

    Raises:
        MotionError: fewer than two samples, bad shapes, times, values or tolerances, or a
            taught motion faster than a joint's limits (naming the joint and the time).
    """
    joint_names = tuple(names)
    n = len(joint_names)
    t = np.array(times, dtype=np.float64).reshape(-1)
    q = np.array(samples, dtype=np.float64)
    if t.size < 2:
        raise MotionError(f"clip {name}: needs at least two samples (got {t.size})")
    if q.shape != (t.size, n):
        raise MotionError(
            f"clip {name}: samples must be (samples, joints) = ({t.size}, {n}); got {q.shape}"
        )
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
        raise MotionError(f"clip {name}: sample times and positions must be finite")
    if not np.all(np.diff(t) > 0.0):
        raise MotionError(f"clip {name}: sample times must increase")
    t = t - t[0]
    tol = _tolerances(tolerance, n)
    kind = Interpolation(interpolation)
    recorded = q
    if limits is not None:  # a hand may take a limp joint a little past its soft limit
        q, tol = _inside(joint_names, t, q, tol, limits, name)
    fit = _Fitter(joint_names, t, q, tol, kind, limits, name)
    keys = fit.settle(_rdp(t, q / tol))
    keys = fit.settle(fit.prune(keys))
    clip = fit.clip(keys, checked=True)
    replayed = clip.sample_grid(t)[0]
    deviation = np.max(np.abs(replayed - recorded), axis=0)
    return Keyframes(clip, tuple(keys), deviation, _tolerances(tolerance, n), int(t.size))


def _inside(
    names: tuple[str, ...],
    t: FloatArray,
    q: FloatArray,
    tol: FloatArray,
    limits: JointLimits,
    name: str,
) -> tuple[FloatArray, FloatArray]:
    """The samples within the joints' position limits, and the tolerance left to fit them.

    A joint whose samples reach past a limit (a limp joint taken there by hand, or resting on
    its stop) by at most a quarter of its tolerance is fitted within ``[lower + m, upper − m]``,
    ``m`` a quarter of its tolerance (a spline may overshoot its keys a little), with the
    tolerance less the excess and ``m``; one farther out is refused."""
    lim = limits.subset(names)
    excess = np.max(np.maximum(lim.lower - q, q - lim.upper), axis=0)
    bad = np.flatnonzero(excess > tol / 4.0)
    if bad.size:
        j = int(bad[0])
        k = int(np.argmax(np.maximum(lim.lower[j] - q[:, j], q[:, j] - lim.upper[j])))
        raise MotionError(
            f"clip {name}: the taught motion takes {names[j]} to {q[k, j]:.4g} "
            f"({math.degrees(q[k, j]):.1f}°) at {t[k]:.3f} s, outside its limits "
            f"[{math.degrees(lim.lower[j]):.1f}°, {math.degrees(lim.upper[j]):.1f}°]; a clip "
            "stays within them: teach it again inside the limits",
            joint=names[j],
        )
    touching = excess > -tol / 4.0  # at, past or within a quarter tolerance of a limit
    if not touching.any():
        return q, tol
    margin = np.where(touching, tol / 4.0, 0.0)
    inside = np.clip(q, lim.lower + margin, lim.upper - margin)
    moved = np.max(np.abs(inside - q), axis=0)
    return inside, tol - moved


def _too_fast(
    name: str, t: FloatArray, q: FloatArray, a: int, b: int, exc: MotionError
) -> MotionError:
    """Why the samples ``a`` and ``b`` (adjacent) cannot be keys of a clip within the limits."""
    last = t.size - 1
    if a == 0 or b == last:  # a clip starts and ends at rest
        what = "start" if a == 0 else "end"
        return MotionError(
            f"clip {name}: between {t[a]:.3f} s and {t[b]:.3f} s, at the {what} of the "
            f"record, {exc.joint or 'a joint'} cannot get between rest and the taught motion "
            f"within its limits ({exc.problem}); a clip starts and ends at rest: hold the rig "
            "still when the teaching starts and when it stops, and move it more slowly",
            joint=exc.joint,
        )
    return MotionError(
        f"clip {name}: the taught motion itself is too fast between {t[a]:.3f} s and "
        f"{t[b]:.3f} s ({exc.problem}); teach it more slowly",
        joint=exc.joint,
    )


def _number(x: float) -> str:
    """``x`` in full precision (YAML reads back the same float)."""
    text = repr(float(x))
    return "0.0" if text == "-0.0" else text


def clip_yaml(keys: Keyframes, description: str = "") -> str:
    """The clip of ``keys`` as a clip file (``docs/motion.md``, "File format"): ``angle_unit:
    rad`` (metres for prismatic joints), every key's absolute time ``at`` [s] and full pose,
    numbers in full precision — the file loads into the same clip.

    Args:
        keys: what :func:`simplify` chose.
        description: an optional one-line description.
    """
    clip = keys.clip
    kind = clip.interpolations[0].value
    lines = [f"clip: {clip.name}"]
    if description:
        lines.append(f"description: {_quoted(description)}")
    lines += [
        f"joints: [{', '.join(clip.joint_names)}]",
        "angle_unit: rad",
        f"interpolation: {kind}",
        "keys:",
    ]
    for k in range(clip.times.size):
        pose = ", ".join(
            f"{j}: {_number(clip.positions[k, i])}" for i, j in enumerate(clip.joint_names)
        )
        if k == 0:
            lines.append(f"  - pose: {{{pose}}}")
        else:
            lines.append(f"  - at: {_number(clip.times[k])}")
            lines.append(f"    pose: {{{pose}}}")
    return "\n".join(lines) + "\n"


def _quoted(text: str) -> str:
    """``text`` on one line as a double-quoted YAML scalar."""
    one_line = " ".join(text.split())
    escaped = one_line.replace("\\", "\\\\").replace('"', '\\"')
    return f'"{escaped}"'
