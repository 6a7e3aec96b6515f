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

from collections.abc import Sequence
from dataclasses import dataclass, field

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


@dataclass(frozen=True)
class Piecewise:
    """Consecutive polynomials, each in its own local time: one phase of a plan.

    ``coeffs`` (k, ..., n) holds k pieces of ascending coefficients (for a
    plan phase (k, 3, 7): ankle, knee, hip sextics); piece i runs for
    ``durations[i]`` from ``starts[i]``. Evaluation is vectorized over t; past
    the end the last value is held with every derivative zero (what the
    firmware does after a phase's polynomial), before 0 the first value.
    Derivatives of any order are exact (differentiated coefficients).
    """

    coeffs: np.ndarray
    durations: np.ndarray
    _derivatives: tuple[np.ndarray, ...] = field(init=False, repr=False, compare=False)
    _starts: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        c = np.array(self.coeffs, float)
        d = np.array(self.durations, float).reshape(-1)
        if c.ndim < 2 or len(c) != len(d) or not len(d):
            raise ValueError(f"Piecewise needs k pieces and k durations, got coefficients "
                             f"{c.shape} and {len(d)} durations")
        if not np.all(d > 0):
            raise ValueError(f"Piecewise durations must be positive, got {d.tolist()}")
        c.flags.writeable = False
        d.flags.writeable = False
        object.__setattr__(self, "coeffs", c)
        object.__setattr__(self, "durations", d)
        # Derivative coefficients of every order, flattened to (k, m, n) for one einsum.
        flat = c.reshape(len(d), -1, c.shape[-1])
        k = np.arange(c.shape[-1])
        derivs = [flat]
        for _ in range(c.shape[-1] - 1):
            nxt = np.zeros_like(flat)
            nxt[..., :-1] = derivs[-1][..., 1:] * k[1:]
            derivs.append(nxt)
        object.__setattr__(self, "_derivatives", tuple(derivs))
        starts = np.concatenate([[0.0], np.cumsum(d)[:-1]])
        starts.flags.writeable = False
        object.__setattr__(self, "_starts", starts)

    @staticmethod
    def of(pieces: Sequence[tuple[float, np.ndarray]]) -> Piecewise:
        """From (duration, coefficients) pairs in execution order."""
        return Piecewise(np.array([np.asarray(c, float) for _, c in pieces]),
                         np.array([float(d) for d, _ in pieces]))

    @property
    def starts(self) -> np.ndarray:
        """Local start time of each piece."""
        return self._starts

    @property
    def end(self) -> float:
        """Duration of the whole piecewise polynomial."""
        return float(self.durations.sum())

    @property
    def pieces(self) -> int:
        return len(self.durations)

    def __call__(self, t: np.ndarray | float, derivative: int = 0, *,
                 hold: bool = True) -> np.ndarray:
        """Value (or derivative) at times t: shape t.shape + coeffs.shape[1:-1].

        ``hold=False`` extends the first and last piece beyond the ends instead
        of holding: a caller that schedules the ends itself (simulate.py) then
        sees no derivative vanish where rounding puts t a hair past the end.
        """
        return self._evaluate(t, (derivative,), hold)[0]

    def states(self, t: np.ndarray | float, *, hold: bool = True,
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Value, first and second derivative at t."""
        x, v, a = self._evaluate(t, (0, 1, 2), hold)
        return x, v, a

    def _evaluate(self, t: np.ndarray | float, orders: tuple[int, ...],
                  hold: bool) -> list[np.ndarray]:
        t = np.asarray(t, float)
        shape = t.shape + self.coeffs.shape[1:-1]
        n = self.coeffs.shape[-1]
        end = self.end
        tau = np.clip(t, 0.0, end) if hold else t
        i = np.searchsorted(self._starts[1:], tau, side="right")
        p = (tau - self._starts[i])[..., None] ** np.arange(n)
        outside = ((t > end) | (t < 0.0))[..., None] if hold else None
        out = []
        for d in orders:
            if d >= n:
                out.append(np.zeros(shape))
                continue
            value = np.einsum("...jk,...k->...j", self._derivatives[d][i], p)
            if d and outside is not None:
                value = np.where(outside, 0.0, value)
            out.append(value.reshape(shape))
        return out
