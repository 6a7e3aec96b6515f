"""Quintic and sextic boundary polynomials (eqs 21, 22, 26)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hopbot import poly

finite = st.floats(-5, 5)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.05, 1.0), st.lists(finite, min_size=6, max_size=6), finite)
def test_sextic_meets_six_conditions(duration, bc, shape):
    """Any shape coefficient keeps value, slope and curvature at both ends."""
    start, end = np.array(bc[:3]), np.array(bc[3:])
    c = poly.sextic(duration, start, end, shape)
    for t, want in ((0.0, start), (duration, end)):
        got = [poly.evaluate(c, t, d) for d in range(3)]
        np.testing.assert_allclose(got, want, atol=1e-7 * (1 + abs(shape) * duration ** 6))


def test_bump_is_the_only_free_shape():
    """t^3 (T-t)^3 and its first two derivatives vanish at both ends."""
    b = poly.bump(0.3)
    for d in range(3):
        for t in (0.0, 0.3):
            assert abs(poly.evaluate(b, t, d)) < 1e-12
    assert abs(poly.evaluate(b, 0.15) - 0.15 ** 6) < 1e-15


def test_correction_scale_normalizes_at_t_star():
    """f_co(t*) = 1 (eq 26)."""
    t_f, t_star = 0.2, 0.07
    f = poly.evaluate(poly.bump(t_f), t_star) * poly.correction_scale(t_f, t_star)
    assert abs(f - 1.0) < 1e-12


def test_piecewise_is_each_piece_in_local_time_with_exact_derivatives():
    """Any derivative order equals numpy's polyder of the piece that owns t."""
    rng = np.random.default_rng(3)
    coeffs = rng.normal(size=(3, 2, 7))
    durations = np.array([0.2, 0.1, 0.3])
    pw = poly.Piecewise(coeffs, durations)
    assert pw.end == pytest.approx(0.6)
    t = np.array([0.0, 0.05, 0.2, 0.25, 0.31, 0.59, 0.6])
    owner = np.array([0, 0, 1, 1, 2, 2, 2])
    local = t - pw.starts[owner]
    for d in range(8):
        got = pw(t, d)
        assert got.shape == (len(t), 2)
        want = [[np.polynomial.polynomial.polyval(x, np.polynomial.polynomial.polyder(c, d))
                 if d else np.polynomial.polynomial.polyval(x, c) for c in coeffs[i]]
                for x, i in zip(local, owner)]
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)


def test_piecewise_holds_after_its_end_unless_asked_to_extend():
    pw = poly.Piecewise([[[1.0, 2.0, 3.0]]], [0.5])
    np.testing.assert_allclose(pw(np.array([0.7, 2.0])), [[1 + 1 + 0.75]] * 2)
    np.testing.assert_allclose(pw(2.0, 1), [0.0])
    np.testing.assert_allclose(pw(2.0, 1, hold=False), [2 + 12.0])
    x, v, a = pw.states(0.25)
    np.testing.assert_allclose([x[0], v[0], a[0]], [1 + 0.5 + 0.1875, 2 + 1.5, 6.0])
    assert pw(np.zeros((2, 4))).shape == (2, 4, 1)


def test_piecewise_refuses_mismatched_or_empty_pieces():
    with pytest.raises(ValueError, match="k pieces and k durations"):
        poly.Piecewise(np.zeros((2, 3, 7)), [0.1])
    with pytest.raises(ValueError, match="positive"):
        poly.Piecewise(np.zeros((1, 3, 7)), [0.0])
