"""The hop-to-rest optimizer's model of the robot on its servos, and what it
says of a solution.

`Model`: the multibody dynamics of the paper (eq 3 in stance, the flight
equations with the massless foot, the impact map of eqs 30-32 extended by
the sole's moment impulse for a flat-foot landing) driven through the servo
law (position gain with deadband, derivative gain, back-EMF damping,
reflected rotor inertia, gear friction; model/servo.py), as CasADi
functions the NLP (planner/hoprest.py) shoots with. `rollout`: a perturbed
robot's motion under a solution's targets on the firmware's frame grid (the
scenario NLP's start). `peak_of`: where a solution asks most of its servos.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ..model import Robot, joints
from ..model.servo import Servo

if TYPE_CHECKING:
    from .hoprest import Layout, Scenario, Solution

FRICTION_SPEED = 0.1    # rad/s over which the smoothed gear friction builds up
# Smoothing of the drive's clip at the line (fraction of stall): the clip is
# exact to 0.2 % below 0.85 of the line.
SATURATION_SMOOTHING = 0.05
S_MAP = joints.SERVO_FROM_THETA      # servo angles from absolute angles, foot flat
SOLE_INERTIA = 2e-4     # kg m^2 of the sole about the ankle: keeps the flight ankle regular
MAX_SHIFT = 3      # frames a scenario's lift-off or touchdown may move from the nominal


def _u(th):
    return ca.vertcat(ca.cos(th), ca.sin(th))


class Model:
    """Symbolic dynamics of the robot with its servos."""

    def __init__(self, robot: Robot, servo: Servo, saturate: float = 0.0,
                 sole_inertia: float = SOLE_INERTIA):
        self.robot, self.servo, self.sole_inertia = robot, servo, sole_inertia
        self.P = robot.mass_products
        self.c = robot.cog_arms
        self.I = robot.inertias
        self.M = robot.total_mass
        self.g = robot.gravity
        self.L = robot.lengths
        th = ca.SX.sym("th", 3)
        thd = ca.SX.sym("thd", 3)
        D = ca.SX(3, 3)
        H = ca.SX(3, 3)
        for j in range(3):
            for k in range(3):
                D[j, k] = self.P[j, k] * ca.cos(th[j] - th[k]) + (self.I[j] if j == k else 0)
                H[j, k] = self.P[j, k] * ca.sin(th[j] - th[k]) * thd[k]
        G = ca.vertcat(*[self.g * self.M * self.c[j] * ca.cos(th[j]) for j in range(3)])
        Jg = ca.horzcat(*[self.c[j] * ca.vertcat(-ca.sin(th[j]), ca.cos(th[j])) for j in range(3)])
        Jgd = ca.horzcat(*[-self.c[j] * _u(th[j]) * thd[j] for j in range(3)])
        self.f_DHG = ca.Function("DHG", [th, thd], [D, H @ thd, G, Jg, Jgd @ thd])
        # servo torque
        e = ca.SX.sym("e")
        w = ca.SX.sym("w")
        db = servo.deadband
        if db > 0:
            # smooth clip(e, -db, db); its curvature scale is eps
            eps = 0.5 * db
            clip = 0.5 * (ca.sqrt((e + db) ** 2 + eps ** 2) - ca.sqrt((e - db) ** 2 + eps ** 2))
        else:
            clip = 0
        drive = servo.kp * (e - clip) - servo.derivative_gain * w    # voltage command, N m
        if saturate:
            # the amplifier clips the drive at `saturate` x the stall torque
            # (1: the DC line; larger levels are the homotopy towards it)
            lev = float(saturate)
            v = drive / servo.stall_torque / lev
            eps = SATURATION_SMOOTHING
            v = 0.5 * (ca.sqrt((v + 1) ** 2 + eps ** 2) - ca.sqrt((v - 1) ** 2 + eps ** 2))
            delivered = servo.stall_torque * lev * v
        else:
            delivered = drive
        motor = delivered - servo.damping * w
        out = motor - servo.friction * ca.tanh(w / FRICTION_SPEED)
        self.f_servo = ca.Function("servo", [e, w], [out, drive / servo.stall_torque,
                                                      motor / servo.stall_torque])
        self._build()

    def servo_torque(self, u, s, sd):
        outs = [self.f_servo(u[i] - s[i], sd[i]) for i in range(3)]
        return (ca.vertcat(*[o[0] for o in outs]), ca.vertcat(*[o[1] for o in outs]),
                ca.vertcat(*[o[2] for o in outs]))

    def _build(self):
        Jr = self.servo.rotor_inertia
        S = ca.DM(S_MAP)
        # stance: x = (th, thd), foot flat: servo s = S th
        x = ca.SX.sym("x", 6)
        u = ca.SX.sym("u", 3)
        th, thd = x[:3], x[3:]
        D, Hq, G, Jg, Jgdq = self.f_DHG(th, thd)
        s, sd = S @ th, S @ thd
        tau, volt, mot = self.servo_torque(u, s, sd)
        Dt = D + Jr * (S.T @ S)
        thdd = ca.solve(Dt, S.T @ tau - Hq - G)
        acc = Jg @ thdd + Jgdq
        grf = self.M * (acc + ca.vertcat(0, self.g))
        cop = tau[0] / grf[1]
        self.f_stance = ca.Function("stance", [x, u], [ca.vertcat(thd, thdd)])
        # how the ground force answers a change of the servo torques (it is linear in them)
        self.f_grf_gain = ca.Function("grf_gain", [x], [self.M * Jg @ ca.solve(Dt, S.T)])
        self.f_stance_out = ca.Function("stance_out", [x, u],
                                        [grf, tau, volt, mot, cop, thdd])
        # flight: x = (th, XF, YF, a, thd, XFd, YFd, ad): 12
        xf = ca.SX.sym("xf", 12)
        thf, af = xf[:3], xf[5]
        thdf, pdf, adf = xf[6:9], xf[9:11], xf[11]
        D, Hq, G, Jg, Jgdq = self.f_DHG(thf, thdf)
        sf = ca.vertcat(af, thf[1] - thf[0], thf[2] - thf[1])
        sdf = ca.vertcat(adf, thdf[1] - thdf[0], thdf[2] - thdf[1])
        tauf, voltf, motf = self.servo_torque(u, sf, sdf)
        Sk = S[1:, :]
        Df = ca.SX(5, 5)
        Df[:3, :3] = D + Jr * (Sk.T @ Sk)
        Df[3:, :3] = self.M * Jg
        Df[:3, 3:] = self.M * Jg.T
        Df[3, 3] = Df[4, 4] = self.M
        rhs = ca.vertcat(Sk.T @ tauf[1:] - Hq - G, -self.M * Jgdq - ca.vertcat(0, self.M * self.g))
        qdd = ca.solve(Df, rhs)
        add = tauf[0] / (Jr + self.sole_inertia)
        self.f_flight = ca.Function("flight", [xf, u],
                                    [ca.vertcat(thdf, pdf, adf, qdd, add)])
        self.f_flight_out = ca.Function("flight_out", [xf, u], [tauf, voltf, motf])
        # impact: augmented q = (th, XF, YF, a); constraints XF' = YF' = 0, th1' - a' = 0
        Ma = ca.SX(6, 6)
        Ma[:5, :5] = Df
        Ma[5, 5] = Jr + self.sole_inertia
        Jc = ca.DM([[0, 0, 0, 1, 0, 0], [0, 0, 0, 0, 1, 0], [1, 0, 0, 0, 0, -1]])
        qd = ca.vertcat(thdf, pdf, adf)
        Minv_JcT = ca.solve(Ma, Jc.T)
        lam = -ca.solve(Jc @ Minv_JcT, Jc @ qd)
        qd_plus = qd + Minv_JcT @ lam
        self.f_impact = ca.Function("impact", [xf], [qd_plus[:3], lam])
        # kinematics: points of the robot relative to F
        self.f_points = ca.Function("points", [th], [ca.horzcat(
            ca.DM.zeros(2, 1), self.L[0] * _u(th[0]),
            self.L[0] * _u(th[0]) + self.L[1] * _u(th[1]),
            self.L[0] * _u(th[0]) + self.L[1] * _u(th[1]) + self.L[2] * _u(th[2]))])
        self.f_cog = ca.Function("cog", [th], [sum((self.c[j] * _u(th[j]) for j in range(3)),
                                                  ca.DM.zeros(2, 1))])
        # the capture point of the linear inverted pendulum at the COG's height:
        # with the CoP held there the COG comes to rest over it. With their
        # rates under the held target u (a sweep between the frames' nodes).
        cog = self.f_cog(th)
        Jg = self.f_DHG(th, thd)[3]
        v = Jg @ thd
        acc = self.f_stance_out(x, u)[0] / self.M - ca.vertcat(0, self.g)
        tc = ca.sqrt(cog[1] / self.g)
        cp = cog[0] + v[0] * tc
        cp_rate = v[0] + acc[0] * tc + v[0] * v[1] / (2 * ca.sqrt(cog[1] * self.g))
        self.f_capture = ca.Function("capture", [x, u], [cp, cp_rate, cog[0], v[0]])

    @staticmethod
    def rk4(f, x, u, h):
        k1 = f(x, u)
        k2 = f(x + h / 2 * k1, u)
        k3 = f(x + h / 2 * k2, u)
        k4 = f(x + h * k3, u)
        return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    @staticmethod
    def simulate(f, x, u, h, n) -> np.ndarray:
        """``x`` (numbers) after ``h`` s under the held target ``u``: ``n`` RK4 steps."""
        for _ in range(n):
            x = np.array(Model.rk4(f, ca.DM(x), ca.DM(u), h / n)).ravel()
        return x


def rollout(sc: Scenario, sol: Solution, layout: Layout, T: float,
            find_shift: bool = False) -> dict:
    """A scenario's motion under a solution's targets, simulated on the frame grid of
    the firmware's clock: every shooting defect starts at zero, only the events
    and the limits are off. With ``find_shift`` the lift-off is where the normal
    force first falls to zero and the touchdown where the foot first reaches the
    floor (each within MAX_SHIFT frames of the nominal ones, else the nominal
    frame); otherwise the scenario's ``shift`` is kept with the solution's
    fractions of the frame. Returns the motion and the shift (d, e)."""
    from scipy.optimize import brentq, least_squares
    m = Model(sc.robot, sc.servo)
    nP0, nF0, nL = layout.n_push, layout.n_flight, layout.n_land
    j_land = nP0 + nF0 - 1
    U = sol.targets

    def target(a):
        return U[min(a, j_land)]

    def still(th):
        return np.array(m.f_stance(ca.DM(np.r_[th, 0, 0, 0]), ca.DM(sol.u_rest))).ravel()[3:]
    th_rest = least_squares(still, sol.theta_rest).x

    sim = Model.simulate

    def load(x, a):
        return float(m.f_stance_out(ca.DM(x), ca.DM(target(a)))[0][1])

    def normal(h, x, a):
        return load(sim(m.f_stance, x, target(a), h, 2 * layout.sub_stance), a)

    def foot_y(h, x, a):
        return sim(m.f_flight, x, target(a), h, layout.sub_flight)[4]
    # push-off: the frame starts, then the lift-off frame's part up to h_lo
    XP = [np.r_[th_rest, 0, 0, 0]]
    d, h_lo = sc.shift[0], sol.h_lo
    if find_shift:
        d = 0
        for a in range(nP0 + MAX_SHIFT):
            y = sim(m.f_stance, XP[-1], target(a), T, layout.sub_stance)
            if load(y, a) <= 0:               # the foot unloads within frame a
                if abs(a - (nP0 - 1)) <= MAX_SHIFT and normal(1e-6, XP[-1], a) > 0:
                    d = a - (nP0 - 1)
                    h_lo = brentq(normal, 1e-6, T, args=(XP[-1], a), xtol=1e-7)
                break
            XP.append(y)
    nP = nP0 + d
    del XP[nP:]
    while len(XP) < nP:
        XP.append(sim(m.f_stance, XP[-1], target(len(XP) - 1), T, layout.sub_stance))
    XP.append(sim(m.f_stance, XP[-1], target(nP - 1), h_lo, 2 * layout.sub_stance))
    # flight: the lift-off frame's rest, the frame starts, the touchdown frame's part
    xlo = XP[-1]
    x = np.r_[xlo[:3], 0, 0, xlo[0], xlo[3:], 0, 0, xlo[3]]
    XF = [x, sim(m.f_flight, x, target(nP - 1), T - h_lo, max(1, layout.sub_flight // 2))]
    e, h_td = sc.shift[1], sol.h_td
    if find_shift:
        e = 0
        for a in range(nP, nP0 + nF0 + MAX_SHIFT):
            y = sim(m.f_flight, XF[-1], target(a), T, layout.sub_flight)
            if y[4] <= 0 and y[10] < 0:       # the foot reaches the floor within frame a
                if abs(a - j_land) <= MAX_SHIFT and XF[-1][4] > 0:
                    e = a - j_land
                    h_td = brentq(foot_y, 1e-6, T, args=(XF[-1], a), xtol=1e-7)
                break
            XF.append(y)
    nF = nF0 - d + e
    del XF[nF + 1:]
    while len(XF) < nF + 1:
        XF.append(sim(m.f_flight, XF[-1], target(nP + len(XF) - 2), T, layout.sub_flight))
    XF.append(sim(m.f_flight, XF[-1], target(nP + nF - 1), h_td, layout.sub_flight))
    xtd = XF[-1]
    XL = [np.r_[xtd[:3], np.array(m.f_impact(ca.DM(xtd))[0]).ravel()]]
    XL.append(sim(m.f_stance, XL[0], target(nP + nF - 1), T - h_td,
                  max(1, layout.sub_stance // 2)))
    for i in range(1, nL + 1):
        XL.append(sim(m.f_stance, XL[-1], U[j_land + i], T, layout.sub_stance))
    return {"theta_rest": th_rest, "h_lo": float(h_lo), "h_td": float(h_td),
            "x_push": np.array(XP), "x_flight": np.array(XF), "x_land": np.array(XL),
            "shift": (int(d), int(e))}


@dataclass(frozen=True)
class Peak:
    """Where a solution asks most of its servos (at the shooting nodes)."""

    use: float
    phase: str
    joint: str
    time: float            # s from the start of the push-off (servo time)


def peak_of(robot: Robot, servo: Servo, sol: Solution) -> Peak:
    """The largest servo drive of a solution over its frame starts.

    The drive peaks where a new target arrives (the error, and so the
    voltage, is largest at a frame start and decays within the frame), so
    the nodes carry the peak of each frame.
    """
    m = Model(robot, servo)
    lay, T = sol.layout, servo.frame
    nP, nF = lay.n_push, lay.n_flight
    rows: list[tuple[float, str, int, float]] = []
    for k in range(nP):
        volt = np.array(m.f_stance_out(sol.x_push[k], sol.targets[k])[2]).ravel()
        rows += [(abs(v), "push-off", j, k * T) for j, v in enumerate(volt)]
    t_lo = (nP - 1) * T + sol.h_lo
    for i in range(1, nF + 1):
        k = nP - 1 + i
        volt = np.array(m.f_flight_out(sol.x_flight[i], sol.targets[k])[1]).ravel()
        rows += [(abs(v), "flight", j, t_lo + (T - sol.h_lo) + (i - 1) * T)
                 for j, v in enumerate(volt)]
    j0 = nP + nF - 1
    t_td = (j0 * T) + sol.h_td
    for i in range(1, lay.n_land + 1):
        volt = np.array(m.f_stance_out(sol.x_land[i], sol.targets[j0 + i])[2]).ravel()
        rows += [(abs(v), "landing", j, t_td + (T - sol.h_td) + (i - 1) * T)
                 for j, v in enumerate(volt)]
    use, phase, joint, t = max(rows)
    return Peak(use=float(use), phase=phase, joint=("ankle", "knee", "hip")[joint], time=t)
