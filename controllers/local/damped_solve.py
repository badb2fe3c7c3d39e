"""Small dense solves as generated straight-line Python: damped least-squares steps and SPD
systems (a mass matrix).

An IK step solves ``(CᵀC + dI) x = Cᵀe`` for a block of ``k`` Jacobian columns ``C`` of
``r`` rows each (5×6 for a 5-DOF arm's full pose, 4×3 for a finger's position).  In plain
Python a loop-based Cholesky pays interpreter overhead for every index; here the solver of
each shape is written out once (at first use) as one function whose every intermediate is a
local variable — about three times faster at these sizes.

Two forms, equal for ``d > 0`` (push-through identity ``(CᵀC + dI)⁻¹Cᵀ = Cᵀ(CCᵀ + dI)⁻¹``),
of which the smaller system is generated:

- ``k ≤ r``: Cholesky of the k×k ``CᵀC + dI``, then ``x``;
- ``k > r``: Cholesky of the r×r ``CCᵀ + dI``, ``y``, then ``x = Cᵀy``.

A solver returns None when a pivot is not positive (the system is not numerically positive
definite, which for ``d > 0`` only rounding can cause); the caller then falls back to LU.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

__all__ = ["MAX_GENERATED", "DampedSolver", "SpdSolver", "damped_solver", "spd_solver"]

DampedSolver = Callable[[Sequence[Sequence[float]], Sequence[float], float], "list[float] | None"]
"""``solver(C, e, d)``: C the k columns (each r floats), e the r errors, d the damping."""

SpdSolver = Callable[[Sequence[Sequence[float]], Sequence[float]], "list[float] | None"]
"""``solver(A, b)``: ``A⁻¹b`` for a symmetric positive-definite A (its lower triangle is read)."""

MAX_GENERATED = 12
"""Largest system (min(k, r)) written out; bigger blocks use the loop form."""

_CACHE: dict[tuple[int, int], DampedSolver] = {}
_SPD_CACHE: dict[int, SpdSolver] = {}


def _sum(terms: list[str]) -> str:
    return " + ".join(terms) if terms else "0.0"


def _cholesky_lines(size: int, a: Callable[[int, int], str], rhs: list[str]) -> list[str]:
    """Lines computing ``l{i}_{j}`` from the lower triangle ``a(i, j)`` and ``s{i}`` solving
    ``L Lᵀ s = rhs`` (forward then backward substitution)."""
    out: list[str] = []
    for i in range(size):
        for j in range(i):
            acc = a(i, j) + "".join(f" - l{i}_{t} * l{j}_{t}" for t in range(j))
            out.append(f"l{i}_{j} = ({acc}) / l{j}_{j}")
        acc = a(i, i) + "".join(f" - l{i}_{t} * l{i}_{t}" for t in range(i))
        out.append(f"l{i}_{i} = {acc}")
        out.append(f"if not l{i}_{i} > 0.0:")
        out.append("    return None")
        out.append(f"l{i}_{i} = sqrt(l{i}_{i})")
    for i in range(size):
        acc = rhs[i] + "".join(f" - l{i}_{t} * y{t}" for t in range(i))
        out.append(f"y{i} = ({acc}) / l{i}_{i}")
    for i in range(size - 1, -1, -1):
        acc = f"y{i}" + "".join(f" - l{t}_{i} * s{t}" for t in range(i + 1, size))
        out.append(f"s{i} = ({acc}) / l{i}_{i}")
    return out


def _source(k: int, r: int) -> str:
    lines = [f"def solve_{k}x{r}(C, e, d):"]
    body: list[str] = []
    body.append(", ".join(f"c{j}" for j in range(k)) + (", = C" if k == 1 else " = C"))
    for j in range(k):
        body.append(
            ", ".join(f"c{j}_{i}" for i in range(r)) + (", = " if r == 1 else " = ") + f"c{j}"
        )
    body.append(", ".join(f"e{i}" for i in range(r)) + (", = e" if r == 1 else " = e"))
    if k <= r:
        for a in range(k):
            for b in range(a + 1):
                body.append(f"a{a}_{b} = {_sum([f'c{a}_{i} * c{b}_{i}' for i in range(r)])}")
            body.append(f"a{a}_{a} += d")
            body.append(f"g{a} = {_sum([f'c{a}_{i} * e{i}' for i in range(r)])}")
        body += _cholesky_lines(k, lambda i, j: f"a{i}_{j}", [f"g{i}" for i in range(k)])
        body.append("return [" + ", ".join(f"s{j}" for j in range(k)) + "]")
    else:
        for a in range(r):
            for b in range(a + 1):
                body.append(f"a{a}_{b} = {_sum([f'c{j}_{a} * c{j}_{b}' for j in range(k)])}")
            body.append(f"a{a}_{a} += d")
        body += _cholesky_lines(r, lambda i, j: f"a{i}_{j}", [f"e{i}" for i in range(r)])
        body.append(
            "return ["
            + ", ".join(_sum([f"c{j}_{i} * s{i}" for i in range(r)]) for j in range(k))
            + "]"
        )
    return "\n".join(lines + ["    " + line for line in body]) + "\n"


def _spd_source(k: int) -> str:
    body = [", ".join(f"r{i}" for i in range(k)) + (", = A" if k == 1 else " = A")]
    for i in range(k):
        body.append(
            ", ".join(f"a{i}_{j}" for j in range(i + 1))
            + f"{',' if i == 0 else ''} = r{i}[: {i + 1}]"
        )
    body.append(", ".join(f"b{i}" for i in range(k)) + (", = b" if k == 1 else " = b"))
    body += _cholesky_lines(k, lambda i, j: f"a{i}_{j}", [f"b{i}" for i in range(k)])
    body.append("return [" + ", ".join(f"s{j}" for j in range(k)) + "]")
    return "\n".join([f"def spd_solve_{k}(A, b):"] + ["    " + line for line in body]) + "\n"


def _cholesky_loop(A: Sequence[Sequence[float]], rhs: Sequence[float]) -> list[float] | None:
    """``A⁻¹ rhs`` by a loop Cholesky (any size; lower triangle read); None if not PD."""
    size = len(rhs)
    L = [[0.0] * size for _ in range(size)]
    for i in range(size):
        for j in range(i + 1):
            s = A[i][j] - sum(L[i][t] * L[j][t] for t in range(j))
            if i == j:
                if not s > 0.0:
                    return None
                L[i][i] = math.sqrt(s)
            else:
                L[i][j] = s / L[j][j]
    y = [0.0] * size
    for i in range(size):
        y[i] = (rhs[i] - sum(L[i][t] * y[t] for t in range(i))) / L[i][i]
    x = [0.0] * size
    for i in range(size - 1, -1, -1):
        x[i] = (y[i] - sum(L[t][i] * x[t] for t in range(i + 1, size))) / L[i][i]
    return x


def _loop_solver(C: Sequence[Sequence[float]], e: Sequence[float], d: float) -> list[float] | None:
    """The same solve with loops (any size): Cholesky of the smaller normal matrix."""
    k, r = len(C), len(e)
    if k <= r:
        A = [[sum(x * y for x, y in zip(ci, cj, strict=True)) for cj in C] for ci in C]
        rhs = [sum(x * y for x, y in zip(c, e, strict=True)) for c in C]
    else:
        rows = list(zip(*C, strict=True))
        A = [[sum(x * y for x, y in zip(ra, rb, strict=True)) for rb in rows] for ra in rows]
        rhs = list(e)
    for i in range(len(rhs)):
        A[i][i] += d
    x = _cholesky_loop(A, rhs)
    if x is None:
        return None
    if k <= r:
        return x
    return [sum(c[i] * x[i] for i in range(r)) for c in C]


def damped_solver(k: int, r: int) -> DampedSolver:
    """The solver of ``(CᵀC + dI) x = Cᵀe`` for k columns of r rows (generated on first use)."""
    if k < 1 or r < 1:
        raise ValueError(f"a damped solve needs k ≥ 1 columns and r ≥ 1 rows (got {k}, {r})")
    if min(k, r) > MAX_GENERATED:
        return _loop_solver
    fn = _CACHE.get((k, r))
    if fn is None:
        namespace: dict[str, object] = {"sqrt": math.sqrt}
        exec(compile(_source(k, r), f"<damped_solve {k}x{r}>", "exec"), namespace)
        generated = namespace[f"solve_{k}x{r}"]
        assert callable(generated)
        fn = generated
        _CACHE[(k, r)] = fn
    return fn


def spd_solver(k: int) -> SpdSolver:
    """The solver of ``A x = b`` for a k×k symmetric positive-definite A (e.g. a mass matrix)
    by a written-out Cholesky (generated on first use; loops beyond ``MAX_GENERATED``)."""
    if k < 1:
        raise ValueError(f"an SPD solve needs k ≥ 1 (got {k})")
    if k > MAX_GENERATED:
        return _cholesky_loop
    fn = _SPD_CACHE.get(k)
    if fn is None:
        namespace: dict[str, object] = {"sqrt": math.sqrt}
        exec(compile(_spd_source(k), f"<spd_solve {k}>", "exec"), namespace)
        generated = namespace[f"spd_solve_{k}"]
        assert callable(generated)
        fn = generated
        _SPD_CACHE[k] = fn
    return fn
