"""Exact extrema of polynomials on [0, 1] (scalar and batched) against dense sampling."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from motiond.controllers.motion.polynomial import (
    range_on_unit_interval,
    range_on_unit_interval_batch,
)


@given(
    st.integers(0, 5),
    st.lists(st.floats(-10.0, 10.0), min_size=6 * 7, max_size=6 * 7),
    st.integers(0, 6),
)
def test_extrema_match_dense_sampling(deg: int, flat: list[float], zero_lead: int) -> None:
    c = np.array(flat).reshape(6, 7)[: deg + 1]
    if deg > 0:
        c[deg, zero_lead] = 0.0  # a column of lower degree than the others
    s = np.linspace(0.0, 1.0, 20001)
    dense = np.array([np.polynomial.polynomial.polyval(s, c[:, j]) for j in range(7)])
    lo, hi = range_on_unit_interval_batch(c)
    scale = 1.0 + np.max(np.abs(c))
    # Exact extrema bound the samples and are attained to sampling accuracy.
    assert np.all(lo <= dense.min(axis=1) + 1e-9 * scale)
    assert np.all(hi >= dense.max(axis=1) - 1e-9 * scale)
    np.testing.assert_allclose(lo, dense.min(axis=1), atol=1e-5 * scale)
    np.testing.assert_allclose(hi, dense.max(axis=1), atol=1e-5 * scale)
    for j in range(7):
        slo, shi = range_on_unit_interval(c[:, j])
        assert abs(slo - lo[j]) <= 1e-9 * scale
        assert abs(shi - hi[j]) <= 1e-9 * scale
