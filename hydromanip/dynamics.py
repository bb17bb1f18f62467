"""Inverse dynamics (Pinocchio RNEA) and actuator forces by virtual work (eqs. 14-15)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .arm import Arm


def joint_torques(arm: Arm, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
    """Joint torques tau = RNEA(q, dq, ddq) [N m] (or [N] on prismatic joints), shape (N, nv).

    Gravity is the model's (-9.81 m/s^2 along z); a payload is part of the model (build_arm).
    """
    model, data = arm.model, arm.data
    return np.array([pin.rnea(model, data, q[k], dq[k], ddq[k]) for k in range(len(q))])


def actuator_forces(D: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Actuator forces F [N] (torques [N m] for rotary) from tau = D^T F (eq. 15, virtual work).

    Args:
        D: Moment-arm matrices dL/dq [m/rad], shape (N, n, n).
        tau: Joint torques [N m], shape (N, n).
    """
    return np.linalg.solve(np.swapaxes(D, 1, 2), tau[..., None])[..., 0]


def rod_velocities(D: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """Rod velocities v = D dq [m/s] (eq. 14), v > 0 is extension; shape (N, n)."""
    return np.einsum("kij,kj->ki", D, dq)
