"""The robot: its description (robot.py), kinematics, dynamics and servos.

Everything downstream (planner, table, sim) takes a :class:`Robot`; the
description's public names are re-exported here.
"""

from hopbot.model.robot import (
                                DEFAULT_CALIBRATION,
                                JOINTS,
                                SEGMENTS,
                                JointRange,
                                Robot,
                                RobotConfigError,
                                Segment,
                                ServoCalibration,
                                default_robot_text,
                                load_robot,
                                robot_from_dict,
)

__all__ = ["DEFAULT_CALIBRATION", "JOINTS", "SEGMENTS", "JointRange", "Robot",
           "RobotConfigError", "Segment", "ServoCalibration", "default_robot_text",
           "load_robot", "robot_from_dict"]
