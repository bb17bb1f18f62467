"""The joint motion that follows a task path (:mod:`hydromanip.physics.paths`: the circle, a
waypoint spline) by resolved-rate IK with RK4."""

from __future__ import annotations

import contextlib
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hydromanip._chunks import chunks
from hydromanip.errors import ConfigError, TrajectoryError
from hydromanip.model.arm import Arm
from hydromanip.physics.batch import as_array, point_bias_acceleration
from hydromanip.physics.ik import solve_position
from hydromanip.physics.kinematics import _LWA, chain_of
from hydromanip.physics.paths import Circle, Path, _positive

__all__ = ["Circle", "JointTrajectory", "Path", "Task", "check_reachable", "track"]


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

    def __post_init__(self):
        _positive(self.length_scale, "length_scale", "[m]")
        if len(set(self.rows)) != len(self.rows):
            raise ConfigError(f"task axes {self.axes!r} repeat an axis", params=("task_axes",))

    @property
    def rows(self) -> tuple[int, ...]:
        """Rows of the LOCAL_WORLD_ALIGNED 6D frame Jacobian, in the order given."""
        from hydromanip.physics.kinematics import task_rows

        return task_rows(self.axes)

    @property
    def weights(self) -> np.ndarray:
        """Row scale: 1 for linear rows, length_scale for angular rows."""
        return np.array([1.0 if r < 3 else self.length_scale for r in self.rows])


