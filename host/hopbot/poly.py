"""Point-to-point joint polynomials: the quintic (eq 21) and the sextic (eq 22).

A 6th-order polynomial that meets position, velocity and acceleration at
both ends of [0, T] is the quintic through the same six conditions plus
c * t^3 (T - t)^3, the only sextic shape whose value, slope and curvature
vanish at both ends. The paper's a6 (eq 22) and its foot-lift correction
b_i = K_i f_co (eq 26) both move that one shape, so hopbot carries a single
coefficient ``c`` per joint: c = a6-part + K_i / (t*^3 (T - t*)^3).
Coefficients are ascending powers of local time t in [0, T].
"""

from __future__ import annotations

import numpy as np
from numpy.polynomial import polynomial as P


def quintic(duration: float, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Coefficients (..., 6) of the quintic with start/end = (x, v, a) along the last axis."""
    t = float(duration)
    x0, v0, a0 = np.moveaxis(np.asarray(start, float), -1, 0)
    x1, v1, a1 = np.moveaxis(np.asarray(end, float), -1, 0)
    c0, c1, c2 = x0, v0, 0.5 * a0
    # Solve the 3x3 system for c3..c5 in closed form.
    dx = x1 - (c0 + c1 * t + c2 * t * t)
    dv = v1 - (c1 + 2 * c2 * t)
    da = a1 - 2 * c2
    c3 = (20 * dx - (8 * dv - da * t) * t) / (2 * t ** 3)
    c4 = (-30 * dx + (14 * dv - 2 * da * t) * t) / (2 * t ** 4)
    c5 = (12 * dx - (6 * dv - da * t) * t) / (2 * t ** 5)
    return np.stack([c0, c1, c2, c3, c4, c5], axis=-1)


def bump(duration: float) -> np.ndarray:
    """Coefficients (7,) of t^3 (T - t)^3."""
    t = float(duration)
    return np.array([0.0, 0.0, 0.0, t ** 3, -3 * t ** 2, 3 * t, -1.0])


def sextic(duration: float, start: np.ndarray, end: np.ndarray,
           shape: np.ndarray | float = 0.0) -> np.ndarray:
    """Coefficients (..., 7): the quintic plus ``shape`` * t^3 (T - t)^3 (eq 22)."""
    base = quintic(duration, start, end)
    base = np.concatenate([base, np.zeros(base.shape[:-1] + (1,))], axis=-1)
    return base + np.asarray(shape, float)[..., None] * bump(duration)


def correction_scale(duration: float, t_star: float) -> float:
    """1 / (t*^3 (T - t*)^3): K_i of eq 26 equals this times the shape coefficient."""
    return 1.0 / (t_star ** 3 * (duration - t_star) ** 3)


def evaluate(coeffs: np.ndarray, t: np.ndarray, derivative: int = 0) -> np.ndarray:
    """Value (or derivative) of each polynomial in ``coeffs`` (..., n) at times t.

    Returns shape t.shape + coeffs.shape[:-1].
    """
    coeffs = np.asarray(coeffs, float)
    flat = coeffs.reshape(-1, coeffs.shape[-1])
    if derivative:
        flat = P.polyder(flat, derivative, axis=1)
    values = P.polyval(np.asarray(t, float)[..., None], flat.T, tensor=False)
    return values.reshape(np.shape(t) + coeffs.shape[:-1])


def states(coeffs: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity and acceleration at t."""
    return evaluate(coeffs, t), evaluate(coeffs, t, 1), evaluate(coeffs, t, 2)
