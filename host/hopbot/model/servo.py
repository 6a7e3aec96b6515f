"""The servo: one concept for every planner check and every simulator.

:class:`Servo` is the robot's servo type (every joint the same), read from
the robot TOML's ``[servo]`` table and the per-joint ``[calibration]``
(docs/design.md, "Servo"; docs/hardware.md). Its defaults are the GWS S777
at 6 V; the rating (stall torque, no-load speed) and the calibration have
none, a robot description must give them.

- :meth:`Servo.use` is the one measure of how much of its rating a servo
  uses (the planner's checks and the paper method's stance time).
- :class:`ServoBank` is the closed loop's servo (``sim/sil.py``): per joint
  the latest pulse width the servo received is turned into a target angle
  by the calibration; the servo slews its internal setpoint towards the
  target at no more than the no-load speed and drives the horn with a
  saturated PD law,

      tau = clip(kp * e + kd * (setpoint' - omega), lo(omega), hi(omega)),
      e = setpoint - angle,

  with no proportional action inside the deadband (|e| < deadband) and the
  bounds of :meth:`Servo.torque_bounds` (the box, or the DC motor's line).
  A new pulse only counts once it has ended (the servo measures its width),
  i.e. ``pulse width`` after the frame start.
- The hop-to-rest optimizer (``planner/hoprest.py``) and its MuJoCo replay
  (``sim/servo_replay.py``) take the drive train from the same object: the
  back-EMF damping, reflected rotor inertia and gear friction, the gain,
  the deadband (:attr:`Servo.deadband`) and the frame (:attr:`Servo.frame`).

Analog or digital: an analog servo drives its motor only in a short window
after each pulse, so when the pulses stop it goes limp; a digital one holds
its last target. :class:`ServoBank` models the analog servo as limp (no
torque) once no pulse has ended for more than :data:`ANALOG_LIMP_FRAMES`
frame periods (1 / ``frame_rate``). The clock starts with the first pulse:
before it the robot is held on the bench (``sim/sil.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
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
    no_load_speed: float                # rad/s, the setpoint slew limit of the closed loop
    calibration: tuple[ServoCalibration, ...]   # per joint: ankle, knee, hip
    limit: str = "box"                  # "box" | "line": the planner's limit form
    damping: float | None = None        # back-EMF, N m s/rad; None: stall / no-load
    rotor_inertia: float = 1e-2         # reflected to the horn, kg m^2
    friction: float = 0.2               # gear Coulomb friction, N m
    kp: float = 60.0                    # N m/rad: stall torque at ~0.07 rad (4 deg) error
    kd: float = 0.3                     # N m s/rad, on the error rate (closed loop)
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

    @property
    def deadbands(self) -> np.ndarray:
        """The deadband per joint in rad (through each joint's us_per_rad)."""
        return np.array([self.deadband_us / c.us_per_rad for c in self.calibration])

    @property
    def deadband(self) -> float:
        """The widest joint's deadband, rad: one value for a model of one servo per joint."""
        return float(self.deadbands.max())

    def use(self, speed: np.ndarray, torque: np.ndarray, form: str | None = None) -> np.ndarray:
        """Share of the rating used, elementwise: ``torque`` (N m) is the servo's on its
        joint (-Gamma_s of the planner), ``speed`` (rad/s) the joint's; ``form`` defaults
        to the servo's ``limit``.

        box: max(|tau| / stall, |w| / no-load), torque and speed limited apart.
        line: while the motor delivers power (tau w > 0) the DC motor's line,
        |tau| / stall + |w| / no-load; braking (tau w <= 0) the box.
        Use <= 1 exactly where ``torque_bounds`` hold and |w| <= no-load.
        """
        tau, w = np.asarray(torque, float), np.asarray(speed, float)
        t, s = np.abs(tau) / self.stall_torque, np.abs(w) / self.no_load_speed
        box = np.maximum(t, s)
        if (form or self.limit) == "box":
            return box
        return np.where(tau * w > 0, t + s, box)

    def torque_bounds(self, speed: np.ndarray,
                      form: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Least and largest torque (N m) the servo can put on its joint at ``speed``.

        box: +-stall. line: stall * min(1, 1 -+ w / no-load), so no torque is
        left in the direction of motion at the no-load speed (and full stall
        against it).
        """
        w = np.asarray(speed, float) / self.no_load_speed
        ones = np.ones_like(w)
        if (form or self.limit) == "box":
            return -self.stall_torque * ones, self.stall_torque * ones
        return (-self.stall_torque * np.minimum(1.0, 1.0 + w),
                self.stall_torque * np.minimum(1.0, 1.0 - w))


def pulse_to_angle(cal: ServoCalibration, pulse_us: np.ndarray | float) -> np.ndarray:
    """Servo angle (rad) commanded by a pulse width (us): the calibration inverted."""
    return cal.zero_angle + (np.asarray(pulse_us, float) - cal.neutral_us) / (
        cal.direction * cal.us_per_rad)


@dataclass(frozen=True)
class ServoState:
    """Three servos: the target of the last pulse and the slewed setpoint (rad)."""

    target: np.ndarray
    setpoint: np.ndarray
    rate: np.ndarray          # setpoint rate of the last step, rad/s
    idle: np.ndarray          # s since the last pulse ended; -inf before the first


@dataclass(frozen=True)
class ServoBank:
    """The three joint servos (ankle, knee, hip) of one robot, as the closed loop runs them."""

    servo: Servo

    def start(self, angles: np.ndarray) -> ServoState:
        """Holding ``angles``, no pulse seen yet (held on the bench)."""
        a = np.asarray(angles, float).copy()
        return ServoState(target=a, setpoint=a.copy(), rate=np.zeros_like(a),
                          idle=np.full_like(a, -np.inf))

    def receive(self, state: ServoState, pulse_us: np.ndarray) -> ServoState:
        """Pulses (us) that ended now, per joint; NaN: none for that joint."""
        p = np.asarray(pulse_us, float)
        got = ~np.isnan(p)
        target = np.array([float(pulse_to_angle(c, u)) if g else t for c, u, g, t
                           in zip(self.servo.calibration, p, got, state.target)])
        return ServoState(target=target, setpoint=state.setpoint, rate=state.rate,
                          idle=np.where(got, 0.0, state.idle))

    def step(self, state: ServoState, dt: float) -> ServoState:
        """Slew the setpoints towards the targets for dt."""
        limit = self.servo.no_load_speed * dt
        step = np.clip(state.target - state.setpoint, -limit, limit)
        return ServoState(target=state.target, setpoint=state.setpoint + step,
                          rate=step / dt, idle=state.idle + dt)

    def torque(self, state: ServoState, angle: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """Horn torques (N m) at the joint angles and rates."""
        s = self.servo
        e = state.setpoint - np.asarray(angle, float)
        db = s.deadbands
        e = np.where(np.abs(e) < db, 0.0, e - np.sign(e) * db)
        omega = np.asarray(omega, float)
        lo, hi = s.torque_bounds(omega)
        tau = np.clip(s.kp * e + s.kd * (state.rate - omega), lo, hi)
        if s.kind == "analog":
            tau = np.where(state.idle > ANALOG_LIMP_FRAMES * s.frame, 0.0, tau)
        return tau