@dataclass(frozen=True)
class JointTrajectory:
    """Joint motion along the path.

    Attributes:
        t: Sample times [s], shape (N,).
        q: Joint positions [rad], shape (N, nq).
        dq: Joint velocities [rad/s], shape (N, nv).
        ddq: Joint accelerations [rad/s^2], shape (N, nv), analytic (not finite differences).
        x_ref: Reference position [m], shape (N, 3).
        dx_ref: Reference velocity [m/s], shape (N, 3).
        task: The task space followed.
        damped: Samples where the rate solve was damped near a singularity, shape (N,).
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    x_ref: np.ndarray
    dx_ref: np.ndarray
    task: Task = Task()
    damped: np.ndarray | None = None


#: Below this ratio of the last pivot of J's LU factorisation to the first (a cheap estimate of
#: sigma_min / sigma_max: exact for a triangular J, within a few x otherwise) the rate solve
#: switches from LU to damped least squares.
_DAMP_BELOW = 1e-4
#: Largest damping lambda of the damped least squares, relative to the largest singular value.
_DAMPING = 1e-3
#: Null-space posture gain [1/s] of a redundant arm (pulls joints toward mid-range).
_POSTURE_GAIN = 5.0

#: Unrecorded laps at most, and the change of q over a lap [rad] that ends them.
_WARMUP_LAPS, _PERIODIC_TOL = 30, 1e-10


def _well_conditioned(first, last):
    """Where the first and last pivots of a partial-pivoting LU of J (LAPACK getrf's, or
    :func:`_lu_pivots`) pass the rate solver's test: the last above _DAMP_BELOW times the
    first."""
    return np.abs(last) > _DAMP_BELOW * np.abs(first)


class _RateSolver:
    """dq from J dq = b: LU (LAPACK gesv) for a well-conditioned square J; otherwise damped
    least squares (the damping grows as the smallest singular value falls, Maciejewski &
    Klein) with, for a redundant arm, a posture term (I - J^+ J) k (q_mid - q) in the null
    space."""

    def __init__(self, arm: Arm, redundant: bool):
        from scipy.linalg.lapack import dgesv

        self._gesv = dgesv
        finite, self.mid, _ = _limits(arm)
        self.finite = finite if redundant and arm.model.nq == arm.model.nv else None
        self.damped = False

    def posture(self, q: np.ndarray) -> np.ndarray | None:
        """The null-space preference k (q_mid - q) of a redundant arm (None: no preference)."""
        if self.finite is None:
            return None
        return _POSTURE_GAIN * np.where(self.finite, self.mid - q, 0.0)

    def __call__(self, J: np.ndarray, b: np.ndarray, z: np.ndarray | None = None) -> np.ndarray:
        """Solve J dq = b; for m < n add the projection of ``z`` on the null space of J."""
        m, n = J.shape
        if m == n:
            lu, _, x, info = self._gesv(J, b)
            if info == 0 and _well_conditioned(lu[0, 0], lu[-1, -1]):
                self.damped = False
                return x
        U, s, Vt = np.linalg.svd(J, full_matrices=False)
        self.damped = bool(m == n or s[-1] < _DAMP_BELOW * max(s[0], 1e-300))
        lam2 = (_DAMPING * s[0]) ** 2 if self.damped else 0.0
        dq = Vt.T @ ((s / (s**2 + lam2)) * (U.T @ b))
        if m < n and z is not None:
            dq += z - Vt.T @ (Vt @ z)
        return dq


class _EndEffector:
    """Position [m], rotation and 6D LOCAL_WORLD_ALIGNED Jacobian of the end effector."""

    def __init__(self, arm: Arm):
        self.model, self.data = arm.model, arm.data
        self.fid = arm.robot.ee_id
        self.frame = self.model.frames[self.fid]

    def __call__(self, q: np.ndarray, rotation: bool = True):
        """(x, R, J); R is None unless ``rotation``."""
        J = pin.computeFrameJacobian(self.model, self.data, q, self.fid, _LWA)
        # the frame's placement from its joint's (computed above): one call, no SE3 product
        oMf = pin.updateFramePlacement(self.model, self.data, self.fid)
        return oMf.translation, (oMf.rotation if rotation else None), J


def _reach_error(arm: Arm, x: np.ndarray, q0: np.ndarray, pos: list[int], bounds):
    """Closest approach of the end effector to ``x`` within the joint limits: (distance [m], q)."""
    from scipy.optimize import least_squares  # ~0.1 s to import; most runs never need it

    ee = _EndEffector(arm)
    target = np.asarray(x, float)[pos]
    sol = least_squares(
        lambda q: ee(q)[0][pos] - target,
        q0,
        jac=lambda q: ee(q)[2][pos],
        bounds=bounds,
        xtol=1e-15,
        ftol=1e-15,
        gtol=1e-15,
    )
    return float(np.linalg.norm(sol.fun)), sol.x


def _newton(arm: Arm, x: np.ndarray, q: np.ndarray, pos: list[int], bounds, iterations=8):
    """Gauss-Newton (:func:`hydromanip.physics.ik.solve_position`) from a warm start ``q``:
    (distance [m], q) if it puts the end effector within 1e-12 m of ``x`` inside ``bounds``,
    else None (the caller then runs the bounded least squares). ~20x cheaper than
    least_squares from a nearby start."""
    target = np.asarray(x, float)[pos]
    sol = solve_position(
        arm, target, q, pos, lower=bounds[0], upper=bounds[1], iterations=iterations
    )
    return (sol.distance, sol.q) if sol.converged else None


def _limits(arm: Arm):
    """(finite mask, mid-range (0 where unlimited), bounds for least squares) of the joints."""
    lo, hi = arm.lower, arm.upper
    finite = np.isfinite(lo) & np.isfinite(hi)
    mid = np.where(finite, (np.where(finite, lo, 0.0) + np.where(finite, hi, 0.0)) / 2, 0.0)
    bounds = (np.where(np.isfinite(lo), lo, -np.inf), np.where(np.isfinite(hi), hi, np.inf))
    return finite, mid, bounds


def _closest(arm: Arm, x, rows, limited: bool, seed: int = 0, start=None):
    """(distance [m], q) of the closest approach to ``x``: from ``start`` if given, else from
    mid-range and then seeded random starts, within the joint limits if ``limited``.

    Where the solution is isolated (as many position rows as joints) Gauss-Newton from
    mid-range comes first; bounded least squares (scipy, imported then) where it fails."""
    finite, mid, bounds = _limits(arm)
    if not limited:
        bounds = (np.full_like(mid, -np.inf), np.full_like(mid, np.inf))
    lo, hi = arm.lower, arm.upper
    pos = [r for r in rows if r < 3]
    if start is not None:
        hit = _newton(arm, x, start, pos, bounds)
        return hit if hit is not None else _reach_error(arm, x, start, pos, bounds)
    if len(pos) == arm.model.nv:  # an isolated solution: the one Newton finds from mid-range
        hit = _newton(arm, x, mid, pos, bounds, iterations=50)
        if hit is not None:
            return hit
    rng = np.random.default_rng(seed)
    best = (np.inf, mid)
    for attempt in range(12):
        start = (
            mid
            if attempt == 0
            else rng.uniform(np.where(finite, lo, -np.pi), np.where(finite, hi, np.pi))
        )
        best = min(best, _reach_error(arm, x, start, pos, bounds), key=lambda b: b[0])
        if best[0] < 1e-10:
            break
    return best


def initial_configuration(
    arm: Arm, x: np.ndarray, rows=(0, 1, 2), seed: int = 0, limited: bool = True
) -> np.ndarray:
    """A configuration that puts the end effector at ``x`` [m], inside the joint limits if
    ``limited``.

    Gauss-Newton (where the solution is isolated) or bounded least squares (scipy) from the
    middle of the joint ranges, then bounded least squares from seeded random starts. Raises
    TrajectoryError with the remaining distance if ``x`` cannot be reached.
    """
    if arm.model.nq != arm.model.nv:
        raise ConfigError("joints with nq != nv (continuous joints) need an explicit q0")
    dist, q = _closest(arm, x, rows, limited, seed)
    if dist < 1e-10:
        return q
    where = "reachable within the joint limits" if limited else "the arm can reach"
    raise TrajectoryError(
        f"the path point {np.round(x, 4).tolist()} m is {dist:.4f} m outside the workspace "
        f"{where}; move the centre or reduce the radius",
        params=("center", "radius"),
    )


def _farthest_miss(arm: Arm, x: np.ndarray, rows, limited: bool, stop=None):
    """(worst distance [m], its index, start configuration) over the points ``x``, following
    the circle by warm starts and falling back to fresh starts where a warm start stalls.
    ``stop(k)`` is called at each point that misses and may raise to end the search early."""
    dist0, q = _closest(arm, x[0], rows, limited)
    q_start, worst = q, (dist0, 0)
    if dist0 > 1e-9 and stop is not None:
        stop(0)
    for k in range(1, len(x)):
        dist, q_k = _closest(arm, x[k], rows, limited, start=q)
        if dist > 1e-9:  # a warm start can stall at a joint limit: try harder before judging
            dist, q_k = _closest(arm, x[k], rows, limited)
            if dist > 1e-9 and stop is not None:
                stop(k)
        q = q_k
        worst = max(worst, (dist, k))
    return worst[0], worst[1], q_start


def check_reachable(arm: Arm, path: Path, rows=(0, 1, 2), points: int = 24) -> np.ndarray:
    """Check that the path's probe points (the circle: ``points`` evenly spaced ones; a
    waypoint path: its waypoints and the midpoints between them) are reachable; return the
    configuration at the start point.

    A path that the arm can reach only beyond its joint limits is followed all the same:
    the run then flags the samples outside the limits as infeasible (and warns about them).

    Raises:
        TrajectoryError: Saying how far a point lies outside the arm's reach (the first one
            found: the search stops there).
    """
    if arm.model.nq != arm.model.nv:
        raise ConfigError("joints with nq != nv (continuous joints) need an explicit q0")
    times = path.probe_times(points)
    x = path.reference(times)[0]

    def beyond_reach(k: int) -> None:
        dist, _ = _closest(arm, x[k], rows, limited=False)
        if dist > 1e-9:
            raise TrajectoryError(
                f"the {path.name} leaves the workspace: its point at t = "
                f"{times[k]:.3f} s ({np.round(x[k], 4).tolist()} m) is "
                f"{dist:.4f} m outside the workspace (the arm's reach, joint limits aside); "
                f"{path.fix}",
                params=path.params,
            )

    dist, _, q_start = _farthest_miss(arm, x, rows, limited=True, stop=beyond_reach)
    if dist <= 1e-9:
        return q_start
    return _farthest_miss(arm, x, rows, limited=False)[2]


def _rate_derivative(arm, fid, q, dq, J, rows, w, b, db, z, dz, solve) -> np.ndarray:
    """Exact time derivative of dq = J^+ b + (I - J^+ J) z for a full-row-rank J.

    With dJ from Pinocchio: d(J^+) = -J^+ dJ J^+ + (I - J^+ J) dJ^T (J J^T)^-1, and
    ddq = d(J^+) b + J^+ db + dN z + N dz, dN = -(d(J^+) J + J^+ dJ). For a square J this is
    J^-1 (db - dJ dq). At damped (near-singular) samples the undamped formula's solve is damped.
    """
    model, data = arm.model, arm.data
    pin.computeJointJacobiansTimeVariation(model, data, q, dq)
    dJ = pin.getFrameJacobianTimeVariation(model, data, fid, _LWA)[rows] * w[:, None]
    m, n = J.shape
    if m == n or z is None or solve.damped:
        return solve(J, db - dJ @ dq, dz)
    JJt = J @ J.T
    Jp = np.linalg.solve(JJt, J).T
    N = np.eye(n) - Jp @ J
    dJp = -Jp @ dJ @ Jp + N @ np.linalg.solve(JJt, dJ).T
    dN = -(dJp @ J + Jp @ dJ)
    return dJp @ b + Jp @ db + dN @ z + N @ dz


def _pose_newton(arm: Arm, ee, x_ref, R_ref, rows: list[int], q: np.ndarray, iterations=50):
    """Gauss-Newton from ``q`` on the pose error (x_ref - x, log3(R_ref R^T)) on ``rows``
    (least-norm steps for a redundant arm): (q, sigma_min of the task Jacobian there), or None
    if it does not converge to 1e-12."""
    for _ in range(iterations):
        x, R, J6 = ee(q)
        e = np.concatenate([x_ref - x, pin.log3(R_ref @ R.T)])[rows]
        if np.abs(e).max() < 1e-12:
            return q, np.linalg.svd(J6[rows], compute_uv=False)[-1]
        q = pin.integrate(arm.model, q, np.linalg.lstsq(J6[rows], e, rcond=None)[0])
    return None


def _pose_starts(arm: Arm, path: Path, task: Task, q: np.ndarray, seeds: int = 200):
    """The start configurations that put the end effector at the path's first position and
    orientation on the task's rows, inside the joint limits: the distinct solutions Newton
    finds from ``q`` (the position's IK), mid-range and seeded random starts (the 8 branches
    of a 6-joint arm need ~200 to be found: ~0.3 s), farthest from a singularity first (the
    largest smallest singular value of the task Jacobian), at most _POSE_TRIES of them."""
    ee, rows = _EndEffector(arm), list(task.rows)
    x_ref, R_ref = path.reference(0.0)[0][0], path.orientation(0.0)[0][0]
    finite, mid, _ = _limits(arm)
    rng = np.random.default_rng(0)
    box = (np.where(finite, arm.lower, -np.pi), np.where(finite, arm.upper, np.pi))
    starts = [q, mid] + [rng.uniform(*box) for _ in range(seeds)]
    found = [_pose_newton(arm, ee, x_ref, R_ref, rows, s) for s in starts]
    inside = [f for f in found if f is not None and _inside(arm, f[0])]
    if not inside:
        raise TrajectoryError(
            f"the {path.name}'s first pose (position and orientation) is not reachable within "
            f"the joint limits on the task axes {task.axes}; {path.fix}",
            params=path.params,
        )
    distinct: list[tuple[np.ndarray, float]] = []
    for q_k, sigma in sorted(inside, key=lambda f: -f[1]):
        if all(np.abs(q_k - d[0]).max() > 1e-6 for d in distinct):
            distinct.append((q_k, sigma))
    return [d[0] for d in distinct[:_POSE_TRIES]]


#: The most start configurations :func:`track` tries for a path with orientations.
_POSE_TRIES = 8


def _track_from_poses(arm: Arm, path: Path, task: Task, gain: float, options: dict):
    """:func:`track` of a path with orientations from the first of :func:`_pose_starts` that
    the arm can follow it from (a start sets the branch of the inverse kinematics; one branch
    may meet a singularity where another does not); the last failure's error if none can."""
    *others, last = _pose_starts(arm, path, task, check_reachable(arm, path, task.rows))
    for q0 in others:
        with contextlib.suppress(TrajectoryError):
            return track(arm, path, task, gain, q0, **options)
    return track(arm, path, task, gain, last, **options)


