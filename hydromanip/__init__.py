"""hydromanip: power of fluid-driven robot arms along a task path, with MVE, MFE and MPE.

Pure computation only: importing the package never imports matplotlib or meshcat. The names
below are loaded on first use (``hydromanip.Result`` imports :mod:`hydromanip.studies.pipeline`, and
with it Pinocchio and scipy, then), so that ``import hydromanip.cli`` or
``import hydromanip.errors`` costs next to nothing.
"""

from importlib import import_module

__version__ = "0.1.0"

#: Every public name of the package and the submodule that defines it.
_SOURCES = {
    "ActuatorConfig": "model.actuators",
    "Circuit": "model.actuators",
    "Cylinder": "model.actuators",
    "Rotary": "model.actuators",
    "load_actuators": "model.actuators",
    "parse_actuators": "model.actuators",
    "Arm": "model.arm",
    "build_arm": "model.arm",
    "ConfigError": "errors",
    "FeasibilityError": "errors",
    "FrameNotFoundError": "errors",
    "HydromanipError": "errors",
    "InputError": "errors",
    "OutputError": "errors",
    "WriteStoppedError": "errors",
    "RobotError": "errors",
    "TrajectoryError": "errors",
    "ViewerError": "errors",
    "EllipsoidMeasures": "physics.measures",
    "ellipsoid_axes": "physics.measures",
    "ellipsoid_measures": "physics.measures",
    "unit_ball_volume": "physics.measures",
    "Result": "studies.pipeline",
    "analyse_circle": "studies.pipeline",
    "analyse_trajectory": "studies.pipeline",
    "Run": "studies.stream",
    "analyse_chunks": "studies.stream",
    "DEFAULT_ACTUATORS": "model.robot",
    "DEFAULT_ROBOT": "model.robot",
    "Robot": "model.robot",
    "load_robot": "model.robot",
    "Circle": "physics.trajectory",
    "JointTrajectory": "physics.trajectory",
    "Task": "physics.trajectory",
    "track": "physics.trajectory",
}

__all__ = sorted([*_SOURCES, "__version__"])


def __getattr__(name: str):
    """Import the submodule that defines ``name`` on first use (PEP 562)."""
    if name not in _SOURCES:
        python_says = f"module {__name__!r} has no attribute {name!r}"  # as without __getattr__
        raise AttributeError(python_says, name=name)
    value = getattr(import_module(f".{_SOURCES[name]}", __name__), name)
    globals()[name] = value  # the next lookup does not come here
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
