"""hydromanip: power of fluid-driven robot arms along a task path, with MVE, MFE and MPE.

Pure computation only: importing the package never imports matplotlib or meshcat.
"""

from .actuators import ActuatorConfig, Circuit, Cylinder, Rotary, load_actuators, parse_actuators
from .arm import Arm, build_arm
from .errors import (
    ConfigError,
    FeasibilityError,
    FrameNotFoundError,
    HydromanipError,
    InputError,
    OutputError,
    RobotError,
    TrajectoryError,
    ViewerError,
)
from .measures import EllipsoidMeasures, ellipsoid_axes, ellipsoid_measures, unit_ball_volume
from .pipeline import Result, analyse_circle, analyse_trajectory
from .robot import DEFAULT_ACTUATORS, DEFAULT_ROBOT, Robot, load_robot
from .trajectory import Circle, JointTrajectory, Task, track

__version__ = "0.1.0"

__all__ = [
    "DEFAULT_ACTUATORS",
    "DEFAULT_ROBOT",
    "ActuatorConfig",
    "Arm",
    "Circle",
    "Circuit",
    "ConfigError",
    "Cylinder",
    "EllipsoidMeasures",
    "FeasibilityError",
    "FrameNotFoundError",
    "HydromanipError",
    "InputError",
    "JointTrajectory",
    "OutputError",
    "Result",
    "Robot",
    "RobotError",
    "Rotary",
    "Task",
    "TrajectoryError",
    "ViewerError",
    "__version__",
    "analyse_circle",
    "analyse_trajectory",
    "build_arm",
    "ellipsoid_axes",
    "ellipsoid_measures",
    "load_actuators",
    "load_robot",
    "parse_actuators",
    "track",
    "unit_ball_volume",
]
