"""The joint motion that follows a task path (:mod:`hydromanip.physics.paths`: the circle, a
waypoint spline): :func:`track`, a short driver over named parts.

- the rate law dq(q, t), ddq(q, t) (:mod:`hydromanip.physics.rate_law`), one formula for one
  sample and for a batch;
- RK4 on it (:class:`_Integrator`), with the cubic Hermite dense output between step ends;
- the exact-IK polish (:func:`_polish`): a coarse RK4 pass seeds batched Gauss-Newton on every
  sample (:func:`hydromanip.physics.ik.solve_position`);
- the failure diagnosis (:func:`_diagnose`).

The inverse kinematics of the start (:func:`check_reachable`, the pose starts of a path with
orientations) are :mod:`hydromanip.physics.ik`'s.
"""

from __future__ import annotations

import contextlib
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from hydromanip._chunks import CHUNK, chunks
from hydromanip.errors import ConfigError, TrajectoryError
from hydromanip.model.arm import Arm, check_one_coordinate_per_joint
from hydromanip.physics.ik import closest, pose_solutions, solve_position, within_limits
from hydromanip.physics.kinematics import EndEffector, chain_of
from hydromanip.physics.paths import Circle, Path
from hydromanip.physics.rate_law import (
    Motion,
    RateLaw,
    Reference,
    Task,
    reference,
    square_position,
)

__all__ = ["Circle", "JointTrajectory", "Path", "Task", "check_reachable", "track"]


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
    task: Task = field(default_factory=Task)
    damped: np.ndarray | None = None


#: Unrecorded laps at most, and the change of q over a lap [rad] that ends them.
_WARMUP_LAPS, _PERIODIC_TOL = 30, 1e-10
#: The most start configurations :func:`track` tries for a path with orientations.
_POSE_TRIES = 8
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


# --- the start: reachability and the inverse kinematics of the first point ------------------


def _farthest_miss(
    arm: Arm,
    x: np.ndarray,
    rows: tuple[int, ...],
    limited: bool,
    stop: Callable[[int], None] | None = None,
) -> tuple[float, np.ndarray]:
    """(worst distance [m], start configuration) over the points ``x``, following them by
    warm starts and falling back to fresh starts where a warm start stalls. ``stop(k)`` is
    called at each point that misses and may raise to end the search early."""
    dist0, q = closest(arm, x[0], rows, limited)
    q_start, worst = q, dist0
    if dist0 > 1e-9 and stop is not None:
        stop(0)
    for k in range(1, len(x)):
        dist, q_k = closest(arm, x[k], rows, limited, start=q)
        if dist > 1e-9:  # a warm start can stall at a joint limit: try harder before judging
            dist, q_k = closest(arm, x[k], rows, limited)
            if dist > 1e-9 and stop is not None:
                stop(k)
        q = q_k
        worst = max(worst, dist)
    return worst, q_start


def check_reachable(
    arm: Arm, path: Path, rows: tuple[int, ...] = (0, 1, 2), points: int = 24
) -> np.ndarray:
    """Check that the path's probe points (the circle: ``points`` evenly spaced ones; a
    waypoint path: its waypoints and the midpoints between them) are reachable; return the
    configuration at the start point.

    A path that the arm can reach only beyond its joint limits is followed all the same:
    the run then flags the samples outside the limits as infeasible (and warns about them).

    Raises:
        TrajectoryError: Saying how far a point lies outside the arm's reach (the first one
            found: the search stops there).
    """
    check_one_coordinate_per_joint(arm, "the start configuration search", "give q0")
    times = path.probe_times(points)
    x = path.reference(times)[0]

    def beyond_reach(k: int) -> None:
        dist = closest(arm, x[k], rows, limited=False).distance
        if dist > 1e-9:
            raise TrajectoryError(
                f"the {path.name} leaves the workspace: its point at t = "
                f"{times[k]:.3f} s ({np.round(x[k], 4).tolist()} m) is "
                f"{dist:.4f} m outside the workspace (the arm's reach, joint limits aside); "
                f"{path.fix}",
                params=path.params,
            )

    dist, q_start = _farthest_miss(arm, x, rows, limited=True, stop=beyond_reach)
    if dist <= 1e-9:
        return q_start
    return _farthest_miss(arm, x, rows, limited=False)[1]


