"""Frame kinematics over a batch of configurations: end-effector pose and Jacobian, and the
actuator lengths and moment arms from the pin frames, all through Pinocchio."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .arm import Arm

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: Row of the 6D LOCAL_WORLD_ALIGNED frame Jacobian for each task-space axis name.
TASK_ROWS = {"x": 0, "y": 1, "z": 2, "rx": 3, "ry": 4, "rz": 5}


def task_rows(axes: str = "xyz") -> tuple[int, ...]:
    """Jacobian rows of a task-space axis string like ``"xyz"``, ``"xz"`` or ``"xyzrxryrz"``."""
    rows, rest = [], axes
    while rest:
        for name in ("rx", "ry", "rz", "x", "y", "z"):
            if rest.startswith(name):
                rows.append(TASK_ROWS[name])
                rest = rest[len(name) :]
                break
        else:
            from .errors import ConfigError

            raise ConfigError(f"task axes {axes!r}: expected letters from x y z rx ry rz")
    return tuple(rows)


@dataclass(frozen=True)
class KinematicsBatch:
    """Kinematic quantities at N configurations.

    Attributes:
        x: End-effector position [m], shape (N, 3).
        J: Task Jacobian (LOCAL_WORLD_ALIGNED rows picked by the task), shape (N, m, n).
        L: Actuator lengths [m] (rotary: joint angle [rad]), shape (N, n).
        D: Moment-arm matrix dL/dq [m/rad], shape (N, n, n); diagonal for the paper's arm.
        base: Base-pin positions [m], shape (N, n, 3) (zeros for rotary actuators).
        rod: Rod-pin positions [m], shape (N, n, 3).
    """

    x: np.ndarray
    J: np.ndarray
    L: np.ndarray
    D: np.ndarray
    base: np.ndarray
    rod: np.ndarray


def ee_position_jacobian(arm: Arm, q: np.ndarray, rows=(0, 1, 2)) -> tuple[np.ndarray, np.ndarray]:
    """End-effector position [m] (3,) and task Jacobian (m, nv) at one configuration ``q``."""
    model, data = arm.model, arm.data
    fid = arm.robot.ee_id
    J = pin.computeFrameJacobian(model, data, q, fid, _LWA)
    frame = model.frames[fid]
    x = data.oMi[frame.parentJoint].act(frame.placement.translation)
    return x, J[list(rows)]


def evaluate(arm: Arm, q: np.ndarray, rows=(0, 1, 2)) -> KinematicsBatch:
    """Kinematics at each row of ``q`` (N, nq).

    Cylinder length L = |p_rod - p_base| and moment-arm row dL/dq = u^T (J_rod - J_base)[:3],
    u the unit vector from base to rod pin (the generalisation of eq. 23).
    """
    model, data = arm.model, arm.data
    N, n = len(q), arm.n
    out = {
        "x": np.empty((N, 3)),
        "J": np.empty((N, len(rows), model.nv)),
        "L": np.empty((N, n)),
        "D": np.zeros((N, n, model.nv)),
        "base": np.zeros((N, n, 3)),
        "rod": np.zeros((N, n, 3)),
    }
    cyl = np.flatnonzero(arm.is_cylinder)
    rot = np.flatnonzero(~arm.is_cylinder)
    fid = arm.robot.ee_id
    rows = list(rows)
    for k in range(N):
        pin.computeJointJacobians(model, data, q[k])
        pin.updateFramePlacements(model, data)
        out["x"][k] = data.oMf[fid].translation
        out["J"][k] = pin.getFrameJacobian(model, data, fid, _LWA)[rows]
        for i in cyl:
            b, r = int(arm.base_ids[i]), int(arm.rod_ids[i])
            out["base"][k, i] = data.oMf[b].translation
            out["rod"][k, i] = data.oMf[r].translation
            dJ = (
                pin.getFrameJacobian(model, data, r, _LWA)[:3]
                - pin.getFrameJacobian(model, data, b, _LWA)[:3]
            )
            d = out["rod"][k, i] - out["base"][k, i]
            length = np.linalg.norm(d)
            out["L"][k, i] = length
            out["D"][k, i] = (d / length) @ dJ
    if len(rot):
        qi = np.array([model.joints[model.getJointId(arm.actuators[i].joint)].idx_q for i in rot])
        out["L"][:, rot] = q[:, qi]
        out["D"][:, rot, arm.joint_v[rot]] = 1.0
    return KinematicsBatch(**out)


def ee_bias_acceleration(arm: Arm, q: np.ndarray, dq: np.ndarray, rows=(0, 1, 2)) -> np.ndarray:
    """dJ/dt dq of the task rows at one state: the classical end-effector acceleration at zero
    joint acceleration (linear rows [m/s^2]; angular rows [rad/s^2])."""
    model, data = arm.model, arm.data
    pin.forwardKinematics(model, data, q, dq, np.zeros(model.nv))
    acc = pin.getFrameClassicalAcceleration(model, data, arm.robot.ee_id, _LWA).vector
    return acc[list(rows)]