def _index(idx: list[int] | tuple[int, ...]):
    """A slice for consecutive indices (cheaper to apply than a list), else the list."""
    idx = list(idx)
    if not idx:
        return slice(0, 0)
    if idx == list(range(idx[0], idx[-1] + 1)):
        return slice(idx[0], idx[-1] + 1)
    return idx


def _check_task(arm: Arm, path: Path, task: Task) -> None:
    rows, nv = task.rows, arm.model.nv
    if len(rows) > nv:
        raise TrajectoryError(
            f"the task has {len(rows)} axes ({task.axes}) but the arm has only {nv} joints: it "
            "cannot follow a general path; choose fewer task axes (e.g. xz for a planar arm)",
            params=("task_axes",),
        )
    if path.orientation(0.0) is not None and max(rows) < 3:
        raise ConfigError(
            f"the {path.name} gives orientations but the task ({task.axes}) has no orientation "
            "axes; add rx, ry, rz (e.g. xyzrxryrz) or leave the orientation out",
            params=("task_axes",),
        )
    pos = {r for r in rows if r < 3}
    if not pos:
        raise ConfigError(
            f"the task needs at least one position axis (x, y or z) for the {path.name}",
            params=("task_axes",),
        )
    if isinstance(path, Circle):
        e1, e2 = path.basis()
        moves = [abs(e1[r]) > 1e-12 or abs(e2[r]) > 1e-12 for r in range(3)]
    else:
        x = path.reference(path.times())[0]
        moves = list(np.ptp(x, axis=0) > 1e-12 * max(1.0, float(np.abs(x).max())))
    for r in sorted({0, 1, 2} - pos):
        if moves[r] and isinstance(path, Circle):
            raise ConfigError(
                f"the circle moves along {'xyz'[r]}, which is not a task axis ({task.axes}); "
                "tilt it with the normal or add the axis to the task axes",
                params=("normal", "task_axes"),
            )
        if moves[r]:
            raise ConfigError(
                f"the path moves along {'xyz'[r]}, which is not a task axis ({task.axes}); "
                "keep that coordinate constant or add the axis to the task axes",
                params=("path", "task_axes"),
            )