def _start(
    arm: Arm, path: Path, task: Task, q0: np.ndarray | None, exact: bool
) -> tuple[np.ndarray, bool]:
    """(the start configuration, True if only its own inverse kinematics was solved). With
    the exact-IK polish the rest of the path is checked on the exact solution (inside the
    joint limits everywhere: what :func:`check_reachable` would find)."""
    if q0 is not None:
        return np.asarray(q0, float), False
    if exact:
        dist, q_start = closest(arm, path.reference(0.0)[0][0], task.rows, limited=True)
        if dist < 1e-9:
            return q_start, True
    return check_reachable(arm, path, task.rows), False


def _pose_starts(arm: Arm, path: Path, task: Task, q: np.ndarray) -> list[np.ndarray]:
    """The start configurations that put the end effector at the path's first position and
    orientation on the task's rows, inside the joint limits (:func:`ik.pose_solutions` from
    ``q``, the position's IK), farthest from a singularity first, at most _POSE_TRIES."""
    orientation = path.orientation(0.0)
    assert orientation is not None  # the tracker starts poses only for an oriented path
    x_ref, R_ref = path.reference(0.0)[0][0], orientation[0][0]
    found = pose_solutions(arm, x_ref, R_ref, list(task.rows), q)
    if not found:
        raise TrajectoryError(
            f"the {path.name}'s first pose (position and orientation) is not reachable within "
            f"the joint limits on the task axes {task.axes}; {path.fix}",
            params=path.params,
        )
    return found[:_POSE_TRIES]


def _track_from_poses(
    arm: Arm, path: Path, task: Task, gain: float, options: dict[str, Any]
) -> JointTrajectory:
    """:func:`track` of a path with orientations from the first of :func:`_pose_starts` that
    the arm can follow it from (a start sets the branch of the inverse kinematics; one branch
    may meet a singularity where another does not); the last failure's error if none can."""
    *others, last = _pose_starts(arm, path, task, check_reachable(arm, path, task.rows))
    for q0 in others:
        with contextlib.suppress(TrajectoryError):
            return track(arm, path, task, gain, q0, **options)
    return track(arm, path, task, gain, last, **options)


def _check_task(arm: Arm, path: Path, task: Task) -> None:
    """Raise TrajectoryError or ConfigError where ``task`` cannot follow ``path`` on ``arm``."""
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


def _hermite(nodes: np.ndarray, Qn: np.ndarray, dQn: np.ndarray, rate: float, n: int) -> np.ndarray:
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


class _Progress:
    """The fraction of the tracking done, reported to ``callback`` (or nowhere), never less than
    already reported: a phase reports its part ``[start, end)`` of the whole."""

    def __init__(self, callback: Callable[[float], None] | None) -> None:
        self._callback, self._done = callback, 0.0

    def phase(self, start: float, end: float, total: int) -> Callable[[float], None]:
        """A function of the steps done (out of ``total``) of a phase covering [start, end)."""
        return lambda done: self._at(start + (end - start) * min(done / max(total, 1), 1.0))

    def _at(self, fraction: float) -> None:
        if self._callback is not None and fraction > self._done:
            self._done = fraction
            self._callback(fraction)


# --- RK4 on the rate law ---------------------------------------------------------------------


