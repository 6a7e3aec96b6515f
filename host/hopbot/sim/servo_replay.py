"""A hop-to-rest plan played in MuJoCo through the servo model (no firmware).

MuJoCo shares none of the optimizer's equations: its own multibody
dynamics, soft contacts at the heel and toe, and the servos' one law
(model/servo.py) as the closed loop runs it (``mjmodel.ServoDrive``): the
drive clip(kp (e - clip(e, db)), +-stall) on each hinge, the reflected rotor
inertia as armature, the back-EMF as joint damping and the gear friction as
MuJoCo's Coulomb friction loss, the target changing once per frame to the
plan file's phase value at that frame, as the firmware's pulses do. Phases
switch as the firmware switches them: launch, then flight until the
touchdown is seen (foot switch debounced), the stance (landing, rest,
push-off) from the next frame, flight again, so every hop begins from the
state the last one left.

A hop counts (issue 12's judgement) when the whole robot clears the
obstacle by ``clearance`` (2 mm), the heel lands past its far edge, the
sole does not lose contact for more than ``contact_gap`` (10 ms) after the
touchdown, and the robot is at rest (|v_COG| < 1 cm/s, heel and toe loaded)
for the last ``rest_window`` (0.5 s) before the next push-off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from hopbot.model import kinematics as kin
from hopbot.model.robot import Robot
from hopbot.model.servo import Servo
from hopbot.planfile import PlanFile, PlanFileError
from hopbot.planner import checks as chk
from hopbot.sim import mjmodel


@dataclass(frozen=True)
class ReplayOptions:
    hops: int = 5
    settle_first: float = 0.5    # s standing before the first push-off
    debounce: float = 0.002      # s the sole must touch before the switch counts
    timestep: float = 2.5e-4
    solref: tuple[float, float] = (0.005, 1.0)
    sole_mass: float = 1e-3      # MuJoCo needs a little mass and inertia on the sole
    sole_inertia: float = 1e-5
    clearance: float = 0.002     # m, whole robot to the obstacle, for a hop to count
    contact_gap: float = 0.010   # s of lost contact after touchdown that still counts
    rest_window: float = 0.5     # s at rest before the next push-off
    rest_speed: float = 0.01     # m/s of the COG that counts as at rest


@dataclass(frozen=True)
class HopResult:
    liftoff: float               # s from this hop's push-off start
    touchdown: float
    apex: float                  # highest COG in flight over the COG at rest before it, m
    landing_x: float             # foot x at touchdown from this hop's take-off foot, m
    clearance: float             # least distance of the whole robot to the obstacle box, m
    clearance_time: float        # when it was least, s from this hop's push-off start
    heel_past: float             # m the landing heel is beyond the far edge (< 0: short)
    contact_gap: float           # s: the longest loss of contact after the touchdown
    rest_ok: bool                # at rest before the next push-off (see the module doc)

    def ok(self, options: "ReplayOptions") -> bool:
        return bool(self.clearance >= options.clearance and self.heel_past >= 0
                    and self.contact_gap <= options.contact_gap and self.rest_ok)

    def why(self, options: "ReplayOptions") -> str:
        """What made the hop not count ('' if it counts)."""
        out = []
        if not math.isfinite(self.touchdown):
            return "no touchdown"
        if self.clearance < options.clearance:
            out.append(f"clearance {self.clearance * 1e3:.1f} mm")
        if self.heel_past < 0:
            out.append(f"heel {-self.heel_past * 1e3:.1f} mm short of the far edge")
        if self.contact_gap > options.contact_gap:
            out.append(f"contact lost {self.contact_gap * 1e3:.1f} ms after touchdown")
        if not self.rest_ok:
            out.append("not at rest before the next push-off")
        return ", ".join(out)


@dataclass(frozen=True)
class Replay:
    hops: tuple[HopResult, ...]
    options: ReplayOptions
    t: np.ndarray
    cog: np.ndarray
    foot: np.ndarray

    @property
    def good_hops(self) -> int:
        """Consecutive hops from the first that count (see the module doc)."""
        n = 0
        for h in self.hops:
            if not h.ok(self.options):
                break
            n += 1
        return n


@dataclass(frozen=True)
class Frames:
    """A hop-to-rest plan as the firmware plays it: the target of every frame."""

    launch: np.ndarray           # (frames, 3) servo targets, rad
    flight: np.ndarray
    landing: np.ndarray          # the stance's landing and rest frames
    push: np.ndarray             # the stance's push-off frames
    stand: np.ndarray
    frame: float

    @staticmethod
    def of(plan: PlanFile) -> "Frames":
        section = plan.extra.get("hoprest")
        if plan.method != "hoprest" or section is None:
            raise PlanFileError(f"plan method is {plan.method!r}: the servo replay plays "
                                "hop-to-rest plans (`hopbot hoprest --plan-out`)")
        T = 1.0 / float(section["frame_rate"])

        def frames(name: str) -> np.ndarray:
            ph = plan.phase(name)
            n = round(ph.duration / T)
            return np.array([ph.servo(k * T) for k in range(n)])
        launch, stance = frames("launch"), frames("stance")
        n_push = len(launch)
        return Frames(launch=launch, flight=frames("flight"), landing=stance[:-n_push],
                      push=stance[-n_push:], stand=np.array(plan.stand), frame=T)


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


def replay(plan: PlanFile, options: ReplayOptions = ReplayOptions(),
           servo: Servo | None = None) -> Replay:
    """Play the plan for ``options.hops`` hops (see the module doc); ``servo``
    replaces the robot's (a perturbed or stronger servo)."""
    import mujoco

    robot = plan.robot
    servo = robot.servo if servo is None else servo
    fr = Frames.of(plan)
    T = fr.frame
    if abs(T - servo.frame) > 1e-12:
        raise PlanFileError(f"the plan is for {1 / T:g} Hz frames, the servo runs at "
                            f"{servo.frame_rate:g} Hz")
    model, data, drive = build(robot, servo, options)
    floor = model.geom("floor").id
    heel_id, toe_id = model.geom("heel").id, model.geom("toe").id
    ob = plan.obstacle
    mjmodel.set_state(model, data, np.array(plan.stand_theta), plan.stand_theta[0],
                      np.array([0.0, 0.0]))
    mujoco.mj_forward(model, data)

    def contacts() -> tuple[bool, bool]:
        heel = toe = False
        for i in range(data.ncon):
            g = {data.contact[i].geom1, data.contact[i].geom2}
            if floor in g:
                heel = heel or heel_id in g
                toe = toe or toe_id in g
        return heel, toe

    ts, cogs, feet = [], [], []
    steps = steps_per_frame(servo, options)
    # a pulse every frame: the plan's targets never stop
    servos = drive.bank.start(fr.stand)

    def step(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, bool]:
        """One physics step under targets u, recorded: (theta, foot, ankle, sole down)."""
        nonlocal servos
        servos = drive.bank.command(servos, u)
        drive.apply(data, servos)
        mujoco.mj_step(model, data)
        servos = drive.bank.step(servos, model.opt.timestep)
        theta, foot, ankle = mjmodel.paper_state(data)
        ts.append(data.time)
        cogs.append(foot + kin.cog(robot, theta))
        feet.append(foot.copy())
        return theta, foot, ankle, any(contacts())

    def clearance_of(theta, foot, foot_angle, box) -> float:
        segs = chk.body_segments(robot, theta[None], foot[None], np.array([foot_angle]))
        return min(float(chk.segment_clearance(a, b, box)[0]) for a, b in segs.values())

    for _ in range(round(options.settle_first / T)):
        for _ in range(steps):
            step(fr.stand)
    results = []
    x_start = feet[-1][0]
    cog_rest = cogs[-1][1]
    for hop in range(options.hops):
        t0 = data.time
        lift = None
        for u in (fr.launch if hop == 0 else fr.push):
            for _ in range(steps):
                if not step(u)[3] and lift is None:
                    lift = data.time - t0
        # flight: until the debounced touchdown, then the stance from the next frame
        touch_t = td_x = None
        down_since = None
        clearance, clear_t = math.inf, math.nan
        apex = -math.inf
        box = chk.Obstacle(ob.height, ob.length, x_start + ob.near_edge_x)
        i = 0
        while touch_t is None and i < 3 * len(fr.flight):
            u = fr.flight[min(i, len(fr.flight) - 1)]
            for _ in range(steps):
                theta, foot, ankle, down = step(u)
                if lift is None and not down:
                    lift = data.time - t0
                if lift is None:
                    continue
                apex = max(apex, cogs[-1][1] - cog_rest)
                d = clearance_of(theta, foot, theta[0] - ankle, box)
                if d < clearance:
                    clearance, clear_t = d, data.time - t0
                if down:
                    down_since = data.time if down_since is None else down_since
                    if touch_t is None and data.time - down_since >= options.debounce:
                        touch_t, td_x = down_since, foot[0]
                else:
                    down_since = None
            i += 1
        if touch_t is None or td_x is None:
            results.append(HopResult(lift or math.nan, math.nan, apex, math.nan, clearance,
                                     clear_t, math.nan, math.inf, False))
            break
        # the stance: landing and rest, judged as it goes
        gap, off_since = 0.0, None
        at_rest_since = None
        n_frames = len(fr.landing)
        for k, u in enumerate(fr.landing):
            for _ in range(steps):
                step(u)
            heel, toe = contacts()
            if not (heel or toe):
                off_since = data.time if off_since is None else off_since
                gap = max(gap, data.time - off_since)
            else:
                off_since = None
            v = (cogs[-1] - cogs[-1 - steps]) / T
            still = heel and toe and float(np.hypot(*v)) < options.rest_speed
            at_rest_since = (data.time if at_rest_since is None else at_rest_since) \
                if still else None
            if k == n_frames - 1:
                rest_ok = (at_rest_since is not None
                           and data.time - at_rest_since >= options.rest_window - 1e-9)
        heel_past = td_x - robot.heel - box.far_edge_x
        results.append(HopResult(liftoff=lift if lift is not None else math.nan,
                                 touchdown=touch_t - t0, apex=apex, landing_x=td_x - x_start,
                                 clearance=clearance, clearance_time=clear_t,
                                 heel_past=heel_past, contact_gap=gap, rest_ok=rest_ok))
        x_start = feet[-1][0]
        cog_rest = cogs[-1][1]
    return Replay(hops=tuple(results), options=options, t=np.array(ts), cog=np.array(cogs),
                  foot=np.array(feet))


def planned_figures(plan: PlanFile) -> dict[str, float]:
    """The plan's own lift-off and touchdown (s from the push-off start), apex (the
    predicted flight's highest COG over the stand's, m) and landing x (m), to hold
    the replay against."""
    section = plan.extra["hoprest"]
    T = 1.0 / float(section["frame_rate"])
    frames = section["frames"]
    s = plan.samples
    stand = kin.cog(plan.robot, np.array(plan.stand_theta))[1]
    return {"liftoff": (frames["push"] - 1) * T + float(section["liftoff_in_frame"]),
            "touchdown": ((frames["push"] + frames["flight"] - 1) * T
                          + float(section["touchdown_in_frame"])),
            "apex": float(s.cog[s.flight, 1].max() - stand),
            "landing_x": float(section["hop_length"])}
