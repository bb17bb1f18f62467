"""Robots from example-robot-data, by name."""

from __future__ import annotations

from pathlib import Path

from .errors import RobotError, closest


def load_example_robot(name: str) -> tuple[str, tuple[str, ...]]:
    """Return the URDF text and package directories of an example-robot-data robot."""
    from example_robot_data import robots_loader

    if name not in robots_loader.ROBOTS:
        hint = closest(name, robots_loader.ROBOTS)
        raise RobotError(
            f"{name!r} is neither a file nor an example-robot-data robot{hint}; "
            f"give a .urdf/.xacro path or one of: {', '.join(sorted(robots_loader.ROBOTS))}"
        )
    loader = robots_loader.ROBOTS[name]()
    urdf_path = Path(loader.df_path)
    root = Path(loader.model_path)
    return urdf_path.read_text(), (str(root), str(root.parent))
