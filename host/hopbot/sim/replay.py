"""The plan replayed in MuJoCo by ideal servos, without firmware or servo model.

This separates the plan's physics from its execution: the plan JSON's phase
polynomials are evaluated in continuous time and followed by stiff PD joints
with no torque or speed limit, the phases switch like the firmware's (launch
and stance end on time, flight ends at the touchdown, after the last hop the
landing posture is held) but at once, with no debounce and no 50 Hz frames.
Where `hopbot sil` fails and the replay hops, the servo and the firmware's
timing are to blame; where the replay fails too, the plan itself does not
survive MuJoCo's contact physics.

``ReplayOptions(ankle="torque")`` asks what a torque-controlled ankle would
do: while the sole touches the ground in launch and stance, the ankle
applies the plan's own ankle torque (eq 3 with the foot pinned) instead of
holding its angle, so an attitude error no longer becomes an ankle torque;
in the air it holds its angle as before. No servo on the robot can do this
open loop; it is the experiment that says what the ankle would need.

The gains are the stiffest the explicit 0.25 ms physics step keeps stable:
the ankle drives only the 1 g sole and its 1e-4 kg m^2 of armature, so its
kp is limited to 200 N m/rad (kp dt^2 / I = 0.125); knee and hip, which
carry the legs and the body, take 3000 N m/rad.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from hopbot.model import joints
from hopbot.model import kinematics as kin
from hopbot.planfile import PlanFile
from hopbot.poly import Piecewise
from hopbot.sim import mjmodel as mm
from hopbot.sim.sil import (
    FALLEN_HIP,
    MIN_FLIGHT,
    SAMPLE_EVERY,
    SilResult,
    SilSeries,
    hops_of,
    standing_model,
)
from hopbot.table import layout as L
from hopbot.table.pack import KINDS


@dataclass(frozen=True)
class ReplayOptions:
    hops: int = 3
    idle: float = 0.3                                   # s standing before the launch
    kp: tuple[float, float, float] = (200.0, 3000.0, 3000.0)    # N m/rad
    kd: tuple[float, float, float] = (0.05, 5.0, 5.0)           # N m s/rad
    model: mm.ModelOptions = field(default_factory=mm.ModelOptions)
    after: float = 0.6                                  # s after the last planned hop
    ankle: str = "position"         # or "torque": the plan's ankle torque in contact

    def __post_init__(self) -> None:
        if self.ankle not in ("position", "torque"):
            raise ValueError(f"ankle must be 'position' or 'torque', got {self.ankle!r}")


def command(phase: Piecewise, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Servo angles and rates of a phase at local time t; from its end on the last
    angles are held at rest, as the firmware does."""
    if t >= phase.end:
        return phase(phase.end), np.zeros(3)
    return phase(t), phase(t, 1)


def _ankle_torque(plan: PlanFile, dt: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The planned ankle servo torque of launch and stance on a dt grid (servocomp)."""
    from hopbot.sim.servocomp import Reference

    ref = Reference(plan)
    out = {}
    for name in ("launch", "stance"):
        t = np.arange(0.0, plan.phase(name).duration + dt, dt)
        out[name] = (t, ref.at(name, t)[3][:, 0])
    return out


def replay(plan: PlanFile, options: ReplayOptions = ReplayOptions()) -> SilResult:
    """Replay the plan's phases in MuJoCo with ideal servos; hops as `hopbot sil`."""
    import mujoco

    robot = plan.robot
    obstacle = plan.obstacle.box
    planned = plan.reference
    phases = {p.name: p.servo for p in plan.phases}
    model, data, stand = standing_model(robot, plan, options.model)
    dt = model.opt.timestep
    kp, kd = np.asarray(options.kp, float), np.asarray(options.kd, float)
    ankle_tau = _ankle_torque(plan, dt) if options.ankle == "torque" else {}
    qi, vi = mm.servo_qpos(model), mm.servo_dofs(model)
    t_end = (options.idle + phases["launch"].end + options.hops
             * (phases["flight"].end + phases["stance"].end) + options.after)
    rec: dict[str, list] = {k: [] for k in ("t", "theta", "servo", "setpoint", "torque",
                                            "foot", "foot_angle", "contact")}
    starts: list[float] = []
    kinds: list[int] = []
    name, t0, touchdowns, airborne, fell = "idle", 0.0, 0, False, False
    hold = stand
    wall0 = time.perf_counter()
    for k in range(int(np.ceil(t_end / dt))):
        t = k * dt
        local = t - t0
        if name == "idle" and local >= options.idle:
            name, t0, local = "launch", t, 0.0
        elif name in ("launch", "stance") and local >= phases[name].end:
            name, t0, local = "flight", t, 0.0
        if name != "idle" and (not kinds or t0 != starts[-1]):
            starts.append(t0)
            kinds.append(KINDS.get(name, L.STATE_DONE))
        if name in ("idle", "done"):
            angle, rate = hold, np.zeros(3)
        else:
            angle, rate = command(phases[name], local)
        tau = kp * (angle - data.qpos[qi]) + kd * (rate - data.qvel[vi])
        if name in ankle_tau and data.ncon > 0:
            grid, values = ankle_tau[name]
            tau[0] = np.interp(local, grid, values)
        data.ctrl[:3] = tau
        mujoco.mj_step(model, data)
        contact = data.ncon > 0
        if not contact:
            airborne = True
        elif airborne and name == "flight" and t - t0 >= MIN_FLIGHT:
            touchdowns += 1
            hold = angle
            name, t0 = ("stance", t + dt) if touchdowns < options.hops else ("done", t + dt)
        if contact:
            airborne = False
        if k % SAMPLE_EVERY == 0 or (rec["contact"] and contact != rec["contact"][-1]):
            theta, foot, ankle = mm.paper_state(data)
            rec["t"].append(t + dt)
            rec["theta"].append(theta)
            foot_angle = float(joints.foot_angle(theta, (ankle,)))
            rec["servo"].append(joints.servo_angles(theta, foot_angle))
            rec["setpoint"].append(np.asarray(angle, float).copy())
            rec["torque"].append(tau.copy())
            rec["foot"].append(foot)
            rec["foot_angle"].append(foot_angle)
            rec["contact"].append(contact)
            if kin.joints(robot, theta, foot)[2, 1] < FALLEN_HIP:
                fell = True
                break
    wall = time.perf_counter() - wall0
    arr = {k: np.asarray(v) for k, v in rec.items()}
    series = SilSeries(t=arr["t"], theta=arr["theta"], servo=arr["servo"],
                       setpoint=arr["setpoint"], torque=arr["torque"], foot=arr["foot"],
                       foot_angle=arr["foot_angle"],
                       cog=arr["foot"] + kin.cog(robot, arr["theta"]),
                       contact=arr["contact"].astype(bool), frame_t=np.asarray(starts),
                       pulses=np.zeros((0, 3), int), phase=np.asarray(kinds, int))
    return SilResult(robot=robot, obstacle=obstacle, requested=options.hops,
                     hops=hops_of(robot, series, obstacle, planned, fell), series=series,
                     fell=fell, sim_time=float(series.t[-1]), wall_time=wall)
