"""A MuJoCo model (MJCF) of the robot, generated from its description.

Planar in MuJoCo's x-z plane (x forward, z up; the paper's y is MuJoCo's z):

    world -- lower leg body: slide x, slide z (the ankle F), hinge theta1
             (its absolute angle; MuJoCo composes a body's joints in order)
             -- hinge q1 at K (upper leg, knee) -- hinge q2 at H (body, hip)
             -- hinge at F: the sole (ankle servo; sole angle = theta1 - ankle)

The hinges turn about -y so that a positive angle is anticlockwise seen
with x right and z up, as the paper's theta. The ankle hinge turns about +y,
so its joint value is the ankle servo angle itself. Each segment i has its
mass at alpha_i l_i along it and the inertia I_i about the y axis.

The sole is a light rigid bar from heel to toe with a small sphere under
each end: those two spheres are the only geoms that touch the ground. The
paper's foot is a massless point; MuJoCo needs a little mass on a body that
has its own joint, so the sole gets ``sole_mass`` at the ankle point, where
it adds only to the translational mass (docs/closed-loop.md).

The servos: ``ServoDrive.on(model, servo)`` puts the servo's drive train on
the three servo hinges and applies the one servo law (model/servo.py) each
step; every simulator with servos goes through it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hopbot.model import joints
from hopbot.model.robot import Robot
from hopbot.model.servo import Servo, ServoBank, ServoState

# q_mujoco = (x, z, theta1, q1, q2[, ankle]) ; q_hopbot = (theta1..3, X_F, Y_F): theta from
# (theta1, q1, q2) is the joint map with the foot flat (joints.THETA_FROM_SERVO).
HOPBOT_FROM_MUJOCO = np.block([[np.zeros((3, 2)), joints.THETA_FROM_SERVO],
                               [np.eye(2), np.zeros((2, 3))]])

JOINT_NAMES = ("x", "z", "theta1", "knee", "hip", "ankle")
SERVO_JOINTS = ("ankle", "knee", "hip")     # the servos' hinges, in servo order


def servo_qpos(model) -> np.ndarray:
    """qpos indices of the ankle, knee and hip hinges, looked up by joint name."""
    return np.array([model.joint(name).qposadr[0] for name in SERVO_JOINTS])


def servo_dofs(model) -> np.ndarray:
    """qvel (and qfrc) indices of the ankle, knee and hip hinges, by joint name."""
    return np.array([model.joint(name).dofadr[0] for name in SERVO_JOINTS])


def servo_actuators(model) -> np.ndarray:
    """ctrl indices of the ankle, knee and hip motors, by actuator name."""
    return np.array([model.actuator(name).id for name in SERVO_JOINTS])


def put_drive_train(model, servo: Servo) -> None:
    """The servo's drive train on the three servo hinges (model/servo.py, the law):
    the reflected rotor inertia as armature, the back-EMF as joint damping (MuJoCo
    integrates it implicitly) and the gear friction as friction loss."""
    for d in servo_dofs(model):
        model.dof_armature[d] = servo.rotor_inertia
        model.dof_damping[d] = servo.damping
        model.dof_frictionloss[d] = servo.friction


@dataclass(frozen=True, eq=False)
class ServoDrive:
    """The three servos on one MuJoCo model: the law (model/servo.py) applied each step.

    ``ServoDrive.on(model, servo)`` puts the drive train on the hinges; ``apply``
    sets each motor's drive at the hinge angles as its control and the back-EMF
    damping on the servos that drive (a limp analog servo's motor floats: none).
    Every simulator with servos (sim/sil.py, sim/servo_replay.py) steps through it.
    """

    model: Any
    bank: ServoBank
    qpos: np.ndarray
    dofs: np.ndarray
    ctrl: np.ndarray

    @classmethod
    def on(cls, model, servo: Servo) -> ServoDrive:
        """The servos of ``servo``'s type on ``model``'s hinges, drive train included."""
        put_drive_train(model, servo)
        return cls(model, ServoBank(servo), servo_qpos(model), servo_dofs(model),
                   servo_actuators(model))

    def apply(self, data, state: ServoState) -> np.ndarray:
        """The controls of the next step; returns the drive (N m) per servo."""
        drive, on = self.bank.drive(state, data.qpos[self.qpos], data.qvel[self.dofs])
        data.ctrl[self.ctrl] = drive
        self.model.dof_damping[self.dofs] = np.where(on, self.bank.servo.damping, 0.0)
        return drive


@dataclass(frozen=True)
class ModelOptions:
    """Choices of the MuJoCo model that the robot TOML does not hold."""

    timestep: float = 2.5e-4        # s
    sole: bool = True               # False: no sole, no ankle joint (mass matrix tests)
    sole_mass: float = 1e-3         # kg, at the ankle point
    sole_inertia: float = 1e-7      # kg m^2 about the ankle
    contact_radius: float = 0.002   # m, the spheres under heel and toe
    solref: tuple[float, float] = (0.002, 1.0)   # contact time constant, damping ratio
    solimp: tuple[float, float, float] = (0.95, 0.99, 0.001)
    link_radius: float = 0.01       # m, visual capsules (no collision)
    # N m s/rad, passive, on the servo hinges; a model with servos has their
    # back-EMF there instead (ServoDrive)
    joint_damping: float = 0.0
    # kg m^2 on the ankle hinge: keeps the ideal replay's stiff explicit PD
    # (sim/replay.py) stable on the nearly massless sole. A model with servos
    # gets the servo's rotor inertia on every servo hinge instead (put_drive_train).
    ankle_armature: float = 1e-4


def _f(x: float) -> str:
    return f"{float(x):.17g}"


def _inertial(mass: float, com_x: float, inertia: float) -> str:
    # Only I_yy matters in the plane; I_xx = I_zz = I_yy keeps the triangle inequality.
    return (f'<inertial pos="{_f(com_x)} 0 0" mass="{_f(mass)}" '
            f'diaginertia="{_f(inertia)} {_f(inertia)} {_f(inertia)}"/>')


def mjcf(robot: Robot, options: ModelOptions = ModelOptions()) -> str:
    """The MJCF text of the robot (standing start: all joint values zero is the origin)."""
    (l1, l2, l3) = robot.lengths
    seg = robot.segments
    r, lr = options.contact_radius, options.link_radius
    damp = options.joint_damping
    sole = ""
    actuators = ""
    if options.sole:
        sole = f"""
        <body name="sole" pos="0 0 0">
          <joint name="ankle" type="hinge" axis="0 1 0" damping="{_f(damp)}"
                 armature="{_f(options.ankle_armature)}"/>
          {_inertial(options.sole_mass, 0.0, options.sole_inertia)}
          <geom name="sole_bar" type="capsule"
                fromto="{_f(-robot.heel)} 0 {_f(r)} {_f(robot.toe)} 0 {_f(r)}"
                size="{_f(r * 0.5)}" contype="0" conaffinity="0" rgba="0.2 0.2 0.2 1"/>
          <geom name="heel" type="sphere" pos="{_f(-robot.heel)} 0 {_f(r)}" size="{_f(r)}"
                contype="1" conaffinity="1" condim="3" friction="{_f(robot.friction)} 0 0"
                mass="0"/>
          <geom name="toe" type="sphere" pos="{_f(robot.toe)} 0 {_f(r)}" size="{_f(r)}"
                contype="1" conaffinity="1" condim="3" friction="{_f(robot.friction)} 0 0"
                mass="0"/>
        </body>"""
        actuators += '<motor name="ankle" joint="ankle" gear="1"/>'
    actuators += ('<motor name="knee" joint="knee" gear="1"/>'
                  '<motor name="hip" joint="hip" gear="1"/>')
    sr, si = options.solref, options.solimp
    return f"""<mujoco model="{robot.name}">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="{_f(options.timestep)}" gravity="0 0 {_f(-robot.gravity)}"
          integrator="implicitfast">
    <flag energy="enable"/>
  </option>
  <default>
    <geom solref="{_f(sr[0])} {_f(sr[1])}" solimp="{_f(si[0])} {_f(si[1])} {_f(si[2])}"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="5 1 0.1" contype="1" conaffinity="1"
          friction="{_f(robot.friction)} 0 0" rgba="0.8 0.8 0.8 1"/>
      <body name="lower_leg">
        <joint name="x" type="slide" axis="1 0 0"/>
        <joint name="z" type="slide" axis="0 0 1"/>
        <joint name="theta1" type="hinge" axis="0 -1 0"/>
        {_inertial(seg[0].mass, seg[0].com_ratio * l1, seg[0].inertia)}
        <geom type="capsule" fromto="0 0 0 {_f(l1)} 0 0" size="{_f(lr)}" contype="0" conaffinity="0"
              mass="0"/>
        <body name="upper_leg" pos="{_f(l1)} 0 0">
          <joint name="knee" type="hinge" axis="0 -1 0" damping="{_f(damp)}"/>
          {_inertial(seg[1].mass, seg[1].com_ratio * l2, seg[1].inertia)}
          <geom type="capsule" fromto="0 0 0 {_f(l2)} 0 0" size="{_f(lr)}" contype="0"
                conaffinity="0" mass="0"/>
          <body name="body" pos="{_f(l2)} 0 0">
            <joint name="hip" type="hinge" axis="0 -1 0" damping="{_f(damp)}"/>
            {_inertial(seg[2].mass, seg[2].com_ratio * l3, seg[2].inertia)}
            <geom type="capsule" fromto="0 0 0 {_f(l3)} 0 0" size="{_f(lr)}" contype="0"
                  conaffinity="0" mass="0"/>
          </body>
        </body>{sole}
      </body>
  </worldbody>
  <actuator>{actuators}</actuator>
</mujoco>
"""


def build(robot: Robot, options: ModelOptions = ModelOptions()):
    """(mujoco.MjModel, mujoco.MjData) of the robot."""
    import mujoco

    model = mujoco.MjModel.from_xml_string(mjcf(robot, options))
    return model, mujoco.MjData(model)


def set_state(model, data, theta: np.ndarray, ankle: float, foot: np.ndarray,
              theta_dot: np.ndarray | None = None, foot_vel: np.ndarray | None = None) -> None:
    """Put the paper's state (absolute theta, ankle servo angle, foot F) into MjData."""
    theta = np.asarray(theta, float)
    q = np.concatenate([foot[:2], joints.servo_angles(theta)])
    data.qpos[:5] = q
    if model.nq > 5:
        data.qpos[5] = ankle
    v = np.zeros(model.nv)
    if theta_dot is not None:
        v[2:5] = joints.servo_angles(theta_dot)
    if foot_vel is not None:
        v[:2] = foot_vel
    data.qvel[:] = v


def paper_state(data) -> tuple[np.ndarray, np.ndarray, float]:
    """(theta, foot F, ankle servo angle) from MjData."""
    q = np.asarray(data.qpos)
    theta = joints.theta_from_servo(q[2:5])
    ankle = float(q[5]) if len(q) > 5 else 0.0
    return theta, np.array([q[0], q[1]]), ankle


def paper_rates(data) -> tuple[np.ndarray, np.ndarray]:
    """(theta_dot, foot velocity) from MjData: the rates of :func:`paper_state`'s
    theta and F (the joint map is linear)."""
    v = np.asarray(data.qvel)
    return joints.theta_from_servo(v[2:5]), np.array([v[0], v[1]])


def floor_contacts(model, data) -> tuple[bool, bool]:
    """(heel, toe): which sole sphere touches the floor (the only geoms that collide)."""
    if not data.ncon:
        return False, False
    geoms = set(data.contact.geom.ravel()[:2 * data.ncon].tolist())
    return model.geom("heel").id in geoms, model.geom("toe").id in geoms


def mass_matrix(model, data) -> np.ndarray:
    """The full joint-space mass matrix at the state in ``data``."""
    import mujoco

    mujoco.mj_forward(model, data)
    out = np.zeros((model.nv, model.nv))
    try:
        mujoco.mj_fullM(model, data, out)           # mujoco 4: (m, d, dst)
    except TypeError:
        mujoco.mj_fullM(model, out, data.qM)        # mujoco 3: (m, dst, M)
    return out