#: RK4's stability limit h lambda on the negative real axis: steps h > 2.785 / k of the
#: feedback gain k diverge.
_RK4_STABLE = 2.785
#: Largest internal RK4 step [s]: the paper's 2 ms (the default circle's sample interval) ...
_MAX_STEP = 2e-3
#: ... and no fewer steps per lap than the default circle has (4 s / 2 ms).
_MIN_STEPS_PER_LAP = 2000


def _vector_space(arm: Arm) -> bool:
    """True if q is a plain vector: every joint 1-DOF revolute or prismatic (nq == nv and a
    joint type :mod:`hydromanip.physics.batch` knows), so that q interpolates like a vector."""
    return arm.model.nq == arm.model.nv and chain_of(arm) is not None


def samples_per_step(arm: Arm, path: Path) -> int:
    """Samples per internal RK4 step of :func:`track`: the most whose step is no longer than
    min(2 ms, period / 2000), at least 1 (always 1 where q is not a plain vector)."""
    if not _vector_space(arm):
        return 1
    return max(1, math.floor(_longest_step(path) * path.rate * (1 + 1e-12)))


def _longest_step(path: Path) -> float:
    """H_max = min(2 ms, period / 2000) [s], the longest RK4 step of the step rule."""
    return min(_MAX_STEP, path.period / _MIN_STEPS_PER_LAP)


