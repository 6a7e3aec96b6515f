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

Each hop is judged by the one hop-to-rest judgement (judge.py: whole-robot
clearance, heel past the far edge, contact kept, at rest before the next
push-off), from the push-off start to the next one.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from hopbot.model.robot import Robot
from hopbot.model.servo import Servo
from hopbot.planfile import PlanFile, PlanFileError
from hopbot.sim import mjmodel
from hopbot.sim.judge import HopResult, JudgeOptions, Track, consecutive, judge


@dataclass(frozen=True)
class ReplayOptions:
    hops: int = 5
    settle_first: float = 0.5    # s standing before the first push-off
    debounce: float = 0.002      # s the sole must touch before the switch counts
    timestep: float = 2.5e-4
    solref: tuple[float, float] = (0.005, 1.0)
    sole_mass: float = 1e-3      # MuJoCo needs a little mass and inertia on the sole
    sole_inertia: float = 1e-5
    judge: JudgeOptions = field(default_factory=JudgeOptions)


@dataclass(frozen=True)
class Replay:
    hops: tuple[HopResult, ...]
    options: ReplayOptions
    track: Track

    @property
    def good_hops(self) -> int:
        """Consecutive hops from the first that count (judge.py)."""
        return consecutive(self.hops)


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
                                "hop-to-rest plans (`hopbot plan -o`)")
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
    mjmodel.set_state(model, data, np.array(plan.stand_theta), plan.stand_theta[0],
                      np.array([0.0, 0.0]))
    mujoco.mj_forward(model, data)
    rec: dict[str, list] = {k: [] for k in ("t", "theta", "theta_dot", "foot", "foot_v",
                                            "foot_angle", "heel", "toe")}
    steps = steps_per_frame(servo, options)
    # a pulse every frame: the plan's targets never stop
    servos = drive.bank.start(fr.stand)

    def frame(u: np.ndarray) -> list[bool]:
        """One frame of physics steps under targets u, recorded: sole down after each."""
        nonlocal servos
        down = []
        for _ in range(steps):
            servos = drive.bank.command(servos, u)
            drive.apply(data, servos)
            mujoco.mj_step(model, data)
            servos = drive.bank.step(servos, model.opt.timestep)
            theta, foot, ankle = mjmodel.paper_state(data)
            theta_dot, foot_v = mjmodel.paper_rates(data)
            heel, toe = mjmodel.floor_contacts(model, data)
            for key, value in (("t", data.time), ("theta", theta), ("theta_dot", theta_dot),
                               ("foot", foot), ("foot_v", foot_v),
                               ("foot_angle", theta[0] - ankle), ("heel", heel),
                               ("toe", toe)):
                rec[key].append(value)
            down.append(heel or toe)
        return down

    for _ in range(round(options.settle_first / T)):
        frame(fr.stand)
    starts: list[float] = []
    ends: list[float] = []
    for hop in range(options.hops):
        starts.append(data.time)
        airborne = False
        for u in fr.launch if hop == 0 else fr.push:
            airborne = not all(frame(u)) or airborne
        # flight: until the debounced touchdown, then the stance from the next frame
        touched, down_since, i = False, None, 0
        while not touched and i < 3 * len(fr.flight):
            for k, down in enumerate(frame(fr.flight[min(i, len(fr.flight) - 1)])):
                airborne = airborne or not down
                if down and airborne:
                    t_k = rec["t"][k - steps]
                    down_since = t_k if down_since is None else down_since
                    touched = touched or t_k - down_since >= options.debounce
                else:
                    down_since = None
            i += 1
        if not touched:
            ends.append(data.time)
            break
        for u in fr.landing:
            frame(u)
        ends.append(data.time)
    arr = {k: np.asarray(v) for k, v in rec.items()}
    track = Track.of(robot, arr["t"], arr["theta"], arr["theta_dot"], arr["foot"],
                     arr["foot_v"], arr["foot_angle"], arr["heel"], arr["toe"])
    return Replay(hops=judge(track, starts, ends, plan.obstacle.box, options.judge),
                  options=options, track=track)
