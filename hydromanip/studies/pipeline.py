"""The whole analysis of one path: trajectory -> kinematics -> dynamics -> hydraulics ->
measures, gathered in one frozen :class:`Result`."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from hydromanip.model.arm import Arm
from hydromanip.physics.circuit import Hydraulics, bernoulli_ratio
from hydromanip.physics.dynamics import actuator_forces, joint_torques, rod_velocities
from hydromanip.physics.feasibility import feasibility
from hydromanip.physics.kinematics import KinematicsBatch, evaluate
from hydromanip.physics.measures import (
    ELLIPSOIDS,
    EllipsoidMeasures,
    ellipsoid_measures,
    ellipsoid_measures_fast,
    singular_values_and_det,
    velocity_and_force_measures_fast,
)
from hydromanip.physics.trajectory import Circle, JointTrajectory, Task, track


@dataclass(frozen=True)
class Result:
    """Everything computed along one path (arrays over N samples; n actuators).

    Attributes:
        arm: The arm.
        circle: The path.
        traj: Joint motion.
        kin: Kinematics at each sample (x, J, L, D, pin positions).
        tau: Joint torques [N m], (N, n).
        F: Actuator forces [N], (N, n).
        v: Rod velocities [m/s], (N, n).
        hyd: Hydraulic state (by ``arm.drive``).
        K_L: Linear power map [W s/rad], (N, n, n): joint rates to actuator powers.
        K: Nonlinear power map [W s/rad], (N, n, n).
        measures: By prefix of :data:`hydromanip.physics.measures.ELLIPSOIDS`: MVE and MFE of
            J, MPE of K_L and nonlinear MPE of K (the joint-space power maps, not the scene's
            task-space J K_L^-1).
        det_J: Signed det J (square J), else sqrt(det J J^T), (N,).
        det_KL: Signed det K_L, (N,).
        feasible: Per-sample feasibility, (N,).
        feasibility: Margins report (see :func:`hydromanip.physics.feasibility.feasibility`).
        power_pressure: "supply" or "chamber" (the P_p variant).
    """

    arm: Arm
    circle: Circle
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

    @property
    def kb_ratio(self) -> np.ndarray:
        """K_b v^2 / P_p, (N, n): how far the nonlinear power map is from the linear one."""
        P_p = self.arm.drive.power_pressure(self.hyd, self.power_pressure)
        return bernoulli_ratio(self.hyd, P_p, self.v)

    def columns(self) -> dict[str, np.ndarray]:
        """The timeseries columns of DESIGN.md "Interfaces", in file order, SI units."""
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
        return cols


def _det(M: np.ndarray) -> np.ndarray:
    if M.shape[1] == M.shape[2]:
        return np.linalg.det(M)
    return np.sqrt(np.abs(np.linalg.det(M @ np.swapaxes(M, 1, 2))))


def _reference_measures(kin: KinematicsBatch, K_L: np.ndarray, K: np.ndarray) -> tuple:
    """The four ellipsoids' measures, det J and det K_L by the SVD and numpy's det (the
    straightforward reference of method "loop")."""
    measures = {
        "mve": ellipsoid_measures(kin.J, "velocity"),
        "mfe": ellipsoid_measures(kin.J, "force"),
        "mpe": ellipsoid_measures(K_L, "velocity"),
        "mpe_nl": ellipsoid_measures(K, "velocity"),
    }
    return measures, _det(kin.J), np.linalg.det(K_L)


def _jacobian_measures(J: np.ndarray) -> tuple:
    """(MVE, MFE, det J) by :func:`hydromanip.physics.measures.singular_values_and_det` (closed
    forms
    where exact, the SVD elsewhere; equal to the reference to ~1e-13 relative)."""
    sJ, det_J = singular_values_and_det(J)
    mve, mfe = velocity_and_force_measures_fast(sJ, J.shape[1:])
    return mve, mfe, _det(J) if det_J is None else det_J


def _power_measures(K_L: np.ndarray, K: np.ndarray) -> tuple:
    """(MPE, nonlinear MPE, det K_L), as :func:`_jacobian_measures`."""
    sKL, det_KL = singular_values_and_det(K_L)
    sK, _ = singular_values_and_det(K)
    mpe = ellipsoid_measures_fast(sKL, K_L.shape[1:], "velocity")
    return mpe, ellipsoid_measures_fast(sK, K.shape[1:], "velocity"), det_KL


def analyse_trajectory(
    arm: Arm,
    circle: Circle,
    traj: JointTrajectory,
    power_pressure_variant: str = "supply",
    method: str = "auto",
) -> Result:
    """Kinematics, dynamics, hydraulics and measures of a given joint trajectory.

    ``method`` "loop" is the straightforward reference (a Pinocchio call per sample for the
    kinematics and the dynamics, the SVD for every measure); "auto" evaluates all samples at
    once (:mod:`hydromanip.physics.batch`, Pinocchio's rneaInParallel, closed-form measures where
    exact) and agrees with it to ~1e-13 relative (``tests/test_batch.py``). The stages run
    one after the other, the RNEA on all cores from PARALLEL_FROM samples on: rneaInParallel
    holds the GIL, so numpy work beside it in another thread only waited (the whole ran ~30 %
    slower on the 2-core CI VM).
    """
    q, dq, ddq = traj.q, traj.dq, traj.ddq
    kin = evaluate(arm, q, traj.task.rows, method=method)
    weights = traj.task.weights
    if method == "loop" or not np.all(weights == 1.0):
        kin = replace(kin, J=kin.J * weights[:, None])
    tau = joint_torques(arm, q, dq, ddq, method=method)
    F = actuator_forces(kin.D, tau)
    v = rod_velocities(kin.D, dq)
    drive = arm.drive
    hyd = drive.state(arm, F, v)
    P_p = drive.power_pressure(hyd, power_pressure_variant)
    K_L, K = drive.power_maps(kin.D, hyd, P_p, v)
    feasible, report = feasibility(arm, q, kin.L, hyd)
    if method == "loop":
        measures, det_J, det_KL = _reference_measures(kin, K_L, K)
    else:
        mve, mfe, det_J = _jacobian_measures(kin.J)
        mpe, mpe_nl, det_KL = _power_measures(K_L, K)
        measures = {"mve": mve, "mfe": mfe, "mpe": mpe, "mpe_nl": mpe_nl}
    return Result(
        arm=arm,
        circle=circle,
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
    )


def analyse_circle(
    arm: Arm,
    circle: Circle | None = None,
    power_pressure_variant: str = "supply",
    task: Task | None = None,
    method: str = "auto",
) -> Result:
    """Follow ``circle`` (default: DESIGN.md's) in the ``task`` space and analyse the motion
    (``method``: see :func:`analyse_trajectory`)."""
    circle = circle or Circle()
    traj = track(arm, circle, task)
    return analyse_trajectory(arm, circle, traj, power_pressure_variant, method)
