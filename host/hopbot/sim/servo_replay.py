"""A hop-to-rest solution played in MuJoCo through the servo model.

MuJoCo shares none of the optimizer's equations: its own multibody
dynamics, soft contacts at the heel and toe, and the servos' one law
(model/servo.py) as the closed loop runs it (``mjmodel.ServoDrive``): the
drive clip(kp (e - clip(e, db)), +-stall) on each hinge, the reflected rotor
inertia as armature, the back-EMF as joint damping and the gear friction as
MuJoCo's Coulomb friction loss, the target changing once per frame, as the
firmware's pulses do. Phases switch as the
firmware switches them: the landing targets start at the first frame after
the touchdown is seen (foot switch debounced), and after the rest the next
push-off starts, so every hop begins from the state the last one left.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from hopbot.model import kinematics as kin
from hopbot.model.robot import Robot
from hopbot.model.servo import Servo
from hopbot.planner.hoprest import Obstacle, Solution
from hopbot.sim import mjmodel


@dataclass(frozen=True)
class ReplayOptions:
    hops: int = 5
    rest: float = 1.0            # s of rest targets after each settle
    settle_first: float = 0.5    # s standing before the first push-off
    debounce: float = 0.002      # s the sole must touch before the switch counts
    timestep: float = 2.5e-4
    solref: tuple[float, float] = (0.005, 1.0)
    sole_mass: float = 1e-3      # MuJoCo needs a little mass and inertia on the sole
    sole_inertia: float = 1e-5


@dataclass(frozen=True)
class HopResult:
    liftoff: float               # s from this hop's push-off start
    touchdown: float
    apex: float                  # highest COG in flight over the COG at rest before it, m
    landing_x: float             # foot x at touchdown from this hop's take-off foot, m
    clearance: float             # least distance of the sole to the obstacle box, m
    clearance_time: float        # when it was least, s from this hop's push-off start
    rest_ok: bool                # at rest (|v_G| < 1 cm/s, heel and toe down 0.5 s) after it


@dataclass(frozen=True)
class Replay:
    hops: tuple[HopResult, ...]
    t: np.ndarray
    cog: np.ndarray
    foot: np.ndarray

    @property
    def good_hops(self) -> int:
        """Consecutive hops from the first that cleared the box and came to rest."""
        n = 0
        for h in self.hops:
            if h.clearance < 0.002 or not h.rest_ok:
                break
            n += 1
        return n


def steps_per_frame(servo: Servo, options: ReplayOptions) -> int:
    """Physics steps per frame: a whole number, so targets change on the frame grid."""
    return max(1, round(servo.frame / options.timestep))


def build(robot: Robot, servo: Servo, options: ReplayOptions = ReplayOptions()):
    """MuJoCo model, data and the servos on its hinges (``mjmodel.ServoDrive``)."""
    mo = replace(mjmodel.ModelOptions(), timestep=servo.frame / steps_per_frame(servo, options),
                 solref=options.solref,
                 sole_mass=options.sole_mass, sole_inertia=options.sole_inertia)
    model, data = mjmodel.build(robot, mo)
    return model, data, mjmodel.ServoDrive.on(model, servo)


def _sole_box_distance(robot: Robot, foot: np.ndarray, phi: float, x0: float,
                       ob: Obstacle) -> float:
    """Least distance between the sole segment and the box [x0, x0+L] x [0, H]."""
    c, s = math.cos(phi), math.sin(phi)
    pts = np.linspace(-robot.heel, robot.toe, 41)
    px = foot[0] + pts * c
    py = foot[1] + pts * s
    dx = np.maximum.reduce([x0 - px, np.zeros_like(px), px - (x0 + ob.length)])
    dy = np.maximum(py - ob.height, 0.0)
    inside = (dx == 0) & (dy == 0)
    d = np.hypot(dx, dy)
    return float(-1.0 if inside.any() else d.min())


def replay(robot: Robot, servo: Servo, sol: Solution, obstacle: Obstacle,
           options: ReplayOptions = ReplayOptions()) -> Replay:
    """Play the solution's targets for ``options.hops`` hops (see the module doc)."""
    import mujoco

    T = servo.frame
    model, data, drive = build(robot, servo, options)
    floor = model.geom("floor").id
    sole_geoms = {model.geom("heel").id, model.geom("toe").id}
    lay = sol.layout
    nP, nF = lay.n_push, lay.n_flight
    push = sol.targets[:nP]
    flight = sol.targets[nP:nP + nF]
    land = sol.targets[nP + nF:]
    n_rest = round(options.rest / T)
    # the stand, foot flat at x = 0
    th = sol.theta_rest
    mjmodel.set_state(model, data, th, th[0], np.array([0.0, 0.0]))
    mujoco.mj_forward(model, data)

    def contacts() -> tuple[bool, bool]:
        heel = toe = False
        for i in range(data.ncon):
            c = data.contact[i]
            g = {c.geom1, c.geom2}
            if floor in g and g & sole_geoms:
                if model.geom("heel").id in g:
                    heel = True
                if model.geom("toe").id in g:
                    toe = True
        return heel, toe

    def state():
        return mjmodel.paper_state(data)

    def cog_now():
        theta, foot, _ = state()
        return foot + kin.cog(robot, theta)

    ts, cogs, feet = [], [], []
    steps = steps_per_frame(servo, options)

    # The optimizer's targets are angles, one set per frame: never a pulse missing.
    servos = drive.bank.start(sol.u_rest)

    def step(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, bool]:
        """One physics step under targets u, recorded: (theta, foot, ankle, sole down)."""
        nonlocal servos
        servos = drive.bank.command(servos, u)
        drive.apply(data, servos)
        mujoco.mj_step(model, data)
        servos = drive.bank.step(servos, model.opt.timestep)
        theta, foot, ankle = state()
        ts.append(data.time)
        cogs.append(foot + kin.cog(robot, theta))
        feet.append(foot.copy())
        return theta, foot, ankle, any(contacts())

    def run_frame(u: np.ndarray) -> None:
        for _ in range(steps):
            step(u)

    for _ in range(round(options.settle_first / T)):
        run_frame(sol.u_rest)
    results = []
    x_start = state()[1][0]
    for _ in range(options.hops):
        t0 = data.time
        cog_rest = cog_now()[1]
        lift = None
        for u in push:
            for _ in range(steps):
                down = step(u)[3]
                if lift is None and not down:
                    lift = data.time - t0
        # flight: until the debounced touchdown, then the landing from the next frame
        touch_t = None
        down_since = None
        i = 0
        clearance, clear_t = math.inf, math.nan
        apex = -math.inf
        x0 = x_start + sol.values["obstacle_x"]
        while touch_t is None and data.time - t0 < nP * T + 3 * nF * T:
            u = flight[min(i, nF - 1)]
            for _ in range(steps):
                theta, foot, ankle, down = step(u)
                if lift is None and not down:
                    lift = data.time - t0
                if lift is not None:
                    apex = max(apex, cogs[-1][1] - cog_rest)
                    d = _sole_box_distance(robot, foot, theta[0] - ankle, x0, obstacle)
                    if d < clearance:
                        clearance, clear_t = d, data.time - t0
                if lift is not None and down:
                    down_since = data.time if down_since is None else down_since
                    if touch_t is None and data.time - down_since >= options.debounce:
                        touch_t = down_since
                        td_x = foot[0] - x_start
                elif not down:
                    down_since = None
            i += 1
        if touch_t is None:
            results.append(HopResult(lift or math.nan, math.nan, apex, math.nan, clearance,
                                     clear_t, False))
            break
        for u in land:
            run_frame(u)
        # rest: at rest and both ends down for the last 0.5 s of it
        ok_frames = 0
        need = round(0.5 / T)
        for _ in range(n_rest):
            heel, toe = contacts()
            v = (cogs[-1] - cogs[-steps]) / T
            ok_frames = ok_frames + 1 if heel and toe and np.hypot(*v) < 0.01 else 0
            run_frame(sol.u_rest)
        results.append(HopResult(liftoff=lift if lift is not None else math.nan,
                                 touchdown=touch_t - t0, apex=apex, landing_x=td_x,
                                 clearance=clearance, clearance_time=clear_t,
                                 rest_ok=ok_frames >= need))
        x_start = state()[1][0]
    return Replay(hops=tuple(results), t=np.array(ts), cog=np.array(cogs),
                  foot=np.array(feet))


def planned_figures(robot: Robot, servo: Servo, sol: Solution) -> dict[str, float]:
    """The solution's own lift-off, touchdown (s from the push-off start), apex
    (highest COG at the flight's shooting nodes over the rest COG, m) and
    landing x (m), to hold the replay against."""
    lay, T = sol.layout, servo.frame
    rest = kin.cog(robot, sol.theta_rest)[1]
    cog_y = [kin.cog(robot, x[:3])[1] + x[4] for x in sol.x_flight]
    return {"liftoff": (lay.n_push - 1) * T + sol.h_lo,
            "touchdown": (lay.n_push + lay.n_flight - 1) * T + sol.h_td,
            "apex": max(cog_y) - rest, "landing_x": sol.values["hop"]}
