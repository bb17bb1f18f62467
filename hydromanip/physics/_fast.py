"""Fast paths of physics functions: the same signatures and results as the plain versions
they name (tests/test_fast.py holds them equal), for the shapes that pay, measured by
``scripts/bench.py`` against the plain versions in the same run (docs/performance.md).

- :func:`singular_values_and_det` (plain: that of :mod:`hydromanip.physics.measures`): the
  sorted |diagonal| of exactly diagonal square matrices (the paper's K_L and K), closed-form
  eigenvalues of M^T M for a well-separated, well-conditioned 3x3 (Smith 1961), the SVD
  elsewhere;
- :func:`well_conditioned_3x3`: where that closed form holds (the rate law's batch then
  solves J dq = b by LU, see :mod:`hydromanip.physics.rate_law`);
- :func:`actuator_forces`, :func:`rod_velocities` (plain: those of
  :mod:`hydromanip.physics.dynamics`): one division or product per actuator where D has one
  non-zero per row and column (the paper's arm: D diagonal).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from hydromanip._chunks import chunks
from hydromanip.physics import dynamics, measures

#: Closed-form 3x3 singular values are kept only where every eigenvalue of M^T M is separated
#: from the next by more than this fraction of the largest: the trigonometric eigenvalue formula
#: loses digits like eps / gap on a nearly double eigenvalue (tests: < 1e-13 relative here).
CLOSED_FORM_GAP = 1e-2
#: ... and where sigma_1 / sigma_3 is below this: sigma_3 = |det M| / (sigma_1 sigma_2) has a
#: relative error of about eps * condition, the SVD's own accuracy.
CLOSED_FORM_COND = 1e2
#: sigma_1 range of the closed form: squares and cubes of the entries stay normal floats.
_CLOSED_FORM_RANGE = (1e-90, 1e90)


def _det3(a: list[list[np.ndarray]]) -> np.ndarray:
    """det of a 3x3 batch given as a[i][j] arrays (cofactor expansion along the first row)."""
    return (
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
        - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
        + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    )


def _closed_form_3x3(M: np.ndarray) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Singular values [s1, s2, s3] (each (N,)) and det of a (N, 3, 3) batch, with the mask of
    the samples where the closed form is trusted (see CLOSED_FORM_GAP, CLOSED_FORM_COND).

    Eigenvalues l1 >= l2 >= l3 of A = M^T M by the trigonometric formula for symmetric 3x3
    matrices (Smith 1961), sigma_1,2 = sqrt(l1,2), and sigma_3 = |det M| / (sigma_1 sigma_2):
    det M has a small relative error where sqrt(l3) would lose digits to cancellation.
    """
    a = [[M[:, i, j] for j in range(3)] for i in range(3)]
    with np.errstate(all="ignore"):  # out-of-range samples are caught by the mask below
        A = {}
        for i in range(3):
            for j in range(i, 3):
                A[i, j] = a[0][i] * a[0][j] + a[1][i] * a[1][j] + a[2][i] * a[2][j]
        a01, a02, a12 = A[0, 1], A[0, 2], A[1, 2]
        q = (A[0, 0] + A[1, 1] + A[2, 2]) / 3.0
        d0, d1, d2 = A[0, 0] - q, A[1, 1] - q, A[2, 2] - q
        p2 = (d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * (a01 * a01 + a02 * a02 + a12 * a12)) / 6.0
        p = np.sqrt(p2)
        detB = d0 * (d1 * d2 - a12 * a12) - a01 * (a01 * d2 - a12 * a02)
        detB += a02 * (a01 * a12 - d1 * a02)
        r = np.clip(np.nan_to_num(detB / (2.0 * p2 * p), nan=1.0), -1.0, 1.0)
        phi = np.arccos(r) / 3.0  # in [0, pi/3]
        c, s = np.cos(phi), np.sin(phi)
        l1 = q + 2.0 * p * c
        l3 = q - p * (c + math.sqrt(3.0) * s)  # 2 p cos(phi + 2 pi / 3)
        l2 = 3.0 * q - l1 - l3
        det = _det3(a)
        s1 = np.sqrt(np.maximum(l1, 0.0))
        s2 = np.sqrt(np.maximum(l2, 0.0))
        s3 = np.abs(det) / (s1 * s2)
        gap = CLOSED_FORM_GAP * l1
        ok = (l1 - l2 > gap) & (l2 - l3 > gap) & (s3 * CLOSED_FORM_COND > s1)
        ok &= (s1 > _CLOSED_FORM_RANGE[0]) & (s1 < _CLOSED_FORM_RANGE[1])  # no over/underflow
    return [s1, s2, s3], det, ok