class _Integrator:
    """RK4 of dq = rate law (q, t) over whole laps of the path, with dense output: q between
    the step ends is the cubic Hermite interpolant of q and dq there (:func:`_hermite`; dq at
    a step start is RK4's first stage, at no cost), as scipy's solve_ivp dense output does."""

    def __init__(self, law: RateLaw, path: Path, R0: np.ndarray, report: _Progress) -> None:
        self.law, self.path, self.R0, self.report = law, path, R0, report
        model = law.arm.model
        # q + v where q is a plain vector (as fast as pin.integrate, and exact), else integrate
        self.advance = np.add if _vector_space(law.arm) else functools.partial(pin.integrate, model)
        self.redundant = len(law.task.rows) < model.nv

    def _references(self, times: np.ndarray) -> list[Reference]:
        """The reference at each of ``times``, one sample each."""
        ref = reference(self.path, self.law.task, times, self.R0)
        return [ref.at(slice(j, j + 1)) for j in range(len(times))]

    def _f(self, q: np.ndarray, ref: Reference) -> np.ndarray:
        return self.law.rates(q[None], ref)[0]

    def _step(
        self, q: np.ndarray, h: float, start: Reference, middle: Reference, end: Reference
    ) -> tuple[np.ndarray, np.ndarray]:
        """(q after one RK4 step of ``h`` [s], dq at its start)."""
        f, advance = self._f, self.advance
        k1 = f(q, start)
        k2 = f(advance(q, (h / 2) * k1), middle)
        k3 = f(advance(q, (h / 2) * k2), middle)
        k4 = f(advance(q, h * k3), end)
        return advance(q, (h / 6) * (k1 + k4 + 2 * (k2 + k3))), k1

    def integrate(
        self, q0: np.ndarray, lap_nodes: np.ndarray, laps: int, span: tuple[float, float]
    ) -> np.ndarray:
        """q at every sample of ``laps`` laps from ``q0``: RK4 steps between ``lap_nodes`` (a
        lap's step ends, in sample intervals), reported as the ``span`` of the progress."""
        path, nq, nv = self.path, self.law.arm.model.nq, self.law.arm.model.nv
        M, tn = len(lap_nodes) - 1, lap_nodes / path.rate
        ends, mids = self._references(tn), self._references((tn[:-1] + tn[1:]) / 2)
        H = np.diff(tn)

        def lap(q: np.ndarray, record: int | None = None) -> np.ndarray:
            for j in range(M):
                q_next, dq = self._step(q, H[j], ends[j], mids[j], ends[j + 1])
                if record is not None:
                    Qn[record * M + j], dQn[record * M + j] = q, dq
                    recorded(record * M + j + 1)
                q = q_next
            return q

        q = q0
        if self.redundant:
            # A redundant arm's null-space posture settles over unrecorded laps (until a lap
            # changes q by less than _PERIODIC_TOL, at most _WARMUP_LAPS), so the recorded
            # laps are periodic and the net mechanical work over them vanishes.
            middle = (span[0] + span[1]) / 2
            settled = self.report.phase(span[0], middle, _WARMUP_LAPS)
            for k in range(_WARMUP_LAPS):
                start, q = q, lap(q)
                settled(k + 1)
                if np.max(np.abs(q - start)) < _PERIODIC_TOL:
                    break
            span = (middle, span[1])
        Qn, dQn = np.empty((laps * M + 1, nq)), np.empty((laps * M + 1, nv))
        recorded = self.report.phase(*span, laps * M)
        for k in range(laps):
            q = lap(q, record=k)
        Qn[-1], dQn[-1] = q, self._f(q, ends[M])
        n_lap = path.samples_per_lap
        if np.array_equal(lap_nodes, np.arange(n_lap + 1)):
            return Qn[:-1]
        nodes = (np.arange(laps)[:, None] * n_lap + lap_nodes[:-1]).ravel()
        return _hermite(np.append(nodes, laps * n_lap), Qn, dQn, path.rate, laps * n_lap)


# --- the exact-IK polish -----------------------------------------------------------------------


def _coarse_nodes(path: Path, gain: float) -> np.ndarray:
    """A lap's step ends [sample intervals] of the seed pass of the exact inverse kinematics:
    equal steps no longer than 1 / gain nor than the path's probe spacing (see
    _SEED_PROBES), whatever the sampling rate."""
    times = np.unique(np.append(path.probe_times(_SEED_PROBES), [0.0, path.period]))
    longest = min(1.0 / gain if gain > 0 else math.inf, float(np.diff(times).min()))
    steps = math.ceil(path.period / longest * (1 - 1e-12))
    return np.arange(steps + 1) * (path.samples_per_lap / steps)


