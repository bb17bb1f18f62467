"""Inverse dynamics (Pinocchio RNEA) and actuator forces by virtual work (eqs. 14-15)."""

from __future__ import annotations

import os

import numpy as np
import pinocchio as pin

from hydromanip._chunks import chunks
from hydromanip.model.arm import Arm

#: Samples per call of Pinocchio's batch RNEA, which reads and writes the arrays in place (at
#: 10^6 samples on the CI VM, calls of 4096 samples up to one call for all cost the same).
CHUNK = 16384
#: Fewest samples for which the batch RNEA uses more than one thread by default.
PARALLEL_FROM = 32768

_pools: dict[int, tuple] = {}


def default_threads() -> int:
    """Threads for Pinocchio's batch algorithms: HYDROMANIP_THREADS, else the cores (<= 8)."""
    env = os.environ.get("HYDROMANIP_THREADS")
    if env and env.isdigit() and int(env) > 0:
        return int(env)
    return max(1, min(8, os.cpu_count() or 1))


def _pool(model: pin.Model, threads: int):
    """A cached ModelPool of ``model``; renewed if the model changed since (the pool holds
    copies: a payload added later must reach them)."""
    hit = _pools.get(id(model))
    if hit is None or hit[0] is not model or hit[2] < threads or hit[3] != model:
        hit = _pools[id(model)] = (model, pin.ModelPool(model, threads), threads, pin.Model(model))
    return hit[1]


def joint_torques(
    arm: Arm,
    q: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray,
    threads: int | None = None,
    chunk: int = CHUNK,
) -> np.ndarray:
    """Joint torques tau = RNEA(q, dq, ddq) [N m] (or [N] on prismatic joints), shape (N, nv).

    Gravity is the model's (-9.81 m/s^2 along z); a payload is part of the model (build_arm).
    The arm's backend "pinocchio" calls ``pinocchio.rnea`` per sample; "batch" calls
    ``pinocchio.rneaInParallel`` over chunks (the same algorithm in C++, identical results).

    Args:
        threads: Threads of the batch backend (default :func:`default_threads` from
            PARALLEL_FROM samples on, else 1).
        chunk: Samples per batch call.
    """
    model, data = arm.model, arm.data
    q, dq, ddq = (np.ascontiguousarray(a, float) for a in (q, dq, ddq))
    N = len(q)
    if arm.backend == "pinocchio" or N == 0:
        out = np.empty((N, model.nv))
        for k in range(N):
            out[k] = pin.rnea(model, data, q[k], dq[k], ddq[k])
        return out
    # below a few chunks the threads cost more to start than they save
    threads = threads or (default_threads() if N >= PARALLEL_FROM else 1)
    pool = _pool(model, threads)
    # rneaInParallel works on (nv, N) column-major matrices, which the transposes of the
    # C-ordered (N, nv) arrays are: they pass in, and tau out, without a copy.
    tau = np.empty((N, model.nv))
    for sl in chunks(N, chunk):
        pin.rneaInParallel(threads, pool, q[sl].T, dq[sl].T, ddq[sl].T, tau[sl].T)
    return tau


def _diagonal_pattern(D: np.ndarray) -> np.ndarray | None:
    """Column of the single non-zero entry of each row of D if every matrix of the batch has
    the same one-entry-per-row-and-column pattern (the paper's arm: D diagonal), else None."""
    N, n, m = D.shape
    if n != m or N == 0:
        return None
    nz = D[0] != 0
    if not (nz.sum(axis=0) == 1).all() or not (nz.sum(axis=1) == 1).all():
        return None
    cols = np.argmax(nz, axis=1)
    if any(np.any(D[:, i, j]) for i in range(n) for j in range(m) if j != cols[i]):
        return None
    return cols


def actuator_forces(D: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Actuator forces F [N] (torques [N m] for rotary) from tau = D^T F (eq. 15, virtual work).

    Where D has one non-zero per row and column at every sample (the paper's arm: D diagonal)
    F_i = tau_j / D_ij, which is what the LU solve gives for such a matrix; else a batched solve.

    Args:
        D: Moment-arm matrices dL/dq [m/rad], shape (N, n, n).
        tau: Joint torques [N m], shape (N, n).
    """
    cols = _diagonal_pattern(D)
    if cols is not None:
        n = D.shape[1]
        F = np.empty((n, len(D)))
        for i, j in enumerate(cols):
            np.divide(tau[:, j], D[:, i, j], out=F[i])
        return F.T
    return np.linalg.solve(np.swapaxes(D, 1, 2), tau[..., None])[..., 0]


def rod_velocities(D: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """Rod velocities v = D dq [m/s] (eq. 14), v > 0 is extension; shape (N, n).

    Where D has one non-zero per row and column (see :func:`actuator_forces`) v_i = D_ij dq_j,
    the sum without its zero terms.
    """
    N, n, m = D.shape
    v = np.empty((n, N))
    cols = _diagonal_pattern(D)
    if cols is not None:
        for i, j in enumerate(cols):
            np.multiply(D[:, i, j], dq[:, j], out=v[i])
        return v.T
    for i in range(n):
        acc = D[:, i, 0] * dq[:, 0]
        for j in range(1, m):
            acc += D[:, i, j] * dq[:, j]
        v[i] = acc
    return v.T