def _step_nodes(n_lap: int, per_step: int) -> np.ndarray:
    """Sample indices 0 = k_0 < k_1 < ... < k_M = n_lap of the step ends in a lap:
    M = ceil(n_lap / per_step) steps of floor or ceil(n_lap / M) <= per_step samples."""
    M = -(-n_lap // per_step)
    return (np.arange(M + 1) * n_lap + M // 2) // M


def _hermite(nodes: np.ndarray, Qn: np.ndarray, dQn: np.ndarray, rate: float, n: int):
    """q at the samples 0 .. n - 1 from q and dq at the step ends (``Qn``, ``dQn``; ``nodes``:
    the step ends of the whole run, increasing, in units of the sample interval, not
    necessarily whole), by the cubic Hermite interpolant of each step (exact at the step
    ends)."""
    k = np.arange(n)
    seg = np.clip(np.searchsorted(nodes, k, side="right") - 1, 0, len(nodes) - 2)
    length = nodes[seg + 1] - nodes[seg]
    th = ((k - nodes[seg]) / length)[:, None]
    H = (length / rate)[:, None]
    h00, h10 = (1 + 2 * th) * (1 - th) ** 2, th * (1 - th) ** 2 * H
    h01, h11 = th**2 * (3 - 2 * th), th**2 * (th - 1) * H
    return h00 * Qn[seg] + h10 * dQn[seg] + h01 * Qn[seg + 1] + h11 * dQn[seg + 1]


#: Samples per chunk of the batched rate law (the working set stays in cache).
_CHUNK = 16384


def _lu_pivots(J: np.ndarray) -> np.ndarray:
    """The pivots u_11 .. u_nn (m, n) of the partial-pivoting LU of each J (m, n, n), the
    elimination of LAPACK getf2 (each column's pivot the first entry of largest magnitude, a
    zero pivot left in place) on all m at once, the batch on the last axis. scipy's
    ``lu_factor`` gives the same pivots but loops over the batch in Python (~14 us a matrix,
    against ~0.5 here)."""
    A = np.array(np.moveaxis(J, 0, -1), dtype=float)  # (n, n, m)
    n = A.shape[0]
    for k in range(n):
        p = k + np.argmax(np.abs(A[k:, k]), axis=0)
        for r in range(k + 1, n):  # swap rows k and r where r is the pivot row
            swap, row_k = p == r, A[k].copy()
            A[k] = np.where(swap, A[r], row_k)
            A[r] = np.where(swap, row_k, A[r])
        piv = A[k, k]
        scale = np.where(piv != 0, A[k + 1 :, k] / np.where(piv != 0, piv, 1.0), 0.0)
        A[k + 1 :, k + 1 :] -= scale[:, None] * A[k, None, k + 1 :]
    return np.stack([A[k, k] for k in range(n)], axis=1)


def _rates_batch(arm, chain, Q, rows, gain, x_ref, c_ref, vel_ref, acc_ref, dQ, ddQ, err):
    """The rate law and its derivative at all samples at once, for a square position task:
    dq = J^-1 (c - k x) (c = dx_ref + k x_ref), ddq = J^-1 (ddx_ref + k (dx_ref - J dq) - dJ dq),
    x, J and dJ dq from :mod:`hydromanip.physics.batch`, the conditioning test on the LU
    pivots (:func:`_lu_pivots`: the per-step solver's, LAPACK's), the solves by numpy's batched
    LAPACK gesv. Fills
    ``err`` everywhere and ``dQ``, ``ddQ`` where J passes the test; returns that mask (the
    rest need the damped solve)."""
    model, fid = arm.model, arm.robot.ee_id
    joint, nv = model.frames[fid].parentJoint, model.nv
    ok = np.zeros(len(Q), dtype=bool)
    for sl in chunks(len(Q), _CHUNK):
        n = sl.stop - sl.start
        poses = chain.poses(np.ascontiguousarray(Q[sl].T))
        xs = chain.frame_position(poses, fid)
        cols = chain.point_jacobian(poses, joint, xs)
        J = np.zeros((n, len(rows), nv))
        for c, col in cols.items():
            for i, r in enumerate(rows):
                J[:, i, c] = as_array(col[r], n)
        x = np.stack([as_array(xs[r], n) for r in rows], axis=1)
        err[sl] = np.linalg.norm(x - x_ref[sl], axis=1)
        piv = _lu_pivots(J)
        good = ok[sl] = _well_conditioned(piv[:, 0], piv[:, -1])
        Jg = J[good]
        dq = np.zeros((n, nv))
        dq[good] = np.linalg.solve(Jg, (c_ref[sl] - gain * x)[good][..., None])[..., 0]
        bias = point_bias_acceleration(chain, poses, joint, xs, list(dq.T))
        bias = np.stack([as_array(bias[r], n) for r in rows], axis=1)
        Jdq = (J @ dq[..., None])[..., 0]
        db = acc_ref[sl] + gain * (vel_ref[sl] - Jdq) - bias
        dQ[sl][good] = dq[good]
        ddQ[sl][good] = np.linalg.solve(Jg, db[good][..., None])[..., 0]
    return ok


def _first_singular(arm: Arm, Q: np.ndarray, task: Task, damped: np.ndarray) -> int | None:
    """The first sample where the rate solve was damped or the task Jacobian's singular values
    have sigma_min < _DAMP_BELOW sigma_max (the LU pivot test misses a J whose first column
    vanishes), or None."""
    from hydromanip.physics.kinematics import evaluate

    s = np.linalg.svd(evaluate(arm, Q, task.rows).J * task.weights[:, None], compute_uv=False)
    bad = damped | (s[:, -1] < _DAMP_BELOW * s[:, 0])
    return int(np.argmax(bad)) if bad.any() else None


#: The seed of the exact inverse kinematics: RK4 steps no longer than 1 / gain (h k <= 1, well
#: inside RK4's stability interval h k < 2.78 of the feedback's decay) nor than the spacing of
#: this many probe points of the path (the circle: period / 64; a waypoint path: half its
#: shortest waypoint interval).
_SEED_PROBES = 64
#: Newton on every sample: iterations at most, the distance [m] it iterates to (rounding of
#: x) and the distance every sample must reach for the result to be taken.
_NEWTON_ITERATIONS, _NEWTON_TOL, _NEWTON_ACCEPT = 8, 1e-14, 1e-12
#: Largest change of a joint [rad or m] from its seed: any more and the solution found may
#: lie on another branch of the inverse kinematics (the seed's own error is ~1e-5 rad).
_BRANCH_TOL = 1e-3
#: The largest tracking error |x - x_ref| [m] a run accepts; beyond it the arm cannot follow
#: the path (docs/physics.md §4.2).
TRACKING_TOLERANCE = 1e-3

#: The share of the coarse RK4 pass in the progress of an exact tracking (the IK is the rest).
_SEED_SHARE = 0.1


def _coarse_nodes(path: Path, gain: float) -> np.ndarray:
    """A lap's step ends [sample intervals] of the seed pass of the exact inverse kinematics:
    equal steps no longer than 1 / gain nor than the path's probe spacing (see
    _SEED_PROBES), whatever the sampling rate."""
    times = np.unique(np.append(path.probe_times(_SEED_PROBES), [0.0, path.period]))
    longest = min(1.0 / gain if gain > 0 else math.inf, float(np.diff(times).min()))
    steps = math.ceil(path.period / longest * (1 - 1e-12))
    return np.arange(steps + 1) * (path.samples_per_lap / steps)


def _exact_ik(arm: Arm, seed: np.ndarray, target: np.ndarray, pos: list[int], solved):
    """The inverse kinematics of every sample, x(q) = ``target`` on the position rows ``pos``
    of a square task: batched Gauss-Newton (:func:`hydromanip.physics.ik.solve_position`,
    joint limits aside, as the tracker) from the ``seed`` (the coarse RK4 pass's dense
    output), in chunks. Returns None (the caller then integrates at the fine step) unless
    every sample comes within _NEWTON_ACCEPT of its target and within _BRANCH_TOL of its
    seed (the branch the integration followed). ``solved`` is called with the samples done."""
    free = np.full(arm.model.nv, np.inf)
    Q = np.empty_like(seed)
    for sl in chunks(len(seed), _CHUNK):
        sol = solve_position(
            arm,
            target[sl],
            seed[sl],
            pos,
            lower=-free,
            upper=free,
            iterations=_NEWTON_ITERATIONS,
            tol=_NEWTON_TOL,
        )
        if sol.distance.max() > _NEWTON_ACCEPT or np.abs(sol.q - seed[sl]).max() > _BRANCH_TOL:
            return None
        Q[sl] = sol.q
        solved(sl.stop)
    return Q


def _inside(arm: Arm, Q: np.ndarray) -> bool:
    """True if every configuration of ``Q`` lies within the joint limits."""
    return bool(np.all((arm.lower <= Q) & (arm.upper >= Q)))


class _Progress:
    """The fraction of the tracking done, reported to ``callback`` (or nowhere), never less than
    already reported: a phase reports its part ``[start, end)`` of the whole."""

    def __init__(self, callback: Callable[[float], None] | None):
        self._callback, self._done = callback, 0.0

    def phase(self, start: float, end: float, total: int):
        """A function of the steps done (out of ``total``) of a phase covering [start, end)."""
        return lambda done: self._at(start + (end - start) * min(done / max(total, 1), 1.0))

    def _at(self, fraction: float) -> None:
        if self._callback is not None and fraction > self._done:
            self._done = fraction
            self._callback(fraction)


def track(
    arm: Arm,
    path: Path,
    task: Task | None = None,
    gain: float = 20.0,
    q0: np.ndarray | None = None,
    *,
    per_step: int | None = None,
    polish: bool = True,
    progress: Callable[[float], None] | None = None,
) -> JointTrajectory:
    """Follow ``path`` (a :class:`hydromanip.physics.paths.Path`: the circle, a waypoint
    spline) by resolved-rate IK, dq = J^+ (dx_ref + k e), integrated with RK4.

    e is the position error x_ref - x on the position rows and, on angular rows, the
    orientation error log3(R_0 R^T) against the start orientation R_0 (held constant).
    Accelerations are the analytic derivative of the rate law,
    ddq = J^+ (ddx_ref + k (dx_ref - J dq) - dJ dq) (exact for a square J; for a redundant arm
    the null-space part is the posture term's -k_p N dq).

    Step and dense output: RK4 steps over whole numbers of samples, the most whose step is no
    longer than H_max = min(2 ms, period / 2000) (:func:`samples_per_step`), and never shorter
    than the sample interval: at <= 500 Hz on a 4 s lap (the default) every sample is a step,
    as in the paper. q between the step ends is the cubic Hermite interpolant of q and dq
    there (dq at a step start is RK4's first stage, at no cost), as scipy's solve_ivp dense
    output does; dq and ddq at every sample are then the rate law and its derivative at that
    q. Both errors are O(H^4). RK4's global error dominates: on the paper's arm it is
    1.5e-11 m (5e-11 rad) at 2 ms on the default circle, and measured to scale as
    (H / period)^4 x period^2, so the rule keeps it at or below that level on any circle; the
    interpolant adds at most H^4/384 max|q''''| (< 1e-13 rad at 2 ms). Joints whose q is not
    a plain vector (continuous joints) step at every sample.

    Where the task is square and position only and the joints are batch-supported, x, J, dq,
    dJ dq (closed form, :func:`hydromanip.physics.batch.point_bias_acceleration`) and ddq of all
    samples are evaluated at once; samples that fail the LU conditioning test of
    :class:`_RateSolver`, redundant arms and orientation rows take the per-sample path, with
    dJ from Pinocchio.

    Args:
        arm: The arm.
        path: The path (a circle, a waypoint spline).
        task: The task space (default: position x, y, z).
        gain: Feedback gain k [1/s] that pulls integration drift back onto the path.
        q0: Start configuration; default :func:`initial_configuration` of the first point.
        per_step: Samples per RK4 step (default :func:`samples_per_step`; 1: a step per
            sample, as before dense output); always 1 where q is not a plain vector.
        polish: Where the task is square and position only, solve the exact inverse
            kinematics of every sample from the coarse RK4 pass (False: the fine RK4 result).
        progress: Called with the fraction of the tracking done, in [0, 1], increasing (e.g.
            to move a progress bar); None: not reported.

    Raises:
        TrajectoryError: The path leaves the reachable workspace (says how far), the task
            has more axes than the arm has joints, or (``path.stop_at_singular``) the rate
            solve was damped near a singularity.
    """
    task = task or Task()
    _check_task(arm, path, task)
    if q0 is None and max(task.rows) >= 3 and path.orientation(0.0) is not None:
        options = {"per_step": per_step, "polish": polish, "progress": progress}
        return _track_from_poses(arm, path, task, gain, options)
    model = arm.model
    rows, w = _index(task.rows), task.weights
    lin = [i for i, r in enumerate(task.rows) if r < 3]
    ang = [i for i, r in enumerate(task.rows) if r >= 3]
    m = len(task.rows)
    ang_rows_list = [r - 3 for r in task.rows if r >= 3]
    pos_rows = _index([r for r in task.rows if r < 3])
    ang_rows = _index([r - 3 for r in task.rows if r >= 3])
    lin, ang = _index(lin), _index(ang)
    t = path.times()
    N, n_lap = len(t), path.samples_per_lap
    if per_step is None or not _vector_space(arm):
        per_step = samples_per_step(arm, path)
    fine_nodes = _step_nodes(n_lap, max(1, int(per_step))).astype(float)
    redundant = m < model.nv
    ee, solve = _EndEffector(arm), _RateSolver(arm, redundant)
    chain = chain_of(arm)
    square_position = chain is not None and not redundant and max(task.rows) < 3
    exact = polish and square_position and _vector_space(arm)
    start_only = False
    report = _Progress(progress)
    if q0 is None and exact:
        # the start's inverse kinematics only: the rest of the path is checked on the exact
        # solution (inside the joint limits everywhere: what check_reachable would find)
        dist, q_start = _closest(arm, path.reference(0.0)[0][0], task.rows, limited=True)
        if dist < 1e-9:
            q0, start_only = q_start, True
    if q0 is None:
        q0 = check_reachable(arm, path, task.rows)
    q0 = np.asarray(q0, float)
    has_ang = len(ang_rows_list) > 0
    oriented = has_ang and path.orientation(0.0) is not None
    R0 = ee(q0)[1].copy()
    # The reference at every sample and the one after the last, once.
    t_full = np.arange(N + 1) / path.rate
    full = path.reference(t_full)
    rot_full = path.orientation(t_full) if oriented else None
    p = sum(r < 3 for r in task.rows)  # position rows, first in the feedforward

    def feed(ref, rot=None):
        """dx_ref + k x_ref on the position rows: the part of the rate law's right-hand side
        known before x; with a prescribed orientation, omega_ref and R_ref (flattened) after
        it."""
        c = ref[1][:, pos_rows] + gain * ref[0][:, pos_rows]
        if rot is None:
            return c
        return np.concatenate([c, rot[1], rot[0].reshape(-1, 9)], axis=1)

    # q + v where q is a plain vector (as fast as pin.integrate, and exact), else integrate
    advance = np.add if _vector_space(arm) else functools.partial(pin.integrate, model)

    def rhs(x, R, c):
        """Right-hand side b of J dq = b, feedforward plus feedback (c - k x on the position
        rows, c from feed()), weighted rows."""
        if not has_ang:
            return c - gain * x[pos_rows]
        b = np.empty(m)
        b[lin] = c[:p] - gain * x[pos_rows]
        if oriented:  # omega_ref + k log3(R_ref R^T)
            b[ang] = (c[p : p + 3] + gain * pin.log3(c[p + 3 :].reshape(3, 3) @ R.T))[ang_rows]
        else:
            b[ang] = gain * pin.log3(R0 @ R.T)[ang_rows]
        return b * w

    def f(c, qk):
        x, R, J6 = ee(qk, has_ang)
        J = J6[rows] * w[:, None] if has_ang else J6[rows]
        return solve(J, rhs(x, R, c), solve.posture(qk) if redundant else None)

    def integrate(lap_nodes: np.ndarray, laps: int = path.laps, span=(0.0, 1.0)) -> np.ndarray:
        """q at every sample of ``laps`` laps: RK4 steps between ``lap_nodes`` (a lap's step
        ends, in sample intervals), the cubic Hermite dense output between them; reported as
        the ``span`` of the whole tracking's progress."""
        M, tn = len(lap_nodes) - 1, lap_nodes / path.rate
        tm = (tn[:-1] + tn[1:]) / 2  # the feedforward at the step ends and midpoints
        cn = feed(path.reference(tn), path.orientation(tn) if oriented else None)
        cm = feed(path.reference(tm), path.orientation(tm) if oriented else None)
        H = np.diff(tn)

        def step(j, q):
            """(q after step j of a lap, dq at its start)."""
            h = H[j]
            k1 = f(cn[j], q)
            k2 = f(cm[j], advance(q, (h / 2) * k1))
            k3 = f(cm[j], advance(q, (h / 2) * k2))
            k4 = f(cn[j + 1], advance(q, h * k3))
            return advance(q, (h / 6) * (k1 + k4 + 2 * (k2 + k3))), k1

        q = q0
        if redundant:
            # A redundant arm's null-space posture settles over unrecorded laps (until a lap
            # changes q by less than _PERIODIC_TOL, at most _WARMUP_LAPS), so the recorded
            # laps are periodic and the net mechanical work over them vanishes.
            middle = (span[0] + span[1]) / 2
            settled = report.phase(span[0], middle, _WARMUP_LAPS)
            for k in range(_WARMUP_LAPS):
                start = q
                for j in range(M):
                    q = step(j, q)[0]
                settled(k + 1)
                if np.max(np.abs(q - start)) < _PERIODIC_TOL:
                    break
            span = (middle, span[1])
        Qn, dQn = np.empty((laps * M + 1, model.nq)), np.empty((laps * M + 1, model.nv))
        recorded = report.phase(*span, laps * M)
        for lap in range(laps):
            for j in range(M):
                Qn[lap * M + j] = q
                q, dQn[lap * M + j] = step(j, q)
                recorded(lap * M + j + 1)
        Qn[-1], dQn[-1] = q, f(cn[M], q)
        if np.array_equal(lap_nodes, np.arange(n_lap + 1)):
            return Qn[:-1]
        nodes = (np.arange(laps)[:, None] * n_lap + lap_nodes[:-1]).ravel()
        return _hermite(np.append(nodes, laps * n_lap), Qn, dQn, path.rate, laps * n_lap)

    x_ref, dx_ref, ddx_ref = full[0][:N], full[1][:N], full[2][:N]
    Q = None
    if exact:
        # seeds from a coarse RK4 pass (one lap of a periodic path: the laps repeat it)
        pos = list(task.rows)
        laps = 1 if path.periodic else path.laps
        seed = integrate(_coarse_nodes(path, gain), laps, span=(0.0, _SEED_SHARE))
        seed = np.tile(seed, (path.laps // laps, 1))[:N]
        solved = report.phase(_SEED_SHARE, 1.0, N)
        Q = _exact_ik(arm, seed, x_ref[:, pos], pos, solved)
        if start_only and (Q is None or not _inside(arm, Q)):
            Q, q0 = None, check_reachable(arm, path, task.rows)  # its start and its messages
    if Q is None:
        Q = integrate(fine_nodes, span=(_SEED_SHARE, 1.0) if exact else (0.0, 1.0))
    dQ, ddQ = np.empty((N, model.nv)), np.empty((N, model.nv))
    err, damped = np.empty(N), np.zeros(N, dtype=bool)
    vel_ref, acc_ref = np.zeros((N, m)), np.zeros((N, m))
    vel_ref[:, lin], acc_ref[:, lin] = dx_ref[:, pos_rows], ddx_ref[:, pos_rows]
    if oriented:
        vel_ref[:, ang], acc_ref[:, ang] = rot_full[1][:N, ang_rows], rot_full[2][:N, ang_rows]
    c_ref = feed(full, rot_full)
    per_sample = np.ones(N, dtype=bool)
    if square_position:
        pos = list(task.rows)
        per_sample = ~_rates_batch(
            arm, chain, Q, pos, gain, x_ref[:, pos], c_ref, vel_ref, acc_ref, dQ, ddQ, err
        )
    for k in np.flatnonzero(per_sample):
        x, R, J6 = ee(Q[k], has_ang)
        J = J6[rows] * w[:, None]
        err[k] = np.linalg.norm((x - x_ref[k])[pos_rows])
        b = rhs(x, R, c_ref[k])
        z = solve.posture(Q[k])
        dQ[k] = solve(J, b, z)
        damped[k] = solve.damped
        # d/dt of the rate law's right-hand side (exact on linear rows; on angular rows
        # d/dt log3(R_ref R^T) = omega_ref - omega at zero orientation error, omega_ref = 0
        # where the start orientation is held) and of the posture term.
        db = w * acc_ref[k] + gain * (w * vel_ref[k] - J @ dQ[k])
        dz = None if z is None else -_POSTURE_GAIN * np.where(solve.finite, dQ[k], 0.0)
        ddQ[k] = _rate_derivative(arm, ee.fid, Q[k], dQ[k], J, rows, w, b, db, z, dz, solve)
    worst = int(np.argmax(err))
    if err[worst] > TRACKING_TOLERANCE:
        h, h_max = float(np.diff(fine_nodes).max()) / path.rate, _longest_step(path)
        if h * gain > _RK4_STABLE:  # the feedback's decay e^(-k t) is unstable under RK4
            cause = (
                f"the sample interval {h:.3g} s is too long for the RK4 steps: beyond "
                f"{_RK4_STABLE:.3g} / gain = {_RK4_STABLE / gain:.3g} s they diverge"
            )
            fix = f"raise the rate to at least {math.ceil(1 / h_max - 1e-9)} Hz"
            params = ("rate",)
        else:
            cause, fix = "the path crosses a singularity or a joint limit", path.fix
            params = path.params
        raise TrajectoryError(
            f"the arm cannot follow the {path.name}: tracking error {err[worst]:.3g} m at "
            f"t = {t[worst]:.3f} s ({cause}); {fix}",
            params=params,
        )
    k = _first_singular(arm, Q, task, damped) if path.stop_at_singular else None
    if k is not None:
        raise TrajectoryError(
            f"the {path.name} passes through a singular pose of the arm at t = {t[k]:.3f} s "
            f"({np.round(x_ref[k], 4).tolist()} m): the joint rates there are unbounded; "
            f"{path.fix} away from it",
            params=path.params,
        )
    return JointTrajectory(
        t=t, q=Q, dq=dQ, ddq=ddQ, x_ref=x_ref, dx_ref=dx_ref, task=task, damped=damped
    )
