"""Robots from example-robot-data, by name."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from hydromanip.errors import RobotError, closest, one_line


def load_example_robot(name: str) -> tuple[str, tuple[str, ...]]:
    """Return the URDF text and package directories of an example-robot-data robot.

    Raises:
        RobotError: If ``name`` is not one of its robots, or its files cannot be loaded.
    """
    try:
        from example_robot_data import robots_loader
    except ImportError as exc:
        raise RobotError(
            f"{name!r} is not a file, and example-robot-data is not installed ({exc}); "
            "give a .urdf/.xacro path or install example-robot-data"
        ) from exc

    if name not in robots_loader.ROBOTS:
        hint = closest(name, robots_loader.ROBOTS)
        raise RobotError(
            f"{name!r} is neither a file nor an example-robot-data robot{hint}; "
            f"give a .urdf/.xacro path or one of: {', '.join(sorted(robots_loader.ROBOTS))}"
        )
    try:
        loader = robots_loader.ROBOTS[name]()
        urdf_path = Path(loader.df_path)
        root = Path(loader.model_path)
        text = urdf_path.read_text()
    except Exception as exc:  # loaders raise ImportError, OSError, ValueError, ...
        raise RobotError(
            f"example-robot-data cannot load {name!r}: {one_line(exc)}; choose another robot "
            "or give its URDF file"
        ) from exc
    return continuous_as_revolute(text), (str(root), str(root.parent))


def continuous_as_revolute(urdf: str) -> str:
    """The URDF with each continuous joint written as a revolute joint without limits.

    A continuous joint is a revolute joint with no range; Pinocchio gives it two coordinates
    (cos, sin: nq = 2, nv = 1), which the trackers and samplers, written for one coordinate
    per joint, cannot start from. As a revolute joint it has one coordinate, the unwrapped
    angle [rad]: the same kinematics and dynamics. Its range is written lower = upper = 0,
    which :func:`hydromanip.model.arm.build_arm` reads as no limits; effort and velocity
    limits are kept, and a missing one is written 0, which the nominal actuators and motors
    read as missing, as they read Pinocchio's inf for a continuous joint without one. A URDF
    with no continuous joint is returned as it is.
    """
    if 'type="continuous"' not in urdf and "type='continuous'" not in urdf:
        return urdf
    root = ET.fromstring(urdf)
    for joint in root.iter("joint"):
        if joint.get("type") != "continuous":
            continue
        joint.set("type", "revolute")
        limit = joint.find("limit")
        if limit is None:
            limit = ET.SubElement(joint, "limit")
        limit.set("lower", "0")
        limit.set("upper", "0")
        for attr in ("effort", "velocity"):
            limit.set(attr, limit.get(attr, "0"))
    return ET.tostring(root, encoding="unicode")