def well_conditioned_3x3(M: np.ndarray) -> np.ndarray:
    """Mask of the matrices of a (N, 3, 3) batch where :func:`_closed_form_3x3` is trusted:
    sigma_1 / sigma_3 < CLOSED_FORM_COND, well-separated singular values, in range."""
    return _closed_form_3x3(M)[2]


def _is_diagonal(arr: np.ndarray) -> bool:
    """True if every matrix of the square batch ``arr`` (N, n, n) is exactly diagonal."""
    n = arr.shape[1]
    return not any(np.any(arr[:, i, j]) for i in range(n) for j in range(n) if i != j)


def _sorted_desc(cols: list[np.ndarray]) -> list[np.ndarray]:
    """Per sample, the values of ``cols`` (k arrays) in descending order: for k <= 3 by
    maxima and minima (numpy's sort along a short axis is dearer: docs/performance.md), else
    by sorting."""
    if len(cols) == 1:
        return cols
    if len(cols) == 2:
        return [np.maximum(*cols), np.minimum(*cols)]
    if len(cols) == 3:
        a, b, c = cols
        hi, lo = np.maximum(a, b), np.minimum(a, b)
        return [np.maximum(hi, c), np.maximum(lo, np.minimum(hi, c)), np.minimum(lo, c)]
    return list(-np.sort(-np.stack(cols, axis=1), axis=1).T)


def singular_values_and_det(
    M: np.ndarray, chunk: int = measures.CHUNK, with_det: bool = True
) -> tuple[np.ndarray, np.ndarray | None]:
    """Singular values of each matrix of a batch, descending, and for a square batch the signed
    determinants (None if not square or not ``with_det``).

    - a batch of exactly diagonal square matrices: the sorted |diagonal| and its product;
    - a 3x3 matrix: :func:`_closed_form_3x3` where trusted, the SVD and numpy's det elsewhere;
    - any other shape: the SVD (and numpy's det if square).

    Agrees with :func:`hydromanip.physics.measures.singular_values_and_det` to ~1e-13 relative
    (tests/test_fast.py). Works through chunks of ``chunk`` samples; the result is an (N, k)
    view of a (k, N) array.

    Raises:
        InputError: If ``M`` is not 2- or 3-dimensional, or has NaN/inf entries.
    """
    arr = measures._as_batch(M)
    N, m, n = arr.shape
    square = m == n
    diagonal = square and _is_diagonal(arr)
    S = np.empty((min(m, n), N))  # one row per singular value: the measures read them so
    det = np.empty(N if square else 0)
    for sl in chunks(N, chunk):
        sub = arr[sl]
        # a det beyond the float range is inf or 0 (LAPACK's LU may divide by a subnormal pivot)
        with np.errstate(over="ignore", under="ignore", divide="ignore"):
            if diagonal:
                d = [sub[:, i, i] for i in range(n)]
                S[:, sl] = _sorted_desc([np.abs(x) for x in d])
                det[sl] = functools.reduce(np.multiply, d)
            elif (m, n) == (3, 3):
                S[:, sl], det[sl], ok = _closed_form_3x3(sub)
                bad = np.flatnonzero(~ok)
                if len(bad):
                    S[:, sl.start + bad] = np.linalg.svd(sub[bad], compute_uv=False).T
                    if with_det:
                        det[sl.start + bad] = np.linalg.det(sub[bad])
            else:
                S[:, sl] = np.linalg.svd(sub, compute_uv=False).T
                if square and with_det:
                    det[sl] = np.linalg.det(sub)
    return S.T, det if with_det and square else None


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
    F_i = tau_j / D_ij, which is what the LU solve gives for such a matrix; else
    :func:`hydromanip.physics.dynamics.actuator_forces`.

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
    return dynamics.actuator_forces(D, tau)


def rod_velocities(D: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """Rod velocities v = D dq [m/s] (eq. 14), v > 0 is extension; shape (N, n).

    Where D has one non-zero per row and column (see :func:`actuator_forces`) v_i = D_ij dq_j,
    the sum without its zero terms; else a sum over the columns.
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
