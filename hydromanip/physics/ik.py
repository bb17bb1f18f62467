"""Inverse kinematics of the end-effector position: batched Gauss-Newton within the joint limits.

One solver for one configuration and for a batch: the start configuration of a path
(:mod:`hydromanip.physics.trajectory`) and the configurations of the workspace map's xz slice
(:mod:`hydromanip.studies.workspace_map`). Each iteration takes the minimum-norm Gauss-Newton
step on the task's position rows, dq = J^+ (x_target - x(q)) (for a square J numpy's batched
LAPACK solve, J^-1; otherwise, or where a J of the batch is exactly singular, numpy's batched
pseudo-inverse), limits each joint's step to ``max_step`` (a near-singular pose's long step
would jump to another branch) and clips q into the bounds. Samples stop iterating once their
distance to the target is below ``tol``.

x and J come from Pinocchio for one configuration (the cheapest call there) and from the batch
kinematics of :mod:`hydromanip.physics.batch` for a batch where the joint types allow it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hydromanip.errors import ConfigError
from hydromanip.model.arm import Arm
from hydromanip.physics.batch import as_array
from hydromanip.physics.kinematics import _LWA, chain_of


@dataclass(frozen=True)
class IKSolution:
    """Result of :func:`solve_position`.

    Attributes:
        q: Configurations [rad or m], shape (m, nq) (or (nq,) for one target); inside the
            bounds given.
        distance: Remaining distance of the end effector from each target [m], shape (m,)
            (or a float).
        converged: distance < tol, shape (m,) (or a bool).
    """

    q: np.ndarray
    distance: np.ndarray
    converged: np.ndarray


def _position_and_jacobian(arm: Arm, chain, q: np.ndarray, rows: list[int]):
    """(x (m, r), J (m, r, nv)) of the end effector on the position ``rows`` at q (m, nq)."""
    fid = arm.robot.ee_id
    m, nv = len(q), arm.model.nv
    if chain is not None:
        joint = arm.model.frames[fid].parentJoint
        poses = chain.poses(np.ascontiguousarray(q.T))
        x = chain.frame_position(poses, fid)
        cols = chain.point_jacobian(poses, joint, x)
        X = np.stack([as_array(x[r], m) for r in rows], axis=1)
        J = np.zeros((m, len(rows), nv))
        for c, col in cols.items():
            for i, r in enumerate(rows):
                J[:, i, c] = as_array(col[r], m)
        return X, J
    model, data = arm.model, arm.data
    X, J = np.empty((m, len(rows))), np.empty((m, len(rows), nv))
    for k in range(m):
        J[k] = pin.computeFrameJacobian(model, data, q[k], fid, _LWA)[rows]
        X[k] = pin.updateFramePlacement(model, data, fid).translation[rows]
    return X, J


def _step(J: np.ndarray, e: np.ndarray, max_step: float) -> np.ndarray:
    """The minimum-norm Gauss-Newton step J^+ e of each sample, each joint's within
    +-``max_step``."""
    rhs = e[..., None]
    dq = None
    if J.shape[1] == J.shape[2]:
        try:
            dq = np.linalg.solve(J, rhs)[..., 0]
        except np.linalg.LinAlgError:  # a J of the batch is exactly singular
            dq = None
    if dq is None:  # redundant, or singular
        dq = (np.linalg.pinv(J) @ rhs)[..., 0]
    return np.clip(np.nan_to_num(dq), -max_step, max_step)


def solve_position(
    arm: Arm,
    target,
    q0,
    rows=(0, 1, 2),
    *,
    lower=None,
    upper=None,
    iterations: int = 50,
    tol: float = 1e-12,
    max_step: float = 0.5,
) -> IKSolution:
    """Configurations that put the end effector at ``target`` on the position ``rows``.

    Args:
        arm: The arm (joints with one coordinate each: nq == nv).
        target: Target positions [m] on ``rows``, shape (m, len(rows)), or (len(rows),) for one.
        q0: Start configurations, shape (m, nq), or (nq,) for one.
        rows: Position rows of the task (from 0, 1, 2 for x, y, z).
        lower: Lower bounds of q (default the arm's joint limits; -inf: none).
        upper: Upper bounds of q (default the arm's joint limits; inf: none).
        iterations: Gauss-Newton iterations at most.
        tol: Distance [m] below which a sample has converged.
        max_step: Largest change of a joint per iteration [rad or m].

    Returns:
        The :class:`IKSolution`; a sample that did not converge keeps its last iterate.

    Raises:
        ConfigError: A row that is not a position row, or a joint with nq != nv.
    """
    rows = list(rows)
    if not rows or any(r not in (0, 1, 2) for r in rows):
        raise ConfigError(f"inverse kinematics needs position rows from 0, 1, 2, got {rows}")
    if arm.model.nq != arm.model.nv:
        raise ConfigError("inverse kinematics needs joints with one coordinate each (nq == nv)")
    single = np.ndim(q0) == 1
    q = np.array(np.atleast_2d(q0), dtype=float)
    target = np.atleast_2d(np.asarray(target, dtype=float))
    lo = arm.lower if lower is None else np.asarray(lower, float)
    hi = arm.upper if upper is None else np.asarray(upper, float)
    chain = None if single else chain_of(arm)
    dist = np.full(len(q), np.inf)
    active = np.arange(len(q))
    for it in range(iterations + 1):
        X, J = _position_and_jacobian(arm, chain, q[active], rows)
        e = target[active] - X
        dist[active] = np.sqrt((e * e).sum(axis=1))
        keep = dist[active] >= tol
        active, J, e = active[keep], J[keep], e[keep]
        if not len(active) or it == iterations:
            break
        q[active] = np.clip(q[active] + _step(J, e, max_step), lo, hi)
    converged = dist < tol
    if single:
        return IKSolution(q=q[0], distance=float(dist[0]), converged=bool(converged[0]))
    return IKSolution(q=q, distance=dist, converged=converged)
