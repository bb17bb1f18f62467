"""Loading the robot description: a xacro file, a URDF file or an example-robot-data name."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pinocchio as pin

from .errors import FrameNotFoundError, RobotError

#: The paper's arm, shipped beside the package in the repository.
DEFAULT_ROBOT = Path(__file__).resolve().parent.parent / "robot" / "hydraulic_arm_3dof.urdf.xacro"
#: Its actuators and circuit.
DEFAULT_ACTUATORS = DEFAULT_ROBOT.with_name("hydraulic_arm_3dof.toml")


@dataclass(frozen=True)
class Robot:
    """A kinematic and dynamic model with its chosen end-effector frame.

    Attributes:
        model: The Pinocchio model (SI units, gravity -9.81 m/s^2 along z).
        urdf: The URDF text it was built from (expanded, for a xacro source).
        source: Where it came from (a path or an example-robot-data name).
        ee_frame: Name of the end-effector frame.
        package_dirs: Directories that ``package://`` mesh URIs resolve against.
    """

    model: pin.Model
    urdf: str
    source: str
    ee_frame: str
    package_dirs: tuple[str, ...] = ()

    @property
    def ee_id(self) -> int:
        """Pinocchio id of the end-effector frame."""
        return self.model.getFrameId(self.ee_frame)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of the moving joints in model order (1..n in the files)."""
        return tuple(self.model.names[1:])


def expand_xacro(path: str | Path, args: dict[str, str] | None = None) -> str:
    """Expand a xacro file to URDF text with ``xacro``, passing ``NAME:=VALUE`` arguments."""
    import xacro  # imported here: it is slow to import and only xacro sources need it

    try:
        return xacro.process_file(str(path), mappings=dict(args or {})).toprettyxml(indent="  ")
    except Exception as exc:  # xacro raises bare exceptions of many kinds
        raise RobotError(f"xacro failed on {path}: {exc}; fix the xacro file") from exc


def _tip_frame(model: pin.Model) -> str:
    """The last body or operational frame on the deepest joint: the chain's tip."""
    last = model.njoints - 1
    kinds = (pin.FrameType.BODY, pin.FrameType.OP_FRAME)
    tips = [f.name for f in model.frames if f.parentJoint == last and f.type in kinds]
    if not tips:
        raise RobotError("the model has no body frame on its last joint; pass --ee FRAME")
    return tips[-1]


def robot_from_urdf(
    urdf: str, source: str, ee: str | None = None, package_dirs: tuple[str, ...] = ()
) -> Robot:
    """Build a :class:`Robot` from URDF text.

    Args:
        urdf: URDF XML text.
        source: Shown in messages and the summary.
        ee: End-effector frame name; default the tip of the kinematic chain.
        package_dirs: Where ``package://`` URIs resolve.

    Raises:
        RobotError: If Pinocchio cannot build the model.
        FrameNotFoundError: If ``ee`` is not a frame of the model (lists the ones that are).
    """
    try:
        model = pin.buildModelFromXML(urdf)
    except (RuntimeError, ValueError) as exc:
        raise RobotError(f"cannot build a model from {source}: {exc}; fix the URDF") from exc
    if model.nv == 0:
        raise RobotError(f"{source} has no moving joint; an arm needs at least one")
    names = [f.name for f in model.frames]
    if ee is None:
        ee = _tip_frame(model)
    elif ee not in names:
        raise FrameNotFoundError(ee, names[1:], what="end-effector frame")
    return Robot(model=model, urdf=urdf, source=source, ee_frame=ee, package_dirs=package_dirs)


def load_robot(
    spec: str | Path | None = None, ee: str | None = None, xacro_args: dict[str, str] | None = None
) -> Robot:
    """Load a robot from a xacro path, a URDF path, or an example-robot-data name.

    Args:
        spec: ``*.xacro`` (expanded with ``xacro_args``), ``*.urdf``, or a name such as ``"ur5"``.
            Default: the paper's 3-DOF hydraulic arm.
        ee: End-effector frame; default the tip of the chain.
        xacro_args: ``NAME -> VALUE`` arguments for a xacro file.
    """
    path = Path(spec) if spec is not None else DEFAULT_ROBOT
    text = str(spec) if spec is not None else ""
    if spec is None or text.endswith((".xacro", ".urdf", ".xml")) or path.exists():
        if not path.is_file():
            raise RobotError(f"robot file {path} does not exist; check --robot")
        if path.suffix == ".xacro":
            urdf = expand_xacro(path, xacro_args)
        else:
            try:
                urdf = path.read_text()
            except (OSError, UnicodeDecodeError) as exc:
                raise RobotError(f"cannot read {path}: {exc}") from exc
        return robot_from_urdf(urdf, str(path), ee, package_dirs=(str(path.parent),))
    from ._erd import load_example_robot

    urdf, package_dirs = load_example_robot(text)
    return robot_from_urdf(urdf, text, ee, package_dirs=package_dirs)
