"""Robots from example-robot-data, by name."""

from __future__ import annotations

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
    return text, (str(root), str(root.parent))
