"""The servo: one concept and one law for every planner check and every simulator.

:class:`Servo` is the robot's servo type (every joint the same), read from
the robot TOML's ``[servo]`` table and the per-joint ``[calibration]``
(docs/design.md, "Servo"; docs/hardware.md). Its defaults are the GWS S777
at 6 V; the rating (stall torque, no-load speed) and the calibration have
none, a robot description must give them.

- :meth:`Servo.use` is the one measure of how much of its rating a servo
  uses (the planner's checks and the paper method's stance time).
- The law, the drive train of an analog servo, is the one every simulator
  runs and the hop-to-rest optimizer (``planner/hoprest.py``) plans
  through (in its smooth symbolic form). Per joint, with e = target - angle
  (the target is the last pulse's angle, so it changes once per frame):

      drive = clip(kp (e - clip(e, -db, db)) - kd w, -stall, stall)   drive_torque
      motor = drive - b w                                      motor_torque
      hinge = motor - F sign(w) - J w'  (on the joint)

  The amplifier's output is proportional to the error outside the deadband
  db and saturates at the supply (drive = +-stall); the motor's back-EMF
  b = stall / no-load makes full drive exactly the DC motor's line
  stall (1 - w / no-load), so the no-load speed limits the speed through
  the physics, not through a slew of the setpoint. kd is a digital servo's
  derivative gain on the horn's speed w (0 for an analog servo such as the
  S777, whose only damping is the back-EMF): inside the clip, so it damps
  the position loop without lowering the line. F is the gear's Coulomb
  friction and J the rotor's inertia reflected to the horn. A simulator
  applies the drive as a hinge torque and gives b, F and J to its physics
  (``sim/mjmodel.py``: ``put_drive_train``, ``actuate``).
- :func:`target_for` inverts the law: the target that makes a wanted hinge
  torque at a joint's speed and acceleration (``sim/servocomp.py``).
- :class:`ServoBank` holds the three servos' targets as the closed loop
  (``sim/sil.py``) and the optimizer's replay (``sim/servo_replay.py``)
  feed them: a pulse width becomes a target angle by the calibration once
  the pulse has ended (the servo measures its width), i.e. ``pulse width``
  after the frame start.

Analog or digital: an analog servo drives its motor only in a short window
after each pulse, so when the pulses stop it goes limp: its H-bridge is off,
the motor's terminals float, and neither drive nor back-EMF braking is left
(the gears' friction and the rotor's inertia stay); a digital one holds its
last target. :meth:`ServoBank.driven` says which servos drive: an analog one
stops once no pulse has ended for more than :data:`ANALOG_LIMP_FRAMES`
frame periods (1 / ``frame_rate``). The clock starts with the first pulse:
before it the robot is held on the bench (``sim/sil.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from hopbot.model.robot import Robot

LIMIT_FORMS = ("box", "line")
KINDS = ("analog", "digital")
# Frame periods without a pulse after which an analog servo is limp: one
# period is the normal gap, the half period more tolerates a late frame.
ANALOG_LIMP_FRAMES = 1.5


@dataclass(frozen=True)
class ServoCalibration:
    """Servo angle -> pulse width: pulse = neutral + direction*us_per_rad*(angle - zero),
    clamped to min_us..max_us (the firmware's clamp)."""

    neutral_us: float
    us_per_rad: float
    direction: int
    zero_angle: float
    min_us: float
    max_us: float


@dataclass(frozen=True)
class Servo:
    """One servo type; SI units. Defaults: GWS S777 at 6 V (docs/design.md, "Servo").

    ``damping`` given as None becomes stall / no-load: the back-EMF makes
    full drive the DC motor's torque-speed line. ``dataclasses.replace``
    keeps the resolved value (it is a field like the others).
    """

    stall_torque: float                 # N m
    no_load_speed: float                # rad/s, at full drive and no load
    calibration: tuple[ServoCalibration, ...]   # per joint: ankle, knee, hip
    limit: str = "box"                  # "box" | "line": the planner's limit form
    damping: float | None = None        # back-EMF, N m s/rad; None: stall / no-load
    rotor_inertia: float = 1e-2         # reflected to the horn, kg m^2
    friction: float = 0.2               # gear Coulomb friction, N m
    kp: float = 60.0                    # N m/rad: stall torque at ~0.07 rad (4 deg) error
    # N m s/rad: a digital servo's derivative gain (inside the drive's clip); 0: none
    derivative_gain: float = 0.0
    deadband_us: float = 4.0            # pulse-width change the servo ignores, us
    frame_rate: float = 50.0            # Hz, pulses per second
    kind: str = "analog"                # "analog" (limp without pulses) | "digital"

    def __post_init__(self) -> None:
        if self.damping is None:
            object.__setattr__(self, "damping", self.stall_torque / self.no_load_speed)

    @staticmethod
    def of(robot: Robot) -> Servo:
        """The robot's servo."""
        return robot.servo

    @property
    def frame(self) -> float:
        """Frame period, s."""
        return 1.0 / self.frame_rate

    @cached_property
    def deadbands(self) -> np.ndarray:
        """The deadband per joint in rad (through each joint's us_per_rad); read-only."""
        db = np.array([self.deadband_us / c.us_per_rad for c in self.calibration])
        db.flags.writeable = False
        return db

    @property
    def deadband(self) -> float:
        """The widest joint's deadband, rad: the one value of the optimizer's smooth law
        (planner/hoprest.py); the simulators take each joint's (:attr:`deadbands`)."""
        return float(self.deadbands.max())

    def damping_ratio(self, load_inertia: float = 0.0) -> float:
        """The position loop's damping ratio below saturation and outside the deadband,
        (b + kd) / (2 sqrt(kp (J + load))): the horn with its reflected rotor inertia J
        and ``load_inertia`` (kg m^2) on the hinge, a mass on a spring kp damped by the
        back-EMF b and the derivative gain kd."""
        return (self.damping + self.derivative_gain) / (
            2.0 * math.sqrt(self.kp * (self.rotor_inertia + load_inertia)))

    def use(self, speed: np.ndarray, torque: np.ndarray, form: str | None = None) -> np.ndarray:
        """Share of the rating used, elementwise: ``torque`` (N m) is the servo's on its
        joint (-Gamma_s of the planner), ``speed`` (rad/s) the joint's; ``form`` defaults
        to the servo's ``limit``.

        box: max(|tau| / stall, |w| / no-load), torque and speed limited apart.
        line: while the motor delivers power (tau w > 0) the DC motor's line,
        |tau| / stall + |w| / no-load; braking (tau w <= 0) the box.
        The line's use <= 1 is where the law's full drive (:func:`motor_torque` at
        +-stall) still makes tau at w.
        """
        tau, w = np.asarray(torque, float), np.asarray(speed, float)
        t, s = np.abs(tau) / self.stall_torque, np.abs(w) / self.no_load_speed
        box = np.maximum(t, s)
        if (form or self.limit) == "box":
            return box
        return np.where(tau * w > 0, t + s, box)


def pulse_to_angle(cal: ServoCalibration, pulse_us: np.ndarray | float) -> np.ndarray:
    """Servo angle (rad) commanded by a pulse width (us): the calibration inverted."""
    return cal.zero_angle + (np.asarray(pulse_us, float) - cal.neutral_us) / (
        cal.direction * cal.us_per_rad)


def drive_torque(servo: Servo, target: np.ndarray, angle: np.ndarray,
                 speed: np.ndarray | float) -> np.ndarray:
    """The amplifier's drive per joint (N m): kp (e - clip(e, -db, db)) - kd w with e =
    target - angle, each joint's deadband db and the horn's ``speed`` w (rad/s),
    clipped at +-stall (the supply saturates).

    This is the torque the motor makes at rest; the back-EMF (:func:`motor_torque`),
    the gear friction and the rotor's inertia act on top of it.
    """
    e = np.asarray(target, float) - np.asarray(angle, float)
    db = servo.deadbands
    # e - clip(e, -db, db), and the clip at stall, in the cheaper form (every physics step)
    drive = (servo.kp * (np.maximum(e - db, 0.0) + np.minimum(e + db, 0.0))
             - servo.derivative_gain * np.asarray(speed, float))
    return np.minimum(np.maximum(drive, -servo.stall_torque), servo.stall_torque)


def motor_torque(servo: Servo, drive: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """The motor's torque on the horn (N m) at horn speed ``speed`` (rad/s): the drive less
    the back-EMF damping, drive - b w. At full drive (+-stall) and the default b this is
    the DC motor's line, stall (1 - w / no-load)."""
    return np.asarray(drive, float) - servo.damping * np.asarray(speed, float)


def target_for(servo: Servo, angle: np.ndarray, torque: np.ndarray, speed: np.ndarray,
               accel: np.ndarray) -> np.ndarray:
    """The target that makes the servo put ``torque`` (N m) on its joint at ``angle``,
    ``speed`` and ``accel`` (rad, rad/s, rad/s^2): the law inverted below saturation.

    The drive must carry the load, accelerate the rotor and overcome the back-EMF and
    the gear friction, y = tau + J w' + b w + F sign(w); the error then carries the
    derivative term too, kp (e - db sign(e)) = y + kd w.
    A torque beyond the line asks a target the drive clips: the servo gives what it has.
    """
    w = np.asarray(speed, float)
    y = (np.asarray(torque, float) + servo.rotor_inertia * np.asarray(accel, float)
         + (servo.damping + servo.derivative_gain) * w + servo.friction * np.sign(w))
    return np.asarray(angle, float) + y / servo.kp + np.sign(y) * servo.deadbands


@dataclass(frozen=True)
class ServoState:
    """Three servos: the target of the last pulse (rad) and the time since it ended."""

    target: np.ndarray
    idle: np.ndarray          # s since the last pulse ended; -inf before the first


@dataclass(frozen=True)
class ServoBank:
    """The three joint servos (ankle, knee, hip) of one robot, as the simulators feed them."""

    servo: Servo

    def start(self, angles: np.ndarray) -> ServoState:
        """Holding ``angles``, no pulse seen yet (held on the bench)."""
        a = np.asarray(angles, float).copy()
        return ServoState(target=a, idle=np.full_like(a, -np.inf))

    def receive(self, state: ServoState, pulse_us: np.ndarray) -> ServoState:
        """Pulses (us) that ended now, per joint; NaN: none for that joint."""
        p = np.asarray(pulse_us, float)
        got = ~np.isnan(p)
        angles = np.array([float(pulse_to_angle(c, u)) if g else np.nan
                           for c, u, g in zip(self.servo.calibration, p, got)])
        return self.command(state, angles)

    def command(self, state: ServoState, angles: np.ndarray) -> ServoState:
        """Target angles (rad) that arrived now, per joint; NaN: none for that joint."""
        a = np.asarray(angles, float)
        got = ~np.isnan(a)
        return ServoState(target=np.where(got, a, state.target),
                          idle=np.where(got, 0.0, state.idle))

    def step(self, state: ServoState, dt: float) -> ServoState:
        """dt (s) later: the pulses age."""
        return ServoState(target=state.target, idle=state.idle + dt)

    def driven(self, state: ServoState) -> np.ndarray:
        """Which servos drive their motor: all but an analog one without a pulse for
        more than ANALOG_LIMP_FRAMES frames (limp: no drive and no back-EMF)."""
        if self.servo.kind == "analog":
            return ~(state.idle > ANALOG_LIMP_FRAMES * self.servo.frame)
        return np.ones(state.idle.shape, bool)

    def drive(self, state: ServoState, angle: np.ndarray, speed: np.ndarray | float
              ) -> tuple[np.ndarray, np.ndarray]:
        """(drive (N m), driven) of each servo at the joint angles and speeds:
        :func:`drive_torque` where the servo drives, 0 where it is limp (:meth:`driven`)."""
        on = self.driven(state)
        return np.where(on, drive_torque(self.servo, state.target, angle, speed), 0.0), on
