"""How far the spread of the segment masses and inertias tips the robot in flight.

In flight the angular momentum about the COG, mu_G = f_mu(theta) . theta'
(eq 18), keeps the value the push-off gave it. The servos move the joints
(q1 = theta2 - theta1, q2 = theta3 - theta2) and the attitude follows:

    theta1' = (mu_G - (f2 + f3) q1' - f3 q2') / (f1 + f2 + f3).

A robot whose masses or inertias differ from its description flies the same
joint motion (its servos track the same targets) with another f_mu (eq 19),
and with another mu_G from the same lift-off rates, so it touches down tipped
by the change of that rate integrated over the flight. To first order, per
segment mass and inertia p, d theta1(td) / dp = int d theta1' / dp dt; the
tilt spread is the root sum square of these over the spread's standard
deviations (uniform over +-spread: spread / sqrt 3).

It is what the damped plan of issue 13 loses hops to: its Monte Carlo's
clearance is linear in the drawn parameters, the body's inertia and the
lower leg's mass first, and the planner's own rollout of a perturbed robot
touches down tipped by what this integral predicts (docs/closed-loop.md,
"A flight the mass spread does not tip").
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..model import Robot
from ..model.spread import SEGMENT_PARAMETERS, Spread

# The parameters, in the order of the terms.
TERMS = SEGMENT_PARAMETERS


def rate_sensitivity(robot: Robot, spread: Spread = Spread()) -> ca.Function:
    """(theta, theta', theta_lo, theta'_lo) -> the 6 changes of theta1' (rad/s)
    that one standard deviation of each of :data:`TERMS` makes, at a flight
    state (theta, theta') after a lift-off at (theta_lo, theta'_lo)."""
    arms = ca.DM(robot.com_arms)
    m, inertia = ca.SX.sym("m", 3), ca.SX.sym("I", 3)
    total = ca.sum1(m)
    products = arms.T @ ca.diag(m) @ arms        # P_jk (robot.mass_products)
    cog = (m.T @ arms).T / total                 # c_j (robot.cog_arms)

    def f_mu(th):
        # eq 19: f_k = sum_j (P_jk - M c_j c_k) cos(theta_j - theta_k) + I_k
        return ca.vertcat(*[sum((products[j, k] - total * cog[j] * cog[k])
                                * ca.cos(th[j] - th[k]) for j in range(3)) + inertia[k]
                            for k in range(3)])
    th, thd, th_lo, thd_lo = (ca.SX.sym(n, 3) for n in ("th", "thd", "th_lo", "thd_lo"))
    mu = ca.dot(f_mu(th_lo), thd_lo)
    f = f_mu(th)
    rate = (mu - (f[1] + f[2]) * (thd[1] - thd[0]) - f[2] * (thd[2] - thd[1])) / ca.sum1(f)
    p = ca.vertcat(m, inertia)
    nominal = np.r_[robot.masses, robot.inertias]
    sd = np.r_[[spread.mass] * 3, [spread.inertia] * 3] / np.sqrt(3) * nominal
    d = ca.substitute(ca.jacobian(rate, p), p, ca.DM(nominal)) * ca.DM(sd).T
    return ca.Function("tilt_rate", [th, thd, th_lo, thd_lo], [d.T])


def tilt_terms(robot: Robot, theta, theta_dot, x_lo, steps, spread: Spread = Spread()):
    """The touchdown tilt per standard deviation of each of :data:`TERMS` (rad),
    by the trapezoid rule over flight states: ``theta`` and ``theta_dot`` (3, n),
    the absolute angles and their rates at the flight's n instants, ``x_lo`` the
    lift-off's stance state (theta, theta'), ``steps`` the n - 1 time steps
    between them. Symbolic (the NLP's variables) or numbers alike."""
    n = theta.shape[1]
    if len(steps) != n - 1:
        raise ValueError(f"{n} flight states need {n - 1} time steps, got {len(steps)}")
    rate = rate_sensitivity(robot, spread).map(n)(
        theta, theta_dot, ca.repmat(x_lo[:3], 1, n), ca.repmat(x_lo[3:], 1, n))
    return sum(0.5 * (rate[:, k] + rate[:, k + 1]) * steps[k] for k in range(n - 1))


def flight_steps(frame: float, n_flight: int, h_lo, h_td) -> list:
    """The time steps between a cycle's flight nodes (planner/hoprest.py): the rest
    of the lift-off frame after ``h_lo``, ``n_flight`` - 1 whole frames, and the
    touchdown frame's first ``h_td``."""
    return [frame - h_lo] + [frame] * (n_flight - 1) + [h_td]


def solution_terms(robot: Robot, sol, frame: float, spread: Spread = Spread()) -> np.ndarray:
    """:func:`tilt_terms` over a solution's flight nodes (a hoprest.Solution on
    ``frame`` s frames)."""
    steps = flight_steps(frame, sol.layout.n_flight, sol.h_lo, sol.h_td)
    fl = sol.x_flight.T
    return np.array(tilt_terms(robot, ca.DM(fl[:3]), ca.DM(fl[6:9]), ca.DM(sol.x_push[-1]),
                               steps, spread)).ravel()


def tilt_spread(robot: Robot, t: np.ndarray, theta: np.ndarray, theta_dot: np.ndarray,
                spread: Spread = Spread()) -> tuple[float, np.ndarray]:
    """The touchdown tilt spread (rad, 1 sd) and its terms (:data:`TERMS`) of a
    sampled flight: times ``t`` (n,) from the lift-off to the touchdown, the
    absolute angles and their rates (n, 3); the first sample is the lift-off."""
    t = np.asarray(t, float)
    theta, theta_dot = np.asarray(theta, float), np.asarray(theta_dot, float)
    x_lo = np.r_[theta[0], theta_dot[0]]
    terms = np.array(tilt_terms(robot, ca.DM(theta.T), ca.DM(theta_dot.T), ca.DM(x_lo),
                                np.diff(t), spread)).ravel()
    return float(np.linalg.norm(terms)), terms