def _exact_ik(
    arm: Arm,
    seed: np.ndarray,
    target: np.ndarray,
    pos: list[int],
    solved: Callable[[int], None],
) -> np.ndarray | None:
    """The inverse kinematics of every sample, x(q) = ``target`` on the position rows ``pos``
    of a square task: batched Gauss-Newton (:func:`hydromanip.physics.ik.solve_position`,
    joint limits aside, as the tracker) from the ``seed`` (the coarse RK4 pass's dense
    output), in chunks. Returns None (the caller then integrates at the fine step) unless
    every sample comes within _NEWTON_ACCEPT of its target and within _BRANCH_TOL of its
    seed (the branch the integration followed). ``solved`` is called with the samples done."""
    free = np.full(arm.model.nv, np.inf)
    Q = np.empty_like(seed)
    for sl in chunks(len(seed), CHUNK):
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
        if np.max(sol.distance) > _NEWTON_ACCEPT or np.abs(sol.q - seed[sl]).max() > _BRANCH_TOL:
            return None
        Q[sl] = sol.q
        solved(sl.stop)
    return Q


def _polish(rk4: _Integrator, q0: np.ndarray, ref: Reference, gain: float) -> np.ndarray | None:
    """The exact inverse kinematics of every sample (:func:`_exact_ik`) seeded by a coarse RK4
    pass (:func:`_coarse_nodes`; one lap of a periodic path: the laps repeat it), or None."""
    path, N = rk4.path, len(ref.x)
    laps = 1 if path.periodic else path.laps
    seed = rk4.integrate(q0, _coarse_nodes(path, gain), laps, span=(0.0, _SEED_SHARE))
    seed = np.tile(seed, (path.laps // laps, 1))[:N]
    solved = rk4.report.phase(_SEED_SHARE, 1.0, N)
    return _exact_ik(rk4.law.arm, seed, ref.x, list(rk4.law.task.rows), solved)


def _positions(
    law: RateLaw,
    path: Path,
    t: np.ndarray,
    q0: np.ndarray | None,
    fine_nodes: np.ndarray,
    polish: bool,
    progress: Callable[[float], None] | None,
) -> tuple[np.ndarray, Reference]:
    """(q at every sample time ``t`` [s], the task rows' reference there): the exact inverse
    kinematics seeded by a coarse RK4 pass (:func:`_polish`) where the task is square and
    position only and ``polish`` is set, else, or where that fails, RK4 of ``law`` at
    ``fine_nodes``."""
    arm, task = law.arm, law.task
    # a square position task has a batch chain: q is a plain vector where nq == nv
    exact = polish and square_position(arm, task) and arm.model.nq == arm.model.nv
    q0, start_only = _start(arm, path, task, q0, exact)
    R0 = EndEffector(arm)(q0)[1].copy()
    ref = reference(path, task, t, R0)
    rk4 = _Integrator(law, path, R0, _Progress(progress))
    Q = _polish(rk4, q0, ref, law.gain) if exact else None
    if exact and start_only and (Q is None or not within_limits(arm, Q)):
        Q, q0 = None, check_reachable(arm, path, task.rows)  # its start and its messages
    if Q is None:
        Q = rk4.integrate(q0, fine_nodes, path.laps, (_SEED_SHARE if exact else 0.0, 1.0))
    return Q, ref


# --- the failure diagnosis ---------------------------------------------------------------------


def _diagnose(
    path: Path, gain: float, motion: Motion, t: np.ndarray, x_ref: np.ndarray, h: float
) -> None:
    """Raise TrajectoryError if the tracking error exceeds TRACKING_TOLERANCE anywhere (the
    cause: RK4 steps of ``h`` [s] too long for the gain, else a singularity or a joint limit)
    or, for a ``path.stop_at_singular``, if the rate law was damped anywhere."""
    worst = int(np.argmax(motion.error))
    if motion.error[worst] > TRACKING_TOLERANCE:
        if h * gain > _RK4_STABLE:  # the feedback's decay e^(-k t) is unstable under RK4
            cause = (
                f"the sample interval {h:.3g} s is too long for the RK4 steps: beyond "
                f"{_RK4_STABLE:.3g} / gain = {_RK4_STABLE / gain:.3g} s they diverge"
            )
            fix = f"raise the rate to at least {math.ceil(1 / _longest_step(path) - 1e-9)} Hz"
            params: tuple[str, ...] = ("rate",)
        else:
            cause, fix = "the path crosses a singularity or a joint limit", path.fix
            params = path.params
        raise TrajectoryError(
            f"the arm cannot follow the {path.name}: tracking error "
            f"{motion.error[worst]:.3g} m at t = {t[worst]:.3f} s ({cause}); {fix}",
            params=params,
        )
    if path.stop_at_singular and motion.damped.any():
        k = int(np.argmax(motion.damped))
        raise TrajectoryError(
            f"the {path.name} passes through a singular pose of the arm at t = {t[k]:.3f} s "
            f"({np.round(x_ref[k], 4).tolist()} m): the joint rates there are unbounded; "
            f"{path.fix} away from it",
            params=path.params,
        )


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
    spline) in the ``task`` space: the joint motion q, dq, ddq at every sample.

    What a default run does (a square position task, e.g. the paper's arm on x y z, on joints
    the batch kinematics support, ``polish=True``): q is the exact inverse kinematics of
    every sample, Gauss-Newton seeded by a coarse RK4 pass of the rate law (steps of at most
    1 / gain and period / 64); dq and ddq are the rate law and its derivative at that q, at
    all samples at once. The RK4 integration at the fine step below is the fallback where the
    polish fails (a branch change) and the method for every other task (orientation rows, a
    redundant arm, ``polish=False``).

    The rate law (:mod:`hydromanip.physics.rate_law`) is resolved-rate IK,
    dq = J^+ W (v_ref + k e), damped near a singularity, with a null-space posture term for
    a redundant arm; ddq is its exact time derivative. Fine RK4 steps whole numbers of
    samples, no longer than min(2 ms, period / 2000) (:func:`samples_per_step`; every sample
    at <= 500 Hz on a 4 s lap, as in the paper), q between step ends the cubic Hermite
    interpolant: O(H^4) as RK4's own error (1.5e-11 m at 2 ms on the default circle).

    Args:
        arm: The arm.
        path: The path (a circle, a waypoint spline).
        task: The task space (default: position x, y, z).
        gain: Feedback gain k [1/s] that pulls integration drift back onto the path.
        q0: Start configuration; default: the inverse kinematics of the first point (first
            pose, for a path with orientations).
        per_step: Samples per fine RK4 step (default and where q is no plain vector:
            :func:`samples_per_step`).
        polish: Where the task is square and position only, solve the exact inverse
            kinematics of every sample from the coarse RK4 pass (False: the fine RK4 result).
        progress: Called with the fraction done, in [0, 1], increasing; None: not reported.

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
    if per_step is None or not _vector_space(arm):
        per_step = samples_per_step(arm, path)
    fine_nodes = _step_nodes(path.samples_per_lap, max(1, int(per_step))).astype(float)
    law = RateLaw(arm, task, gain)
    t = path.times()
    Q, ref = _positions(law, path, t, q0, fine_nodes, polish, progress)
    motion = law.motion(Q, ref)
    del ref  # the task rows' references: x_ref and dx_ref are the path's own
    x_ref, dx_ref, _ = path.reference(t)
    _diagnose(path, gain, motion, t, x_ref, float(np.diff(fine_nodes).max()) / path.rate)
    return JointTrajectory(
        t=t,
        q=Q,
        dq=motion.dq,
        ddq=motion.ddq,
        x_ref=x_ref,
        dx_ref=dx_ref,
        task=task,
        damped=motion.damped,
    )
