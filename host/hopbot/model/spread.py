"""The robot's uncertainties: how far the built robot may be from its description.

One owner for the spread both the Monte Carlo (sim/robustness.py draws
trials in it) and the scenario NLP (planner/hoprest.py plans through a few
of its corners) use, so the plan is made robust against the spread it is
tested in. Ranges are issue 13's: masses and inertias +-10 %, servo gain
+-30 %, speed +-20 %, deadband 2-6 us, reflected rotor inertia 3e-3 to
3e-2 kg m^2 (log-uniform in the Monte Carlo: the estimate spans a decade),
gear friction 0.1-0.4 N m; the foot switch's delay and the floor contact's
time constant belong to the simulated world, not to the robot's model, but
are drawn with it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from hopbot.model.robot import Robot
from hopbot.model.servo import Servo

# The segments' spread parameters by name, masses then inertias (about the
# segment COGs), each of the lower leg, upper leg and body: the touchdown tilt's
# terms (planner/tilt.py) and the Monte Carlo's first drawn parameters.
SEGMENT_PARAMETERS = ("lower leg mass", "upper leg mass", "body mass",
                      "lower leg inertia", "upper leg inertia", "body inertia")


@dataclass(frozen=True)
class Spread:
    mass: float = 0.10
    inertia: float = 0.10
    gain: float = 0.30
    deadband_us: tuple[float, float] = (2.0, 6.0)           # us
    speed: float = 0.20
    rotor_inertia: tuple[float, float] = (3e-3, 3e-2)       # kg m^2
    friction: tuple[float, float] = (0.1, 0.4)              # N m
    max_delay: float = 0.005     # s, foot switch
    contact_time: tuple[float, float] = (0.002, 0.020)      # s, MuJoCo solref[0]

    def narrowed(self, fraction: float, servo: Servo,
                 contact_time: float = 0.002) -> Spread:
        """This spread shrunk to ``fraction`` of its width about the nominal robot:
        ``servo``'s own deadband, rotor inertia and friction, no switch delay, the
        floor's ``contact_time`` (the loop's). What is left of the uncertainty once
        the built robot is measured to that share of it. The rotor inertia and the
        contact time shrink geometrically (their ranges span a decade), the rest
        linearly; 1 is this spread, 0 the nominal robot alone."""
        f = float(fraction)
        if not 0.0 <= f <= 1.0:
            raise ValueError(f"a spread narrows by a fraction in [0, 1], not {fraction:g}")
        if f == 1.0:
            return self     # exactly: the whole spread draws the same trials as before
        lin = lambda r, v: (v + f * (r[0] - v), v + f * (r[1] - v))  # noqa: E731
        geo = lambda r, v: (v * (r[0] / v) ** f, v * (r[1] / v) ** f)  # noqa: E731
        return Spread(mass=f * self.mass, inertia=f * self.inertia, gain=f * self.gain,
                      deadband_us=lin(self.deadband_us, servo.deadband_us),
                      speed=f * self.speed,
                      rotor_inertia=geo(self.rotor_inertia, servo.rotor_inertia),
                      friction=lin(self.friction, servo.friction),
                      max_delay=f * self.max_delay,
                      contact_time=geo(self.contact_time, contact_time))


@dataclass(frozen=True)
class Perturbation:
    """One robot of the spread: factors on the description's values, or the values."""

    mass_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)     # per segment
    inertia_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    servo_gain: float = 1.0          # x the servo's kp
    servo_speed: float = 1.0         # x the servo's no-load speed
    deadband_us: float | None = None      # None: the servo's
    rotor_inertia: float | None = None    # kg m^2; None: the servo's
    friction: float | None = None         # N m; None: the servo's

    def servo(self, servo: Servo) -> Servo:
        """``servo`` perturbed; the back-EMF damping follows the speed (stall / no-load:
        the line's torque at a given speed keeps its shape)."""
        pick = lambda v, d: d if v is None else v  # noqa: E731
        return replace(servo, kp=servo.kp * self.servo_gain,
                       derivative_gain=servo.derivative_gain * self.servo_gain,
                       no_load_speed=servo.no_load_speed * self.servo_speed,
                       damping=servo.damping / self.servo_speed,
                       deadband_us=pick(self.deadband_us, servo.deadband_us),
                       rotor_inertia=pick(self.rotor_inertia, servo.rotor_inertia),
                       friction=pick(self.friction, servo.friction))

    def toward(self, fraction: float, servo: Servo) -> Perturbation:
        """This perturbation ``fraction`` of the way from ``servo``'s nominal robot (0)
        to itself (1): factors and values linearly, the rotor inertia geometrically
        (its spread is a decade)."""
        f = float(fraction)
        lin = lambda a, b: a + f * (b - a)  # noqa: E731
        rotor = (None if self.rotor_inertia is None else
                 servo.rotor_inertia * (self.rotor_inertia / servo.rotor_inertia) ** f)
        return Perturbation(
            mass_scale=tuple(lin(1.0, v) for v in self.mass_scale),  # type: ignore[arg-type]
            inertia_scale=tuple(lin(1.0, v) for v in self.inertia_scale),  # type: ignore[arg-type]
            servo_gain=lin(1.0, self.servo_gain), servo_speed=lin(1.0, self.servo_speed),
            deadband_us=(None if self.deadband_us is None
                         else lin(servo.deadband_us, self.deadband_us)),
            rotor_inertia=rotor,
            friction=None if self.friction is None else lin(servo.friction, self.friction))

    def robot(self, robot: Robot, servo: Servo | None = None) -> Robot:
        """``robot`` with the scaled masses and inertias and the perturbed servo (of
        ``servo``, default the robot's)."""
        base = robot.servo if servo is None else servo
        return replace(robot.scaled(self.mass_scale, self.inertia_scale),
                       servo=self.servo(base))


def corners(spread: Spread = Spread()) -> dict[str, Perturbation]:
    """The two ends of the spread a push-off feels most: "weak" (heavy, a soft and
    slow servo with the heaviest rotor, most friction and the widest deadband)
    and "strong" (light, a stiff and fast servo with the lightest rotor, least
    friction and the narrowest deadband)."""
    lo, hi = 1 - spread.mass, 1 + spread.mass
    jlo, jhi = 1 - spread.inertia, 1 + spread.inertia
    return {
        "weak": Perturbation((hi,) * 3, (jhi,) * 3, 1 - spread.gain, 1 - spread.speed,
                             spread.deadband_us[1], spread.rotor_inertia[1], spread.friction[1]),
        "strong": Perturbation((lo,) * 3, (jlo,) * 3, 1 + spread.gain, 1 + spread.speed,
                               spread.deadband_us[0], spread.rotor_inertia[0],
                               spread.friction[0]),
    }
