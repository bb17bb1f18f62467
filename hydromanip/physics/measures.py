"""Manipulability measures of a mapping matrix (docs/physics.md §9).

For a batch of mapping matrices M (the Jacobian J for the velocity and force ellipsoids, the
power maps K_L and K for the power ellipsoids of the ``mpe_*`` columns; J K_L^-1 for the
scene's MPE_task drawn in task space) the semi-axes are the singular values
sigma_1 >= ... >= sigma_k of M ("velocity" kind) or their reciprocals 1/sigma_i ("force"
kind). The Yoshikawa measure is the ellipsoid volume; condition number, isotropy and
eccentricity only depend on the ratio sigma_k / sigma_1 and are the same for both kinds.

The singular values of each matrix are computed once (:func:`singular_values_and_det`): the
SVD, or a closed form where it is exact (the sorted |diagonal| of a diagonal matrix; the
eigenvalues of M^T M for a well-separated, well-conditioned 3x3), ~6x cheaper than the SVD.

A sample is singular when sigma_k <= rtol * sigma_1, the rule of ``numpy.linalg.matrix_rank``
(docs/physics.md §9.4). Singular samples get isotropy 0, condition inf, eccentricity 1,
velocity volume 0 and force volume inf. No function here returns NaN or lets numpy emit a
floating-point warning.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from hydromanip._chunks import chunks
from hydromanip.errors import InputError

_KINDS = ("velocity", "force")
#: Samples per chunk of :func:`singular_values_and_det`: the temporaries stay in cache.
CHUNK = 16384

#: The four ellipsoids, as column prefixes: the velocity (MVE) and force (MFE) ellipsoids of J,
#: and the power ellipsoid (MPE) of the joint-space power maps K_L and K (nonlinear), which map
#: joint rates to actuator powers (the scene's task-space MPE of J K_L^-1 is another thing).
ELLIPSOIDS = ("mve", "mfe", "mpe", "mpe_nl")
#: The four measures of each ellipsoid (the fields of :class:`EllipsoidMeasures`).
MEASURES = ("yoshikawa", "condition", "isotropy", "eccentricity")
#: Every measure column, ``{ellipsoid}_{measure}``, ellipsoid by ellipsoid.
MEASURE_NAMES = tuple(f"{p}_{m}" for p in ELLIPSOIDS for m in MEASURES)
#: The columns of each ellipsoid in a run's timeseries: the paper's four measures, and ``w``,
#: the plain Yoshikawa measure (the product of the semi-axes, without the paper's c_k).
COLUMN_MEASURES = (*MEASURES, "w")


def unit_ball_volume(n: int) -> float:
    """Return the volume c_n of the unit ball in n dimensions.

    Args:
        n: The dimension, n >= 0.

    Returns:
        pi**(n/2) / Gamma(n/2 + 1); c_1 = 2, c_2 = pi, c_3 = 4/3 pi.

    Raises:
        InputError: If ``n`` is negative.
    """
    if n < 0:
        raise InputError(f"unit ball dimension must be >= 0, got {n}")
    return math.pi ** (n / 2) / math.gamma(n / 2 + 1)


@dataclass(frozen=True)
class EllipsoidMeasures:
    """Per-sample measures of one ellipsoid along a run of N samples.

    Attributes:
        yoshikawa: Ellipsoid volume c_k * prod(semi-axes), the paper's Sigma_Y, shape (N,).
        condition: sigma_1 / sigma_k, >= 1, inf at singular samples, shape (N,).
        isotropy: sigma_k / sigma_1 in [0, 1], 0 at singular samples, shape (N,).
        eccentricity: sqrt(1 - isotropy**2) in [0, 1], shape (N,).
        singular: True where sigma_k <= rtol * sigma_1, shape (N,), bool.
        w: The plain Yoshikawa measure prod(semi-axes) = yoshikawa / c_k, shape (N,):
            sigma_1 ... sigma_k = sqrt(det(M M^T)) for the velocity kind (roboticstoolbox's
            ``manipulability`` of J), 1 / (sigma_1 ... sigma_k) for the force kind; 0 and inf
            at singular samples, as the volume (docs/physics.md §9.3).
    """

    yoshikawa: np.ndarray
    condition: np.ndarray
    isotropy: np.ndarray
    eccentricity: np.ndarray
    singular: np.ndarray
    w: np.ndarray

    def as_columns(self, prefix: str) -> dict[str, np.ndarray]:
        """Return the measures of :data:`COLUMN_MEASURES` keyed ``{prefix}_{measure}``
        (``singular`` left out)."""
        return {f"{prefix}_{name}": getattr(self, name) for name in COLUMN_MEASURES}


def _as_batch(M: np.ndarray) -> np.ndarray:
    """Return ``M`` as a finite float array of shape (N, m, n); raise InputError otherwise."""
    try:
        arr = np.asarray(M, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"expected a real array of shape (N, m, n): {exc}") from exc
    if arr.ndim == 2:
        arr = arr[np.newaxis]
    if arr.ndim != 3 or arr.shape[1] == 0 or arr.shape[2] == 0:
        shape = np.shape(M)
        raise InputError(f"expected shape (N, m, n) with m, n >= 1, got {shape}")
    bad = ~np.isfinite(arr).all(axis=(1, 2))
    if bad.any():
        raise InputError(
            f"matrix has non-finite entries in {int(bad.sum())} of {len(arr)} samples "
            f"(first at index {int(np.argmax(bad))})"
        )
    return arr


def _check_kind(kind: str) -> None:
    if kind not in _KINDS:
        raise InputError(f"kind must be 'velocity' or 'force', got {kind!r}")


def singular_values(M: np.ndarray) -> np.ndarray:
    """Return the singular values of each matrix of a batch, in descending order.

    Args:
        M: Shape (N, m, n), or a single (m, n) matrix treated as N = 1.

    Returns:
        Shape (N, k), k = min(m, n), each row descending (see :func:`singular_values_and_det`).

    Raises:
        InputError: If ``M`` is not 2- or 3-dimensional, or has NaN/inf entries.
    """
    return singular_values_and_det(M, with_det=False)[0]


def measures_from_singular_values(
    s: np.ndarray, kind: str = "velocity", rtol: float | None = None
) -> EllipsoidMeasures:
    """Return the ellipsoid measures from singular values (docs/physics.md §9.3).

    Args:
        s: Singular values, shape (N, k) (or (k,) for one sample), non-negative, in any order.
        kind: "velocity" (semi-axes sigma_i) or "force" (semi-axes 1/sigma_i).
        rtol: Relative singularity threshold: a sample is singular when
            sigma_k <= rtol * sigma_1. None means k * eps; pass
            max(m, n) * eps to match ``numpy.linalg.matrix_rank`` for an m x n matrix.

    Returns:
        The measures. A volume beyond the float range (for example of a non-singular matrix
        scaled by 1e-200) is 0 or inf.

    Raises:
        InputError: If ``kind`` is unknown or ``s`` has a bad shape, negative
            or non-finite entries.
    """
    _check_kind(kind)
    s = np.asarray(s, dtype=float)
    if s.ndim == 1:
        s = s[np.newaxis]
    if s.ndim != 2 or s.shape[1] == 0:
        raise InputError(f"expected singular values of shape (N, k), got {s.shape}")
    if not np.isfinite(s).all() or (s < 0).any():
        raise InputError("singular values must be finite and non-negative")
    k = s.shape[1]
    if rtol is None:
        rtol = k * np.finfo(float).eps
    if not rtol >= 0:
        raise InputError(f"rtol must be >= 0, got {rtol}")
    cols = [s[:, i] for i in range(k)]  # column by column: reductions along a short axis are slow
    s1, sk = functools.reduce(np.maximum, cols), functools.reduce(np.minimum, cols)
    singular = sk <= rtol * s1  # also True for the zero matrix (s1 == 0)
    regular = ~singular

    isotropy = np.zeros(len(s))
    np.divide(sk, s1, out=isotropy, where=regular)
    condition = np.full(len(s), np.inf)
    np.divide(s1, sk, out=condition, where=regular)
    eccentricity = np.sqrt((1.0 - isotropy) * (1.0 + isotropy))

    # The volume of a regular sample has no zero factor: the product of its semi-axes can only
    # overflow to inf or underflow to 0, never meet inf x 0.
    c = unit_ball_volume(k)
    with np.errstate(over="ignore", under="ignore", divide="ignore"):
        w = functools.reduce(np.multiply, [np.where(regular, x, 1.0) for x in cols])
        volume = c * w if kind == "velocity" else c / w
        if kind == "force":
            w = 1.0 / w
    volume[singular] = w[singular] = 0.0 if kind == "velocity" else np.inf
    return EllipsoidMeasures(
        yoshikawa=volume,
        condition=condition,
        isotropy=isotropy,
        eccentricity=eccentricity,
        singular=singular,
        w=w,
    )


def ellipsoid_measures(M: np.ndarray, kind: str = "velocity") -> EllipsoidMeasures:
    """Return the measures of the velocity or force ellipsoid of each matrix.

    Args:
        M: Shape (N, m, n), or a single (m, n) matrix.
        kind: "velocity" (the MVE of J, or an MPE of K_L or K) or "force" (the MFE of J).

    Returns:
        The measures; singularity uses rtol = max(m, n) * eps, as matrix_rank.

    Raises:
        InputError: On a bad shape, non-finite entries or an unknown kind.
    """
    _check_kind(kind)
    return measures_from_singular_values(singular_values(M), kind, rank_rtol(np.shape(M)))


def rank_rtol(shape: tuple[int, ...]) -> float:
    """The singularity threshold max(m, n) * eps of ``numpy.linalg.matrix_rank`` for matrices
    of shape (..., m, n) (docs/physics.md §9.4)."""
    return max(shape[-2:]) * np.finfo(float).eps


def ellipsoid_axes(M: np.ndarray, kind: str = "velocity") -> tuple[np.ndarray, np.ndarray]:
    """Return the principal directions and semi-axis lengths of each ellipsoid.

    The force ellipsoid of J is the ellipsoid of pinv(J)^T (J^-T if square); it
    has the same principal directions u_i as the velocity ellipsoid and radii
    1/sigma_i, so its radii come in ascending order.

    Args:
        M: Shape (N, m, n), or a single (m, n) matrix.
        kind: "velocity" (radii sigma_i) or "force" (radii 1/sigma_i, inf where
            sigma_i is 0).

    Returns:
        ``(axes, radii)``: axes of shape (N, m, k) whose column i is u_i (unit,
        in the output space), and radii of shape (N, k) matching sigma_1 >= ... >= sigma_k.

    Raises:
        InputError: On a bad shape, non-finite entries or an unknown kind.
    """
    _check_kind(kind)
    U, s, _ = np.linalg.svd(_as_batch(M), full_matrices=False)
    if kind == "velocity":
        return U, s
    radii = np.full_like(s, np.inf)
    with np.errstate(over="ignore"):
        np.divide(1.0, s, out=radii, where=s > 0)
    return U, radii


#: Closed-form 3x3 singular values are kept only where every eigenvalue of M^T M is separated
#: from the next by more than this fraction of the largest: the trigonometric eigenvalue formula
#: loses digits like eps / gap on a nearly double eigenvalue (tests: < 1e-13 relative here).
CLOSED_FORM_GAP = 1e-2
#: ... and where sigma_1 / sigma_3 is below this: sigma_3 = |det M| / (sigma_1 sigma_2) has a
#: relative error of about eps * condition, the SVD's own accuracy.
CLOSED_FORM_COND = 1e2
#: sigma_1 range of the closed form: squares and cubes of the entries stay normal floats.
_CLOSED_FORM_RANGE = (1e-90, 1e90)


def _det3(a) -> np.ndarray:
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


def _is_diagonal(arr: np.ndarray) -> bool:
    """True if every matrix of the square batch ``arr`` (N, n, n) is exactly diagonal."""
    n = arr.shape[1]
    return not any(np.any(arr[:, i, j]) for i in range(n) for j in range(n) if i != j)


def _sorted_desc(cols: list[np.ndarray]) -> list[np.ndarray]:
    """Per sample, the values of ``cols`` (k arrays) in descending order: for k <= 3 by
    maxima and minima (numpy's sort along a short axis costs ~10x more), else by sorting."""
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
    M: np.ndarray, chunk: int = CHUNK, with_det: bool = True
) -> tuple[np.ndarray, np.ndarray | None]:
    """Singular values of each matrix of a batch, descending, and for a square batch the signed
    determinants (None if not square or not ``with_det``).

    - a batch of exactly diagonal square matrices: the sorted |diagonal| and its product;
    - a 3x3 matrix: :func:`_closed_form_3x3` where trusted, the SVD and numpy's det elsewhere;
    - any other shape: the SVD (and numpy's det if square).

    Agrees with the SVD to ~1e-13 relative (tests/test_batch.py). Works through chunks of
    ``chunk`` samples; the result is an (N, k) view of a (k, N) array.

    Raises:
        InputError: If ``M`` is not 2- or 3-dimensional, or has NaN/inf entries.
    """
    arr = _as_batch(M)
    N, m, n = arr.shape
    square = m == n
    diagonal = square and _is_diagonal(arr)
    S = np.empty((min(m, n), N))  # one row per singular value: the measures read them so
    det = np.empty(N) if square else None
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
    return S.T, det if with_det else None
