"""``hydromanip urdf``: write the expanded URDF of a robot."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hydromanip.cli.common import add_robot_options, xacro_args


def add_options(p: argparse.ArgumentParser) -> None:
    add_robot_options(p)
    p.add_argument("-o", "--output", type=Path, help="file to write (default: stdout)")


def urdf(args: argparse.Namespace) -> int:
    """Write the expanded URDF of the robot."""
    from hydromanip.io.output import write_text
    from hydromanip.model.robot import load_robot

    robot = load_robot(args.robot, None, xacro_args(args.xacro_arg))
    if args.output is None:
        sys.stdout.write(robot.urdf)
    else:
        write_text(args.output, robot.urdf)
    return 0
