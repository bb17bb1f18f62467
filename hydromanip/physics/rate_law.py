"""The resolved-rate law of :func:`hydromanip.physics.trajectory.track` (docs/physics.md §4.2):
the joint rates dq and accelerations ddq at configurations q and times t, one formula for one
sample and for a batch.

    dq = J^+ b,  b = W (v_ref + k e),  (+ (I - J^+ J) z for a redundant arm)

J is the task Jacobian (the task's rows of the LOCAL_WORLD_ALIGNED frame Jacobian, angular
rows scaled by the task's length, W), e the task error (x_ref - x on the position rows; on
angular rows log3(R_ref R^T), R_ref the path's orientation or the start orientation held),
v_ref the reference velocity (dx_ref; omega_ref, 0 where held), k the feedback gain and z the
null-space posture k_p (q_mid - q) of a redundant arm. J^+ is the damped least-squares inverse
V diag(s_i / (s_i^2 + lambda^2)) U^T from the SVD J = U diag(s) V^T: lambda = 0 (the
pseudo-inverse, J^-1 for a square J) unless s_min < DAMP_BELOW s_max, then
lambda = _DAMPING s_max (Maciejewski & Klein). Where a 3x3 J is far from damping
(s_max / s_min < 100), the batch's J^-1 b is an LU solve instead (:class:`_Solver`; the
same quantity; the one sample of an RK4 stage keeps the SVD, cheaper there).

The accelerations are the time derivative of the law,

    ddq = J^+ (db - dJ dq) (+ (I - J^+ J) dz),  db = W a_ref + k (W v_ref - J dq),

exact for a square J (d/dt log3(R_ref R^T) = omega_ref - omega at zero orientation error);
for a redundant arm at an undamped sample the exact derivative of J^+ b + (I - J^+ J) z with
d(J^+) = -J^+ dJ J^+ + (I - J^+ J) dJ^T (J J^T)^-1.

x, J and dJ dq come from the batch kinematics (:mod:`hydromanip.physics.batch`, closed-form
dJ dq) for a square position task on supported joints, else from Pinocchio sample by sample;
the formula is the same.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from hydromanip._chunks import CHUNK, chunks
from hydromanip.errors import ConfigError
from hydromanip.model.arm import Arm
from hydromanip.physics import _fast
from hydromanip.physics.batch import Chain, Poses, as_array, point_bias_acceleration
from hydromanip.physics.ik import joint_ranges
from hydromanip.physics.kinematics import _LWA, EndEffector, chain_of, task_rows
from hydromanip.physics.paths import Path, _positive

#: Below this ratio s_min / s_max of the task Jacobian's singular values the rate law is damped.
DAMP_BELOW = 1e-4
#: Damping lambda of the damped least squares, relative to the largest singular value.
_DAMPING = 1e-3
#: Null-space posture gain k_p [1/s] of a redundant arm (pulls joints toward mid-range).
POSTURE_GAIN = 5.0


@dataclass(frozen=True)
class Task:
    """The task space: which rows of the end effector's 6D velocity the path prescribes.

    Attributes:
        axes: Letters from x y z rx ry rz, e.g. "xyz" (position, the default), "xz" (a planar
            arm moving in the x-z plane) or "xyzrxryrz" (full 6D: the orientation is held at
            its initial value while the position follows the path).
        length_scale: L [m] that turns the angular rows into velocities (L omega, [m/s]) so that
            6D measures mix commensurate units; 1 m by default.
    """

    axes: str = "xyz"
    length_scale: float = 1.0

    def __post_init__(self) -> None:
        _positive(self.length_scale, "length_scale", "[m]")
        if len(set(self.rows)) != len(self.rows):
            raise ConfigError(f"task axes {self.axes!r} repeat an axis", params=("task_axes",))

    @property
    def rows(self) -> tuple[int, ...]:
        """Rows of the LOCAL_WORLD_ALIGNED 6D frame Jacobian, in the order given."""
        return task_rows(self.axes)

    @property
    def weights(self) -> np.ndarray:
        """Row scale: 1 for linear rows, length_scale for angular rows."""
        return np.array([1.0 if r < 3 else self.length_scale for r in self.rows])


class Reference(NamedTuple):
    """The path's reference at N times, on the task's rows.

    Attributes:
        x: Position [m] on the task's position rows, shape (N, p).
        v: Velocity [m/s] on position rows, angular velocity omega_ref [rad/s] on angular
            rows (0 where the start orientation is held), shape (N, m).
        a: Their derivatives [m/s^2, rad/s^2], shape (N, m).
        R: Orientation to follow (the start's where held), shape (N, 3, 3); None without
            angular rows.
    """

    x: np.ndarray
    v: np.ndarray
    a: np.ndarray
    R: np.ndarray | None

    def at(self, k: slice) -> Reference:
        """The reference at the samples ``k``."""
        return Reference(self.x[k], self.v[k], self.a[k], None if self.R is None else self.R[k])


Index = slice | list[int]


class _Rows(NamedTuple):
    """Where the task's rows sit: in the task vector and in the 6D frame Jacobian (each a
    slice where the indices are consecutive)."""

    lin: Index  # task-vector indices of the position rows
    ang: Index  # ... of the angular rows
    pos: Index  # the position rows (0-2) in task order
    rot: Index  # the angular rows (0-2 of the angular part) in task order
    jacobian: Index  # the task's rows of the 6D frame Jacobian
    oriented: bool  # True if the task has angular rows


def _index(idx: list[int]) -> Index:
    """A slice for consecutive indices (cheaper to apply than a list), else the list."""
    if idx and idx == list(range(idx[0], idx[-1] + 1)):
        return slice(idx[0], idx[-1] + 1)
    return idx


def _rows(task: Task) -> _Rows:
    rows = task.rows
    return _Rows(
        lin=_index([i for i, r in enumerate(rows) if r < 3]),
        ang=_index([i for i, r in enumerate(rows) if r >= 3]),
        pos=_index([r for r in rows if r < 3]),
        rot=_index([r - 3 for r in rows if r >= 3]),
        jacobian=_index(list(rows)),
        oriented=max(rows) >= 3,
    )


def reference(path: Path, task: Task, t: np.ndarray, R0: np.ndarray) -> Reference:
    """The :class:`Reference` of ``path`` at the times ``t`` [s]; ``R0`` is the orientation
    held on angular rows where the path gives none."""
    rows = _rows(task)
    x, dx, ddx = path.reference(t)
    v, a = np.zeros((len(t), len(task.rows))), np.zeros((len(t), len(task.rows)))
    v[:, rows.lin], a[:, rows.lin] = dx[:, rows.pos], ddx[:, rows.pos]
    R = None
    if rows.oriented:
        orientation = path.orientation(t)
        if orientation is None:
            R = np.broadcast_to(R0, (len(t), 3, 3))
        else:
            R, omega, alpha = orientation
            v[:, rows.ang], a[:, rows.ang] = omega[:, rows.rot], alpha[:, rows.rot]
    return Reference(x[:, rows.pos], v, a, R)


class TaskKinematics(NamedTuple):
    """The end effector at N configurations.

    Attributes:
        x: Position [m], shape (N, 3).
        R: Rotation, shape (N, 3, 3); None for a position task.
        J: Task Jacobian (angular rows scaled by the task's length), shape (N, m, nv).
        poses: The batch kinematics' joint poses (None where Pinocchio evaluated them).
    """

    x: np.ndarray
    R: np.ndarray | None
    J: np.ndarray
    poses: Poses | None


class Inverse(NamedTuple):
    """The damped least-squares inverse of each J (N, m, n) of a batch:
    J^+ = Vt^T diag(g) U^T (see the module docstring).

    Attributes:
        U: Left singular vectors, shape (N, m, m).
        g: s_i / (s_i^2 + lambda^2) (1 / s_i where undamped; 0 where s_i = 0), shape (N, m).
        Vt: Right singular vectors, shape (N, m, n).
        damped: Samples where lambda > 0 (s_min < DAMP_BELOW s_max), shape (N,).
    """

    U: np.ndarray
    g: np.ndarray
    Vt: np.ndarray
    damped: np.ndarray


def damped_inverse(J: np.ndarray) -> Inverse:
    """The :class:`Inverse` of each J of the batch (N, m, n), m <= n."""
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    s1 = s[:, :1]
    damped = s[:, -1] < DAMP_BELOW * s1[:, 0]
    lam2 = (_DAMPING * s1) ** 2 * damped[:, None]
    # s_i = 0 (a zero J) gives g_i = 0; the floor never meets a Jacobian's s_i > 0
    g = s / np.maximum(s * s + lam2, 1e-300)
    return Inverse(U, g, Vt, damped)


class _Solver:
    """``apply_inverse(damped_inverse(J), b, z)`` for each right-hand side of one batch J.

    Where J is 3x3 and its closed-form singular values (:mod:`hydromanip.physics._fast`) show
    s_1 / s_3 < 100 (far from DAMP_BELOW: never damped), J^+ = J^-1 and J^+ b is an LU solve
    (backward stable: its error, like the SVD's, is about s_1 / s_3 eps relative); the SVD's
    damped inverse serves every other sample (the batched SVD costs several times the closed
    form and two solves: docs/performance.md).
    """

    def __init__(self, J: np.ndarray) -> None:
        easy = np.zeros(len(J), dtype=bool)
        if J.shape[1:] == (3, 3):
            easy = _fast.well_conditioned_3x3(J)
        self.easy, self.hard = easy, ~easy
        self.J, self.inv = J[easy], damped_inverse(J[self.hard])
        self.damped = np.zeros(len(J), dtype=bool)
        self.damped[self.hard] = self.inv.damped

    def __call__(self, b: np.ndarray, z: np.ndarray | None = None) -> np.ndarray:
        """J^+ b (N, n), plus (I - J^+ J) z as :func:`apply_inverse`."""
        out = np.empty((len(b), self.inv.Vt.shape[2]))
        if len(self.J):
            out[self.easy] = np.linalg.solve(self.J, b[self.easy][..., None])[..., 0]
        hard = None if z is None else z[self.hard]
        out[self.hard] = apply_inverse(self.inv, b[self.hard], hard)
        return out


def apply_inverse(inv: Inverse, b: np.ndarray, z: np.ndarray | None = None) -> np.ndarray:
    """J^+ b (N, n) for b (N, m), plus the projection (I - J^+ J) z of ``z`` (N, n) on the
    null space of J where J has fewer rows than columns."""
    Vt = inv.Vt
    dq = ((inv.g * (b[:, None] @ inv.U)[:, 0])[:, None] @ Vt)[:, 0]
    if z is not None and Vt.shape[1] < Vt.shape[2]:
        dq += z - ((Vt @ z[..., None]).swapaxes(1, 2) @ Vt)[:, 0]
    return dq


def _redundant_derivative(
    J: np.ndarray,
    dJ: np.ndarray,
    b: np.ndarray,
    db: np.ndarray,
    z: np.ndarray,
    dz: np.ndarray,
) -> np.ndarray:
    """d/dt (J^+ b + N z), N = I - J^+ J, for full-row-rank J (N, m, n) with m < n:
    d(J^+) b + J^+ db + dN z + N dz, d(J^+) = -J^+ dJ J^+ + N dJ^T (J J^T)^-1,
    dN = -(d(J^+) J + J^+ dJ)."""
    T = np.swapaxes
    JJt = J @ T(J, 1, 2)
    Jp = T(np.linalg.solve(JJt, J), 1, 2)
    N = np.eye(J.shape[2]) - Jp @ J
    dJp = -Jp @ dJ @ Jp + N @ T(np.linalg.solve(JJt, dJ), 1, 2)
    dN = -(dJp @ J + Jp @ dJ)
    mv = np.einsum
    return (
        mv("nij,nj->ni", dJp, b)
        + mv("nij,nj->ni", Jp, db)
        + mv("nij,nj->ni", dN, z)
        + mv("nij,nj->ni", N, dz)
    )


class Motion(NamedTuple):
    """The rate law and its derivative at N samples.

    Attributes:
        dq: Joint rates [rad/s], shape (N, nv).
        ddq: Joint accelerations [rad/s^2], shape (N, nv).
        damped: Samples where the rate law was damped, shape (N,).
        error: Position error |x - x_ref| [m] on the task's position rows, shape (N,).
    """

    dq: np.ndarray
    ddq: np.ndarray
    damped: np.ndarray
    error: np.ndarray


def square_position(arm: Arm, task: Task) -> bool:
    """True for a square position task (as many position rows as joints) on joints the batch
    kinematics support: the rate law's batch evaluation, and the exact-IK polish of
    :func:`hydromanip.physics.trajectory.track`, serve it."""
    rows = task.rows
    return len(rows) == arm.model.nv and max(rows) < 3 and chain_of(arm) is not None


def _batch_chain(arm: Arm, task: Task) -> Chain | None:
    """The batch kinematics' chain where it evaluates the rate law (a square position task on
    supported joints), else None (Pinocchio, sample by sample)."""
    rows = task.rows
    return chain_of(arm) if len(rows) == arm.model.nv and max(rows) < 3 else None


class RateLaw:
    """The rate law of ``task`` with feedback gain ``gain`` [1/s] (see the module docstring).

    Args:
        arm: The arm.
        task: The task space.
        gain: Feedback gain k [1/s] that pulls integration drift back onto the path.
    """

    def __init__(self, arm: Arm, task: Task, gain: float) -> None:
        self.arm, self.task, self.gain = arm, task, gain
        self.rows, self.w, self._task_rows = _rows(task), task.weights, task.rows
        model = arm.model
        redundant = len(task.rows) < model.nv
        ranges = joint_ranges(arm)
        self.finite = ranges.finite if redundant and model.nq == model.nv else None
        self.mid = ranges.mid
        self.chain = _batch_chain(arm, task)
        self.ee = EndEffector(arm)

    def rates(self, Q: np.ndarray, ref: Reference) -> np.ndarray:
        """dq [rad/s] (N, nv) at the configurations ``Q`` (N, nq) and the reference ``ref``,
        evaluated by Pinocchio (the cheapest for the one sample of an RK4 stage)."""
        kin = self._pinocchio_kinematics(Q)
        return apply_inverse(damped_inverse(kin.J), self._rhs(kin, ref), self._posture(Q))

    def motion(self, Q: np.ndarray, ref: Reference) -> Motion:
        """dq, ddq, the damped samples and the position error at every sample of ``Q``,
        chunk by chunk into arrays made once (no list of parts to join)."""
        n, nv = Q.shape[0], self.arm.model.nv
        out = Motion(np.empty((n, nv)), np.empty((n, nv)), np.empty(n, bool), np.empty(n))
        for sl in chunks(n, CHUNK):
            for whole, part in zip(out, self._motion(Q[sl], ref.at(sl)), strict=True):
                whole[sl] = part
        return out

    def _motion(self, Q: np.ndarray, ref: Reference) -> Motion:
        kin = self._kinematics(Q)
        b, z = self._rhs(kin, ref), self._posture(Q)
        solve = _Solver(kin.J)
        dq = solve(b, z)
        dJdq, dJ = self._bias(kin, Q, dq)
        w, k = self.w, self.gain
        db = w * ref.a + k * (w * ref.v - np.einsum("nij,nj->ni", kin.J, dq))
        dz = None if self.finite is None else -POSTURE_GAIN * np.where(self.finite, dq, 0.0)
        ddq = solve(db - dJdq, dz)
        if z is not None and dz is not None and dJ is not None:  # redundant: exact where undamped
            u = ~solve.damped
            ddq[u] = _redundant_derivative(kin.J[u], dJ[u], b[u], db[u], z[u], dz[u])
        error = np.linalg.norm(kin.x[:, self.rows.pos] - ref.x, axis=1)
        return Motion(dq, ddq, solve.damped, error)

    def _posture(self, Q: np.ndarray) -> np.ndarray | None:
        """The null-space preference z = k_p (q_mid - q) of a redundant arm (None: none)."""
        if self.finite is None:
            return None
        return POSTURE_GAIN * np.where(self.finite, self.mid - Q, 0.0)

    def _rhs(self, kin: TaskKinematics, ref: Reference) -> np.ndarray:
        """b = W (v_ref + k e) at each sample."""
        rows, k = self.rows, self.gain
        if not rows.oriented:  # position rows only: lin is every row, in the task's order
            return self.w * (ref.v + k * (ref.x - kin.x[:, rows.pos]))
        b = np.empty(ref.v.shape)
        b[:, rows.lin] = ref.v[:, rows.lin] + k * (ref.x - kin.x[:, rows.pos])
        assert ref.R is not None and kin.R is not None  # an oriented task has both
        log = np.array([pin.log3(Rr @ R.T) for Rr, R in zip(ref.R, kin.R, strict=True)])
        b[:, rows.ang] = ref.v[:, rows.ang] + k * log[:, rows.rot]
        return b * self.w

    def _kinematics(self, Q: np.ndarray) -> TaskKinematics:
        """x, R and J at ``Q``: the batch kinematics where they serve, else Pinocchio."""
        if self.chain is None:
            return self._pinocchio_kinematics(Q)
        chain, model, fid = self.chain, self.arm.model, self.arm.robot.ee_id
        n, pos = len(Q), self._task_rows  # position rows only here
        poses = chain.poses(np.ascontiguousarray(Q.T))
        xs = chain.frame_position(poses, fid)
        cols = chain.point_jacobian(poses, model.frames[fid].parentJoint, xs)
        J = np.zeros((n, len(pos), model.nv))
        for c, col in cols.items():
            for i, r in enumerate(pos):
                J[:, i, c] = as_array(col[r], n)
        x = np.stack([as_array(xs[r], n) for r in range(3)], axis=1)
        return TaskKinematics(x, None, J, poses)

    def _pinocchio_kinematics(self, Q: np.ndarray) -> TaskKinematics:
        rows, rotation = self.rows.jacobian, self.rows.oriented
        N = len(Q)
        x, J = np.empty((N, 3)), np.empty((N, len(self.w), self.arm.model.nv))
        R = np.empty((N, 3, 3)) if rotation else None
        for k in range(N):
            x[k], Rk, J6 = self.ee(Q[k], rotation)
            J[k] = J6[rows]
            if R is not None:
                R[k] = Rk
        return TaskKinematics(x, R, J * self.w[:, None], None)

    def _bias(
        self, kin: TaskKinematics, Q: np.ndarray, dQ: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """(dJ dq (N, m), dJ (N, m, nv) or None where only dJ dq is evaluated)."""
        model, fid = self.arm.model, self.arm.robot.ee_id
        if kin.poses is not None and self.chain is not None:  # the batch kinematics' poses
            joint = model.frames[fid].parentJoint
            pos = [as_array(kin.x[:, r], len(Q)) for r in range(3)]
            bias = point_bias_acceleration(self.chain, kin.poses, joint, pos, list(dQ.T))
            return np.stack([as_array(bias[r], len(Q)) for r in self._task_rows], axis=1), None
        data, rows = self.arm.data, self.rows.jacobian
        dJ = np.empty(kin.J.shape)
        for k in range(len(Q)):
            pin.computeJointJacobiansTimeVariation(model, data, Q[k], dQ[k])
            dJ[k] = pin.getFrameJacobianTimeVariation(model, data, fid, _LWA)[rows]
        dJ *= self.w[:, None]
        return np.einsum("nij,nj->ni", dJ, dQ), dJ
