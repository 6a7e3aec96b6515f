"""A hobby position servo (GWS S777) as the closed loop sees it.

Per joint: the latest pulse width the servo received (50 Hz frames) is
turned into a target angle by the robot's calibration; the servo slews its
internal setpoint towards the target at no more than ``max_speed`` (this is
what limits the speed) and drives the horn with a saturated PD law,

    tau = clip(kp * e + kd * (setpoint' - omega), -stall, +stall),
    e = setpoint - angle,

with no proportional action inside the deadband (|e| < deadband). A new
pulse only counts once it has ended (the servo measures its width), i.e.
``pulse width`` after the frame start.

``motor_line`` adds the DC motor's torque-speed line: at horn speed omega
the motor reaches at most stall * (1 - omega / max_speed) in the direction
of motion (and stall against it), so it has no torque left at its no-load
speed (docs/closed-loop.md, finding 5). The issue's servo model, and the
default here, is the box above.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from hopbot.model.robot import Robot, ServoCalibration


@dataclass(frozen=True)
class ServoParams:
    """One servo type; SI units."""

    stall_torque: float = 4.12      # N m
    max_speed: float = 8.72         # rad/s, setpoint slew limit
    kp: float = 60.0                # N m/rad: stall torque at ~0.07 rad error
    kd: float = 0.3                 # N m s/rad, on the error rate
    deadband_us: float = 4.0        # pulse width the servo ignores (S777: a few us)
    motor_line: bool = False        # limit the torque by the DC motor's torque-speed line

    @staticmethod
    def of(robot: Robot) -> "ServoParams":
        return ServoParams(stall_torque=robot.stall_torque, max_speed=robot.max_speed)

    def scaled_speed(self, factor: float) -> "ServoParams":
        return replace(self, max_speed=self.max_speed * factor)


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


@dataclass(frozen=True)
class ServoBank:
    """The three joint servos (ankle, knee, hip) of one robot."""

    params: ServoParams
    calibration: tuple[ServoCalibration, ...]

    @property
    def deadband(self) -> np.ndarray:
        return np.array([self.params.deadband_us / c.us_per_rad for c in self.calibration])

    def start(self, angles: np.ndarray) -> ServoState:
        a = np.asarray(angles, float).copy()
        return ServoState(target=a, setpoint=a.copy(), rate=np.zeros_like(a))

    def receive(self, state: ServoState, pulse_us: np.ndarray) -> ServoState:
        """A complete pulse per joint arrived: new targets."""
        target = np.array([float(pulse_to_angle(c, p))
                           for c, p in zip(self.calibration, pulse_us)])
        return ServoState(target=target, setpoint=state.setpoint, rate=state.rate)

    def step(self, state: ServoState, dt: float) -> ServoState:
        """Slew the setpoints towards the targets for dt."""
        limit = self.params.max_speed * dt
        step = np.clip(state.target - state.setpoint, -limit, limit)
        return ServoState(target=state.target, setpoint=state.setpoint + step, rate=step / dt)

    def torque(self, state: ServoState, angle: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """Horn torques (N m) at the joint angles and rates."""
        p = self.params
        e = state.setpoint - np.asarray(angle, float)
        db = self.deadband
        e = np.where(np.abs(e) < db, 0.0, e - np.sign(e) * db)
        omega = np.asarray(omega, float)
        tau = p.kp * e + p.kd * (state.rate - omega)
        if not p.motor_line:
            return np.clip(tau, -p.stall_torque, p.stall_torque)
        w = omega / p.max_speed
        return np.clip(tau, -p.stall_torque * np.minimum(1.0, 1.0 + w),
                       p.stall_torque * np.minimum(1.0, 1.0 - w))
