"""Quintic and sextic boundary polynomials (eqs 21, 22, 26)."""

import numpy as np
from hypothesis import given, settings, strategies as st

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
