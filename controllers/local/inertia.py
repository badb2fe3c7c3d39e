"""Rigid-body inertial parameters (thesis §5.3, 5.8–5.11).

An :class:`Inertia` holds a link's mass [kg], its centre of mass [m] in the link frame and its
inertia tensor about the centre of mass [kg·m²] in link-frame axes.  Helpers turn a uniform box
into a tensor, move a tensor between points (parallel-axis theorem, 5.11), rotate it and merge
bodies (used when a fixed joint welds a link to its parent).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from motiond.controllers.local.frames import Array

__all__ = ["Inertia", "box_inertia", "parallel_axis"]


def box_inertia(mass: float, size: ArrayLike) -> Array:
    """Centroidal tensor of a uniform box (§5.3; the thesis' Izz lacks its /12).

    Args:
        mass: [kg].
        size: edge lengths ``(lx, ly, lz)`` along the box's axes [m].

    Returns:
        ``diag(m(ly²+lz²)/12, m(lx²+lz²)/12, m(lx²+ly²)/12)`` [kg·m²].
    """
    lx, ly, lz = (float(v) for v in np.asarray(size, dtype=np.float64))
    return (mass / 12.0) * np.diag([ly * ly + lz * lz, lx * lx + lz * lz, lx * lx + ly * ly])


def parallel_axis(mass: float, tensor_at_com: ArrayLike, offset: ArrayLike) -> Array:
    """Tensor about a point displaced by ``offset`` [m] from the COM (5.11).

    ``I_P = I_C + m (|d|² E − d dᵀ)`` with ``d`` the vector from P to the COM (the sign of
    ``d`` does not matter).
    """
    d = np.asarray(offset, dtype=np.float64)
    Ic = np.asarray(tensor_at_com, dtype=np.float64)
    return Ic + mass * (float(d @ d) * np.eye(3) - np.outer(d, d))


def _symmetric(tensor: ArrayLike) -> Array:
    Ic = np.asarray(tensor, dtype=np.float64)
    if Ic.shape != (3, 3):
        raise ValueError(f"an inertia tensor must be 3×3 (got shape {Ic.shape})")
    out: Array = 0.5 * (Ic + Ic.T)
    return out


@dataclass(frozen=True, init=False, eq=False)
class Inertia:
    """Inertial parameters of one link, in the link's frame.

    Attributes:
        mass: [kg] (≥ 0).
        com: centre of mass in link coordinates [m], (3,).
        tensor: inertia tensor about the COM, link axes [kg·m²], (3, 3) (zero: a point mass).
    """

    mass: float
    com: Array
    tensor: Array

    def __init__(
        self, mass: float = 0.0, com: ArrayLike = (0.0, 0.0, 0.0), tensor: ArrayLike | None = None
    ) -> None:
        c = np.asarray(com, dtype=np.float64).reshape(3)
        Ic = _symmetric(np.zeros((3, 3)) if tensor is None else tensor)
        m = float(mass)
        if not np.isfinite(m) or m < 0.0:
            raise ValueError(f"mass must be finite and ≥ 0 kg (got {mass})")
        if not (np.all(np.isfinite(c)) and np.all(np.isfinite(Ic))):
            raise ValueError("com and inertia tensor must be finite")
        eig = np.linalg.eigvalsh(Ic)
        scale = max(1e-12, float(np.max(np.abs(eig))))
        if eig[0] < -1e-9 * scale:
            raise ValueError(
                f"an inertia tensor must be positive semi-definite (eigenvalues {eig})"
            )
        a, b, top = eig
        if a + b < top - 1e-9 * scale:
            raise ValueError(
                f"an inertia tensor must satisfy the triangle inequality (eigenvalues {eig})"
            )
        object.__setattr__(self, "mass", m)
        object.__setattr__(self, "com", c)
        object.__setattr__(self, "tensor", Ic)

    @classmethod
    def box(cls, mass: float, size: ArrayLike, com: ArrayLike = (0.0, 0.0, 0.0)) -> Inertia:
        """A uniform box of edge lengths ``size`` [m] centred at ``com``, axes along the link's."""
        return cls(mass, np.asarray(com, dtype=np.float64), box_inertia(mass, size))

    @classmethod
    def about_point(
        cls, mass: float, com: ArrayLike, tensor: ArrayLike, point: ArrayLike
    ) -> Inertia:
        """From a tensor given about ``point`` (link coordinates) rather than the COM (5.11)."""
        c = np.asarray(com, dtype=np.float64)
        d = c - np.asarray(point, dtype=np.float64)
        Ic = np.asarray(tensor, dtype=np.float64) - mass * (
            float(d @ d) * np.eye(3) - np.outer(d, d)
        )
        return cls(mass, c, Ic)

    def tensor_about(self, point: ArrayLike) -> Array:
        """The tensor about ``point`` (link coordinates) [kg·m²]."""
        return parallel_axis(self.mass, self.tensor, self.com - np.asarray(point, dtype=np.float64))

    def transformed(self, T: ArrayLike) -> Inertia:
        """The same body seen from a frame A, given ``A_T_link`` (4×4)."""
        M = np.asarray(T, dtype=np.float64)
        R = M[:3, :3]
        return Inertia(self.mass, R @ self.com + M[:3, 3], R @ self.tensor @ R.T)

    @staticmethod
    def combined(parts: Iterable[Inertia]) -> Inertia:
        """The inertia of rigidly joined bodies (all in one frame)."""
        items = list(parts)
        mass = sum(p.mass for p in items)
        if mass == 0.0:
            return Inertia()
        com = sum((p.mass * p.com for p in items), np.zeros(3)) / mass
        tensor = sum((p.tensor_about(com) for p in items), np.zeros((3, 3)))
        return Inertia(mass, com, tensor)
