"""Reading the CSV files of a task given by the user: Cartesian waypoints (``t,x,y,z``) and
joint logs (``t``, one column per joint, optional ``d_``, ``dd_``, ``pA_``, ``pB_`` columns).

Every problem is one line naming the file, the row (the line number in the file, the header
being line 1) and the column. Lines starting with ``#`` are comments.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from hydromanip.errors import InputError
from hydromanip.physics.joint_motion import JointLog
from hydromanip.physics.paths import WaypointPath, check_times

#: Columns of a waypoint file, and its optional orientation columns (a unit quaternion).
WAYPOINT_COLUMNS, ORIENTATION_COLUMNS = ("t", "x", "y", "z"), ("qx", "qy", "qz", "qw")
#: Optional per-joint columns of a joint log: rate, acceleration, cap and rod pressure.
JOINT_PREFIXES = ("d_", "dd_", "pA_", "pB_")


def read_table(path: str | Path, param: str) -> tuple[list[str], np.ndarray, list[int]]:
    """(column names, values (rows, columns), the file line of each row) of a numeric CSV.

    Raises:
        InputError: The file cannot be read, has no header or rows, a row has another number
            of cells, or a cell is not a finite number (naming the row and column).
    """
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            lines = [(i, row) for i, row in enumerate(csv.reader(fh), 1)]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"cannot read {path}: {exc}", params=(param,)) from exc
    lines = [(i, r) for i, r in lines if r and not r[0].lstrip().startswith("#")]
    if len(lines) < 2:
        raise InputError(f"{path}: expected a header line and data rows", params=(param,))
    names = [c.strip() for c in lines[0][1]]
    dup = sorted({c for c in names if names.count(c) > 1})
    if dup:
        raise InputError(f"{path}: column {dup[0]!r} appears twice in the header", params=(param,))
    values = np.empty((len(lines) - 1, len(names)))
    rows = []
    for k, (line, cells) in enumerate(lines[1:]):
        if len(cells) != len(names):
            raise InputError(
                f"{path}: row {line} has {len(cells)} cells, the header {len(names)}",
                params=(param,),
            )
        for j, cell in enumerate(cells):
            try:
                value = float(cell)
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                raise InputError(
                    f"{path}: row {line}, column {names[j]}: {cell.strip()!r} is not a finite "
                    "number",
                    params=(param,),
                )
            values[k, j] = value
        rows.append(line)
    return names, values, rows


def _times(path: Path, names: list[str], values: np.ndarray, rows: list[int], param: str):
    """The t column, checked strictly increasing (the row named by its file line)."""
    if "t" not in names:
        raise InputError(f"{path}: no column t (time [s])", params=(param,))
    t = values[:, names.index("t")]
    check_times(t, str(path), rows, params=(param,))
    return t


def read_waypoints(path: str | Path, rate: float = 500.0) -> WaypointPath:
    """The :class:`hydromanip.physics.paths.WaypointPath` of a ``t,x,y,z`` file [s, m]."""
    path = Path(path)
    names, values, rows = read_table(path, "path")
    oriented = any(c in names for c in ORIENTATION_COLUMNS)
    expected = WAYPOINT_COLUMNS + (ORIENTATION_COLUMNS if oriented else ())
    extra = [c for c in names if c not in expected]
    missing = [c for c in expected if c not in names]
    if extra or missing:
        what = f"unknown column {extra[0]!r}" if extra else f"no column {missing[0]}"
        raise InputError(
            f"{path}: {what}; expected columns t, x, y, z and optionally all of qx, qy, qz, qw",
            params=("path",),
        )
    t = _times(path, names, values, rows, "path")
    x = values[:, [names.index(c) for c in "xyz"]]
    quat = values[:, [names.index(c) for c in ORIENTATION_COLUMNS]] if oriented else None
    return WaypointPath(t=t, x=x, rate=rate, source=str(path), quat=quat)


def _is_prismatic(model, j: int) -> bool:
    name = model.joints[j].shortname()
    return "Prismatic" in name or name in ("JointModelPX", "JointModelPY", "JointModelPZ")


def read_joint_log(path: str | Path, arm, units: str = "rad") -> JointLog:
    """The :class:`hydromanip.physics.joint_motion.JointLog` of a joint-log CSV.

    Args:
        path: The file: ``t`` [s], one column per actuated joint named after it [rad or m],
            optional ``d_<joint>`` [rad/s], ``dd_<joint>`` [rad/s^2] (all joints or none),
            ``pA_<joint>``, ``pB_<joint>`` [Pa] (any joints).
        arm: The arm (its joints name the columns).
        units: "rad" or "deg": the unit of the revolute joints' q, d_ and dd_ columns
            (prismatic joints are in metres either way).
    """
    path = Path(path)
    if units not in ("rad", "deg"):
        raise InputError(f"joint units must be rad or deg, got {units!r}", params=("joint_units",))
    model = arm.model
    joints = [model.names[j] for j in range(1, model.njoints) if model.joints[j].nq > 0]
    if any(model.joints[j].nq != 1 for j in range(1, model.njoints)):
        raise InputError(
            f"{path}: joint logs need 1-DOF joints (no continuous or free joints)",
            params=("joint_trajectory",),
        )
    names, values, rows = read_table(path, "joint_trajectory")
    listed = ", ".join(joints)
    for c in names:
        base = next((c[len(p) :] for p in JOINT_PREFIXES if c.startswith(p)), c)
        if c != "t" and base not in joints:
            raise InputError(
                f"{path}: column {c!r} names no joint of the arm (its joints: {listed})",
                params=("joint_trajectory",),
            )
    for j in joints:
        if j not in names:
            raise InputError(
                f"{path}: no column for joint {j!r} (the arm's joints: {listed})",
                params=("joint_trajectory",),
            )
    t = _times(path, names, values, rows, "joint_trajectory")
    scale = np.array(
        [
            1.0 if units == "rad" or _is_prismatic(model, j) else math.pi / 180
            for j in range(1, model.njoints)
        ]
    )

    def block(prefix: str):
        have = [f"{prefix}{j}" in names for j in joints]
        if not any(have):
            return None
        if not all(have):
            lack = joints[have.index(False)]
            raise InputError(
                f"{path}: column {prefix}{lack} is missing: give {prefix} columns for every "
                f"joint ({listed}) or none",
                params=("joint_trajectory",),
            )
        return values[:, [names.index(f"{prefix}{j}") for j in joints]] * scale

    pressures = {
        side: {j: values[:, names.index(f"{side}_{j}")] for j in joints if f"{side}_{j}" in names}
        for side in ("pA", "pB")
    }
    return JointLog(
        t=t,
        q=block(""),
        dq=block("d_"),
        ddq=block("dd_"),
        pA=pressures["pA"],
        pB=pressures["pB"],
        source=str(path),
    )
