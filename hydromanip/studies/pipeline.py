"""The whole analysis of one path: trajectory -> kinematics -> dynamics -> hydraulics ->
measures, gathered in one frozen :class:`Result`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace
from typing import Any, NamedTuple

import numpy as np

from hydromanip.model.arm import Arm
from hydromanip.physics._fast import actuator_forces, rod_velocities, singular_values_and_det
from hydromanip.physics.drives import Drive, Hydraulics, TaskPeaks, bernoulli_ratio, drive_of
from hydromanip.physics.dynamics import joint_torques
from hydromanip.physics.feasibility import feasibility
from hydromanip.physics.joint_motion import JointLog, LogTiming, log_motion
from hydromanip.physics.kinematics import KinematicsBatch, evaluate
from hydromanip.physics.measures import (
    ELLIPSOIDS,
    EllipsoidMeasures,
    measures_from_singular_values,
    rank_rtol,
)
from hydromanip.physics.paths import Path
from hydromanip.physics.trajectory import Circle, JointTrajectory, Task, track


@dataclass(frozen=True)
class Result:
    """Everything computed along one path (arrays over N samples; n actuators).

    Attributes:
        arm: The arm.
        path: The task path (a :class:`hydromanip.physics.paths.Path`: the circle, a
            waypoint spline) or, for a joint log, its :class:`LogTiming` (rate, duration).
        traj: Joint motion.
        kin: Kinematics at each sample (x, J, L, D, pin positions).
        tau: Joint torques [N m], (N, n).
        F: Actuator forces [N], (N, n).
        v: Rod velocities [m/s], (N, n).
        hyd: State of the drive (by ``drive_of(arm)``): pressures, source power, losses.
        K_L: Linear power map [W s/rad], (N, n, n): joint rates to actuator source powers
            (docs/physics.md (P62)).
        K: Nonlinear power map [W s/rad], (N, n, n).
        measures: By prefix of :data:`hydromanip.physics.measures.ELLIPSOIDS`: MVE and MFE of
            J, MPE of K_L and nonlinear MPE of K (the joint-space power maps, not the scene's
            task-space J K_L^-1).
        det_J: Signed det J (square J), else sqrt(det J J^T), (N,).
        det_KL: Signed det K_L, (N,).
        feasible: Per-sample feasibility, (N,).
        feasibility: Margins report (see :func:`hydromanip.physics.feasibility.feasibility`).
        power_pressure: "supply" or "chamber" (the P_p variant).
        measured: Measured chamber pressures [Pa] of a joint log, by column name (pA_<joint>,
            pB_<joint>), on the analysis' samples; empty if none.
    """

    arm: Arm
    path: Path | LogTiming
    traj: JointTrajectory
    kin: KinematicsBatch
    tau: np.ndarray
    F: np.ndarray
    v: np.ndarray
    hyd: Hydraulics
    K_L: np.ndarray
    K: np.ndarray
    measures: dict[str, EllipsoidMeasures]
    det_J: np.ndarray
    det_KL: np.ndarray
    feasible: np.ndarray
    feasibility: dict
    power_pressure: str
    measured: dict[str, np.ndarray] = field(default_factory=dict)

    def take(self, rows: np.ndarray | slice) -> Result:
        """The samples ``rows`` (indices or a slice) of this run as a run of their own: every
        per-sample array indexed, the rest (arm, path, feasibility report, per-actuator
        constants) kept; the pin positions evaluated for those samples when asked for."""
        return _rebuild([self], lambda parts: parts[0][rows])

    @property
    def circle(self) -> Path | LogTiming:
        """The path (its name before paths other than the circle)."""
        return self.path

    @property
    def kb_ratio(self) -> np.ndarray:
        """K_b v^2 / P_p, (N, n): how far the nonlinear power map is from the linear one."""
        P_p = drive_of(self.arm).power_pressure(self.hyd, self.power_pressure)
        return bernoulli_ratio(self.hyd, P_p, self.v)

    def columns(self) -> dict[str, np.ndarray]:
        """The timeseries columns of docs/physics.md §12, in file order, SI units."""
        tr, kin, hyd = self.traj, self.kin, self.hyd
        cols: dict[str, np.ndarray] = {"t": tr.t}

        def numbered(prefix: str, arr: np.ndarray) -> None:
            for i in range(arr.shape[1]):
                cols[f"{prefix}{i + 1}"] = arr[:, i]

        numbered("q", tr.q)
        numbered("dq", tr.dq)
        numbered("ddq", tr.ddq)
        for k, axis in enumerate("xyz"):
            cols[axis] = kin.x[:, k]
        for k, axis in enumerate("xyz"):
            cols[f"{axis}_ref"] = tr.x_ref[:, k]
        numbered("tau", self.tau)
        numbered("L", kin.L)
        numbered("dLdq", kin.D[:, np.arange(self.arm.n), self.arm.joint_v])
        numbered("v", self.v)
        numbered("F", self.F)
        numbered("pA", hyd.pA)
        numbered("pB", hyd.pB)
        numbered("Q", hyd.Q)
        for name in ("P_mech", "P_hyd", "P_pump"):
            numbered(name, getattr(hyd, name))
        for name in ("P_mech", "P_hyd", "P_pump"):
            cols[name] = getattr(hyd, name).sum(axis=1)
        for prefix in ELLIPSOIDS:
            cols.update(self.measures[prefix].as_columns(prefix))
        cols["det_J"] = self.det_J
        cols["det_KL"] = self.det_KL
        cols["feasible"] = self.feasible.astype(int)
        # the drive's source power and losses (docs/physics.md, "Drives"); p_supply NaN where
        # the drive has no single pump pressure
        numbered("P_supply", hyd.P_supply)
        cols["P_supply"] = hyd.P_supply.sum(axis=1)
        p_supply = hyd.p_supply
        cols["p_supply"] = np.full(len(tr.t), np.nan) if p_supply is None else p_supply
        # the electrical supply (docs/physics.md §14.6): friction per actuator, each drive's own
        # electrical power where it has one, the total and the losses by kind
        numbered("F_friction", hyd.F_friction)
        if hyd.P_electric_actuators is not None:
            numbered("P_electric", hyd.P_electric_actuators)
        cols["P_electric"] = hyd.P_electric
        for kind, loss in hyd.losses.items():
            cols[f"P_loss_{kind}"] = np.ascontiguousarray(loss)
        return cols


#: The fields of :class:`hydromanip.physics.drives.Hydraulics` with one row per sample (the
#: others are per-actuator constants or notes).
_HYD_PER_SAMPLE = (
    "direction", "pA", "pB", "Q", "P_mech", "P_hyd", "P_pump", "pressure_ok", "P_supply",
    "p_supply", "power_gain", "F_friction", "P_electric", "P_electric_actuators",
)  # fmt: skip


def concatenate(parts: list[Result]) -> Result:
    """The runs ``parts`` (consecutive chunks of one run) as one run: every per-sample array
    joined, the rest taken from the first part."""
    return _rebuild(parts, np.concatenate)


def _rebuild(parts: list[Result], f: Callable[[list[np.ndarray]], np.ndarray]) -> Result:
    """The first of ``parts`` with each per-sample array replaced by ``f`` of that array of
    every part (its rows, or their concatenation)."""
    first = parts[0]

    def each(owner: Callable[[Result], Any], name: str) -> Any:
        """``f`` of attribute (or key) ``name`` of ``owner(part)`` over the parts."""
        arrays = [_get(owner(r), name) for r in parts]
        return None if arrays[0] is None else f(arrays)

    def all_of(owner: Callable[[Result], Any], names) -> dict[str, Any]:
        return {name: each(owner, name) for name in names}

    tr, hyd = first.traj, first.hyd
    q = each(lambda r: r.traj, "q")
    arm, task_rows = first.arm, tr.task.rows  # the pins' closure holds no part's arrays
    kin = KinematicsBatch(
        **all_of(lambda r: r.kin, ("x", "J", "L", "D")),
        pins=lambda: evaluate(arm, q, task_rows).pins(),
    )
    traj_fields = ("t", "q", "dq", "ddq", "x_ref", "dx_ref", "damped")
    return replace(
        first,
        traj=replace(tr, **all_of(lambda r: r.traj, traj_fields)),
        kin=kin,
        hyd=replace(
            hyd,
            **all_of(lambda r: r.hyd, _HYD_PER_SAMPLE),
            losses=all_of(lambda r: r.hyd.losses, hyd.losses),
        ),
        **all_of(lambda r: r, _PER_SAMPLE),
        measures={p: _measures_of(all_of, p, m) for p, m in first.measures.items()},
        measured=all_of(lambda r: r.measured, first.measured),
    )


def _measures_of(all_of: Callable, prefix: str, m: EllipsoidMeasures) -> EllipsoidMeasures:
    """The measures ``prefix`` rebuilt by ``all_of`` (see :func:`_rebuild`)."""

    def owner(r: Result) -> EllipsoidMeasures:
        return r.measures[prefix]

    return EllipsoidMeasures(**all_of(owner, [f.name for f in fields(m)]))


def _get(owner: Any, name: str) -> Any:
    return owner[name] if isinstance(owner, dict) else getattr(owner, name)


#: The fields of :class:`Result` with one row per sample (besides those of its parts).
_PER_SAMPLE = ("tau", "F", "v", "K_L", "K", "det_J", "det_KL", "feasible")


def _measures(M: np.ndarray, kinds: tuple[str, ...]) -> tuple:
    """The measures of each of ``kinds`` from one evaluation of the singular values of M, and
    det M (square M), else sqrt(det M M^T)."""
    s, det = singular_values_and_det(M)
    if det is None:
        det = np.sqrt(np.abs(np.linalg.det(M @ np.swapaxes(M, 1, 2))))
    rtol = rank_rtol(M.shape)
    return *(measures_from_singular_values(s, kind, rtol) for kind in kinds), det


class Mechanics(NamedTuple):
    """The arm's side of a joint trajectory, before the drive.

    Attributes:
        kin: Kinematics at each sample (the task's rows of J, weighted).
        tau: Joint torques [N m], (N, nv).
        F: Actuator forces [N], (N, n).
        v: Rod velocities [m/s], (N, n).
    """

    kin: KinematicsBatch
    tau: np.ndarray
    F: np.ndarray
    v: np.ndarray


def mechanics(arm: Arm, traj: JointTrajectory) -> Mechanics:
    """Kinematics (the task's Jacobian rows, weighted), joint torques (inverse dynamics),
    actuator forces and rod velocities of ``traj`` (docs/physics.md §5-§6)."""
    q, dq, ddq = traj.q, traj.dq, traj.ddq
    kin = evaluate(arm, q, traj.task.rows)
    weights = traj.task.weights
    if not np.all(weights == 1.0):
        kin = replace(kin, J=kin.J * weights[:, None])
    tau = joint_torques(arm, q, dq, ddq)
    return Mechanics(kin, tau, actuator_forces(kin.D, tau), rod_velocities(kin.D, dq))


def task_peaks(arm: Arm, traj: JointTrajectory, drive: Drive | None = None) -> TaskPeaks | None:
    """What ``drive`` (default the arm's) sizes from the task, over the samples of ``traj``
    (:meth:`hydromanip.physics.drives.Drive.task_peaks`); None if it sizes nothing."""
    drive = drive or drive_of(arm)
    m = mechanics(arm, traj)
    jv = arm.joint_v
    return drive.task_peaks(arm, m.F, m.v, m.tau[:, jv], traj.dq[:, jv])


def analyse_trajectory(
    arm: Arm,
    path: Path | LogTiming,
    traj: JointTrajectory,
    power_pressure_variant: str = "supply",
    measured: dict[str, np.ndarray] | None = None,
    drive: Drive | None = None,
) -> Result:
    """Kinematics, dynamics, hydraulics and measures of a given joint trajectory.

    The arm's backend evaluates the kinematics and the dynamics (see
    :class:`hydromanip.model.arm.Arm`); the stages run one after the other, the batch RNEA on
    all cores from PARALLEL_FROM samples on. ``drive``: the drive model (default the arm's,
    :func:`hydromanip.physics.drives.drive_of`; a chunk of a long run passes the drive sized
    for the whole run, :meth:`~hydromanip.physics.drives.Drive.for_task`).
    """
    q, dq = traj.q, traj.dq
    kin, tau, F, v = mechanics(arm, traj)
    drive = drive or drive_of(arm)
    hyd = drive.state(arm, F, v, tau=tau[:, arm.joint_v], dq=dq[:, arm.joint_v])
    P_p = drive.power_pressure(hyd, power_pressure_variant)
    K_L, K = drive.power_maps(drive.rate_map(arm, kin.D), hyd, P_p, v)
    feasible, report = feasibility(arm, q, kin.L, hyd)
    mve, mfe, det_J = _measures(kin.J, ("velocity", "force"))
    mpe, det_KL = _measures(K_L, ("velocity",))
    mpe_nl, _ = _measures(K, ("velocity",))
    measures = {"mve": mve, "mfe": mfe, "mpe": mpe, "mpe_nl": mpe_nl}
    return Result(
        arm=arm,
        path=path,
        traj=traj,
        kin=kin,
        tau=tau,
        F=F,
        v=v,
        hyd=hyd,
        K_L=K_L,
        K=K,
        measures=measures,
        det_J=det_J,
        det_KL=det_KL,
        feasible=feasible,
        feasibility=report,
        power_pressure=power_pressure_variant,
        measured=measured or {},
    )


def analyse_circle(
    arm: Arm,
    circle: Path | None = None,
    power_pressure_variant: str = "supply",
    task: Task | None = None,
    progress: Callable[[float], None] | None = None,
) -> Result:
    """Follow ``circle`` (any :class:`hydromanip.physics.paths.Path`; default: the paper's
    circle, docs/physics.md §4.1) in the ``task`` space and analyse the motion (see
    :func:`analyse_trajectory`); ``progress`` is told the fraction of the tracking done (see
    :func:`hydromanip.physics.trajectory.track`)."""
    circle = circle or Circle()
    traj = track(arm, circle, task, progress=progress)
    return analyse_trajectory(arm, circle, traj, power_pressure_variant)


def analyse_joint_log(
    arm: Arm,
    log: JointLog,
    rate: float | None = None,
    power_pressure_variant: str = "supply",
    task: Task | None = None,
) -> Result:
    """Analyse the motion of a joint log (:func:`hydromanip.physics.joint_motion.log_motion`:
    no IK), its measured pressures kept beside the model's (``Result.measured``)."""
    traj, timing, measured = log_motion(arm, log, rate, task)
    return analyse_trajectory(arm, timing, traj, power_pressure_variant, measured)
