"""The robot: its description (robot.py), kinematics, dynamics and servos.

Everything downstream (planner, table, sim) takes a :class:`Robot`; the
description's public names are re-exported here.
"""

from hopbot.model.robot import (
                                JOINTS,
                                SEGMENTS,
                                JointRange,
                                Robot,
                                RobotConfigError,
                                Segment,
                                default_robot_text,
                                load_robot,
                                robot_from_dict,
)
from hopbot.model.servo import Servo, ServoCalibration

__all__ = ["JOINTS", "SEGMENTS", "JointRange", "Robot", "RobotConfigError", "Segment",
           "Servo", "ServoCalibration", "default_robot_text", "load_robot", "robot_from_dict"]
