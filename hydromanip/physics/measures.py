"""Manipulability measures of a mapping matrix (DESIGN.md, "Measures").

For a batch of mapping matrices M (the Jacobian J for the velocity and force
ellipsoids, the power map K_L or K for the power ellipsoid of the ``mpe_*`` columns, J K_L^-1
for the scene's MPE_task drawn in task space) the semi-axes
are the singular values sigma_1 >= ... >= sigma_k of M ("velocity" kind) or
their reciprocals 1/sigma_i ("force" kind). The Yoshikawa measure is the
ellipsoid volume; condition number, isotropy and eccentricity only depend on
the ratio sigma_k / sigma_1 and are the same for both kinds.

A sample is singular when sigma_k <= rtol * sigma_1, the rule of
``numpy.linalg.matrix_rank``. Singular samples get isotropy 0, condition inf,
eccentricity 1, velocity volume 0 and force volume inf. No function here
returns NaN or lets numpy emit a floating-point warning.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hydromanip._chunks import chunks
from hydromanip.errors import InputError
from hydromanip.physics._trig import cos_sin

_KINDS = ("velocity", "force")

#: The four ellipsoids, as column prefixes: the velocity (MVE) and force (MFE) ellipsoids of J,
#: and the power ellipsoid (MPE) of the joint-space power maps K_L and K (nonlinear), which map
#: joint rates to actuator powers (the scene's task-space MPE of J K_L^-1 is another thing).
ELLIPSOIDS = ("mve", "mfe", "mpe", "mpe_nl")
#: The four measures of each ellipsoid (the fields of :class:`EllipsoidMeasures`).
MEASURES = ("yoshikawa", "condition", "isotropy", "eccentricity")
#: Every measure column, ``{ellipsoid}_{measure}``, ellipsoid by ellipsoid.
MEASURE_NAMES = tuple(f"{p}_{m}" for p in ELLIPSOIDS for m in MEASURES)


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
        yoshikawa: Ellipsoid volume c_k * prod(semi-axes), shape (N,).
        condition: sigma_1 / sigma_k, >= 1, inf at singular samples, shape (N,).
        isotropy: sigma_k / sigma_1 in [0, 1], 0 at singular samples, shape (N,).
        eccentricity: sqrt(1 - isotropy**2) in [0, 1], shape (N,).
        singular: True where sigma_k <= rtol * sigma_1, shape (N,), bool.
    """

    yoshikawa: np.ndarray
    condition: np.ndarray
    isotropy: np.ndarray
    eccentricity: np.ndarray
    singular: np.ndarray

    def as_columns(self, prefix: str) -> dict[str, np.ndarray]:
        """Return the four measures keyed ``{prefix}_{measure}`` (``singular`` left out)."""
        return {f"{prefix}_{name}": getattr(self, name) for name in MEASURES}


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
        Shape (N, k), k = min(m, n), each row descending.

    Raises:
        InputError: If ``M`` is not 2- or 3-dimensional, or has NaN/inf entries.
    """
    return np.linalg.svd(_as_batch(M), compute_uv=False)


def measures_from_singular_values(
    s: np.ndarray, kind: str = "velocity", rtol: float | None = None
) -> EllipsoidMeasures:
    """Return the ellipsoid measures from singular values.

    Args:
        s: Singular values, shape (N, k) (or (k,) for one sample), non-negative;
            each row is sorted descending here, so any order is accepted.
        kind: "velocity" (semi-axes sigma_i) or "force" (semi-axes 1/sigma_i).
        rtol: Relative singularity threshold: a sample is singular when
            sigma_k <= rtol * sigma_1. None means k * eps; pass
            max(m, n) * eps to match ``numpy.linalg.matrix_rank`` for an m x n matrix.

    Returns:
        The measures. A volume that is not representable as a float (for
        example of a non-singular matrix scaled by 1e-200) is 0 or inf.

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
    s = -np.sort(-s, axis=1)
    s1, sk = s[:, 0], s[:, -1]
    singular = sk <= rtol * s1  # also True for the zero matrix (s1 == 0)
    regular = ~singular

    isotropy = np.zeros(len(s))
    np.divide(sk, s1, out=isotropy, where=regular)
    condition = np.full(len(s), np.inf)
    np.divide(s1, sk, out=condition, where=regular)
    eccentricity = np.sqrt((1.0 - isotropy) * (1.0 + isotropy))

    # Volumes in log space so that intermediate products cannot over/underflow.
    log_w = np.zeros(len(s))
    np.sum(np.log(s, out=np.zeros_like(s), where=regular[:, None]), axis=1, out=log_w)
    sign = 1.0 if kind == "velocity" else -1.0
    with np.errstate(over="ignore", under="ignore"):
        volume = np.exp(np.log(unit_ball_volume(k)) + sign * log_w)
    volume[singular] = 0.0 if kind == "velocity" else np.inf
    return EllipsoidMeasures(
        yoshikawa=volume,
        condition=condition,
        isotropy=isotropy,
        eccentricity=eccentricity,
        singular=singular,
    )


def ellipsoid_measures(M: np.ndarray, kind: str = "velocity") -> EllipsoidMeasures:
    """Return the measures of the velocity or force ellipsoid of each matrix.

    Args:
        M: Shape (N, m, n), or a single (m, n) matrix.
        kind: "velocity" (the MVE of J, or the MPE with M = J K^-1) or
            "force" (the MFE of J).

    Returns:
        The measures; singularity uses rtol = max(m, n) * eps, as matrix_rank.

    Raises:
        InputError: On a bad shape, non-finite entries or an unknown kind.
    """
    _check_kind(kind)
    arr = _as_batch(M)
    rtol = max(arr.shape[1:]) * np.finfo(float).eps
    return measures_from_singular_values(np.linalg.svd(arr, compute_uv=False), kind, rtol)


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


# --- the fast path: closed forms where they are exact, the SVD elsewhere ---------------------

#: Closed-form 3x3 singular values are kept only where every eigenvalue of M^T M is separated
#: from the next by more than this fraction of the largest: the trigonometric eigenvalue formula
#: loses digits like eps / gap on a nearly double eigenvalue (tests: < 1e-13 relative here).
CLOSED_FORM_GAP = 1e-2
#: ... and where sigma_1 / sigma_3 is below this: sigma_3 = |det M| / (sigma_1 sigma_2) has a
#: relative error of about eps * condition, the SVD's own accuracy.
CLOSED_FORM_COND = 1e2


#: Samples per chunk of the fast path: the temporaries of one chunk stay in cache.
CHUNK = 16384


#: sigma_1 range of the closed form: squares and cubes of the entries stay normal floats.
_CLOSED_FORM_RANGE = (1e-90, 1e90)


def _is_diagonal(arr: np.ndarray) -> bool:
    """True if every matrix of the square batch ``arr`` (N, n, n) is exactly diagonal."""
    n = arr.shape[1]
    return not any(np.any(arr[:, i, j]) for i in range(n) for j in range(n) if i != j)


def _sort_desc(cols: list[np.ndarray]) -> list[np.ndarray]:
    """Per sample, the values of ``cols`` (k arrays) in descending order (a sorting network)."""
    if len(cols) == 1:
        return cols
    if len(cols) == 2:
        a, b = cols
        return [np.maximum(a, b), np.minimum(a, b)]
    if len(cols) == 3:
        a, b, c = cols
        hi, lo = np.maximum(a, b), np.minimum(a, b)
        top, mid = np.maximum(hi, c), np.minimum(hi, c)
        return [top, np.maximum(lo, mid), np.minimum(lo, mid)]
    return list(-np.sort(-np.stack(cols, axis=1), axis=1).T)


def _det3(a) -> np.ndarray:
    """det of a 3x3 batch given as a[i][j] arrays (cofactor expansion along the first row)."""
    return (
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
        - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
        + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    )


def det3(M: np.ndarray) -> np.ndarray:
    """Signed determinants of a (N, 3, 3) batch, written out (numpy's det costs ~0.3 us each)."""
    a = [[M[:, i, j] for j in range(3)] for i in range(3)]
    return _det3(a)


def _closed_form_3x3(a) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Singular values of 3x3 matrices given as a[i][j] arrays of shape (N,), with the mask of
    the samples where the closed form is trusted (see CLOSED_FORM_GAP, CLOSED_FORM_COND).

    Eigenvalues l1 >= l2 >= l3 of A = M^T M by the trigonometric formula for symmetric 3x3
    matrices (Smith 1961), sigma_1,2 = sqrt(l1,2), and sigma_3 = |det M| / (sigma_1 sigma_2):
    det M has a small relative error where sqrt(l3) would lose digits to cancellation.
    Returns ``([s1, s2, s3], det M, ok)``.
    """
    with np.errstate(all="ignore"):  # out-of-range samples are caught by the mask below
        return _closed_form_3x3_unchecked(a)


def _closed_form_3x3_unchecked(a):
    A = {}
    for i in range(3):
        for j in range(i, 3):
            A[i, j] = a[0][i] * a[0][j] + a[1][i] * a[1][j] + a[2][i] * a[2][j]
    a01, a02, a12 = A[0, 1], A[0, 2], A[1, 2]
    q = (A[0, 0] + A[1, 1] + A[2, 2]) / 3.0
    d0, d1, d2 = A[0, 0] - q, A[1, 1] - q, A[2, 2] - q
    off = a01 * a01 + a02 * a02 + a12 * a12
    p2 = (d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * off) / 6.0
    p = np.sqrt(p2)
    detB = d0 * (d1 * d2 - a12 * a12) - a01 * (a01 * d2 - a12 * a02) + a02 * (a01 * a12 - d1 * a02)
    r = detB / (2.0 * p2 * p)
    r = np.clip(np.nan_to_num(r, nan=1.0), -1.0, 1.0)
    c, s = cos_sin(np.arccos(r) / 3.0)  # phi in [0, pi/3]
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


def singular_values_fast(M: np.ndarray) -> np.ndarray:
    """Singular values of each matrix of a batch, descending, as :func:`singular_values` but
    by closed forms where they are exact and with the SVD elsewhere.

    - an exactly diagonal square matrix: |diagonal| sorted (exact);
    - a 3x3 matrix: :func:`_closed_form_3x3` where trusted, the SVD elsewhere;
    - any other shape: the SVD.

    Agrees with :func:`singular_values` to ~1e-13 relative (tests: ``tests/test_batch.py``).

    Returns:
        Shape (N, k), k = min(m, n).
    """
    return singular_values_and_det(M)[0]


def singular_values_and_det(
    M: np.ndarray, chunk: int = CHUNK
) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`singular_values_fast` and, for a square batch, the signed determinants (the
    closed form where trusted, ``numpy.linalg.det`` elsewhere; None if not square).

    Works through chunks of ``chunk`` samples; the singular values returned are an (N, k) view
    of a (k, N) buffer.
    """
    arr = np.asarray(M, dtype=float) if isinstance(M, np.ndarray) else _as_batch(M)
    if arr.ndim != 3 or arr.shape[1] == 0 or arr.shape[2] == 0:
        arr = _as_batch(M)
    N, m, n = arr.shape
    k = min(m, n)
    S = np.empty((k, N))
    det = np.empty(N) if m == n else None
    diagonal = m == n and _is_diagonal(arr)
    for sl in chunks(N, chunk):
        sub = arr[sl]
        d = [sub[:, i, i] for i in range(n)] if diagonal else None
        # the off-diagonal zeros of a diagonal batch are finite: only its diagonal is checked
        finite = all(np.isfinite(x).all() for x in d) if diagonal else np.isfinite(sub).all()
        if not finite:
            _as_batch(M)  # raises InputError naming the first bad sample
        if diagonal:
            S[:, sl] = _sort_desc([np.abs(x) for x in d])
            prod = d[0]
            with np.errstate(over="ignore", under="ignore"):  # inf or 0, as numpy's det
                for x in d[1:]:
                    prod = prod * x
            det[sl] = prod
        elif (m, n) == (3, 3):
            a = [[sub[:, i, j] for j in range(3)] for i in range(3)]
            sv, dt, ok = _closed_form_3x3(a)
            S[:, sl] = sv
            det[sl] = dt
            bad = np.flatnonzero(~ok)
            if len(bad):
                S[:, sl.start + bad] = np.linalg.svd(sub[bad], compute_uv=False).T
                with np.errstate(over="ignore", under="ignore"):
                    det[sl.start + bad] = np.linalg.det(sub[bad])
        else:
            S[:, sl] = np.linalg.svd(sub, compute_uv=False).T
            if det is not None:
                with np.errstate(over="ignore", under="ignore"):
                    det[sl] = np.linalg.det(sub)
    return S.T, det


def measures_from_sorted(
    s: np.ndarray, kind: str = "velocity", rtol: float | None = None, chunk: int = CHUNK
) -> EllipsoidMeasures:
    """:func:`measures_from_singular_values` for rows already sorted descending, without the
    sort and, where no product can over- or underflow, without the logarithms. Equal to it
    within a few ulps."""
    _check_kind(kind)
    return _from_sorted(s, (kind,), rtol, chunk)[0]


def _from_sorted(
    s: np.ndarray, kinds: tuple[str, ...], rtol: float | None, chunk: int
) -> list[EllipsoidMeasures]:
    """:func:`measures_from_sorted` of each of ``kinds``: condition, isotropy, eccentricity
    and singular do not depend on the kind, so the results share those arrays."""
    N, k = s.shape
    if rtol is None:
        rtol = k * np.finfo(float).eps
    out = {name: np.empty(N) for name in ("condition", "isotropy", "eccentricity")}
    volumes = [np.empty(N) for _ in kinds]
    singular = np.empty(N, dtype=bool)
    c = unit_ball_volume(k)
    bound = 10.0 ** (290 // k)  # a product of k factors within [1/bound, bound] is safe
    for sl in chunks(N, chunk):
        s1, sk = s[sl, 0], s[sl, -1]
        sing = sk <= rtol * s1
        singular[sl] = sing
        if sing.any():
            regular = ~sing
            iso = np.zeros(len(s1))
            np.divide(sk, s1, out=iso, where=regular)
            cond = np.full(len(s1), np.inf)
            np.divide(s1, sk, out=cond, where=regular)
        else:
            iso, cond = sk / s1, s1 / sk
        out["isotropy"][sl], out["condition"][sl] = iso, cond
        out["eccentricity"][sl] = np.sqrt((1.0 - iso) * (1.0 + iso))
        safe = (sk > 1.0 / bound) & (s1 < bound)
        with np.errstate(over="ignore", under="ignore"):  # unsafe samples are redone below
            prod = s1 * s[sl, 1] if k > 1 else s1.copy()
            for i in range(2, k):
                prod *= s[sl, i]
        unsafe = np.flatnonzero(~safe)
        for kind, volume in zip(kinds, volumes, strict=True):
            with np.errstate(over="ignore", under="ignore"):
                vol = c * prod if kind == "velocity" else c / np.where(safe, prod, 1.0)
            if len(unsafe):
                vol[unsafe] = measures_from_singular_values(s[sl][unsafe], kind, rtol).yoshikawa
            vol[sing] = 0.0 if kind == "velocity" else np.inf
            volume[sl] = vol
    return [EllipsoidMeasures(yoshikawa=v, singular=singular, **out) for v in volumes]


def ellipsoid_measures_fast(s: np.ndarray, shape: tuple[int, int], kind: str = "velocity"):
    """:func:`ellipsoid_measures` from singular values ``s`` (N, k) sorted descending, e.g. from
    :func:`singular_values_fast`, of matrices of shape ``shape`` (m, n): the same rtol."""
    return measures_from_sorted(s, kind, max(shape) * np.finfo(float).eps)


def velocity_and_force_measures_fast(
    s: np.ndarray, shape: tuple[int, int]
) -> tuple[EllipsoidMeasures, EllipsoidMeasures]:
    """:func:`ellipsoid_measures_fast` of the velocity and the force ellipsoid of the same
    matrices in one pass; they share the kind-free arrays (condition, isotropy, eccentricity:
    the force ellipsoid's semi-axes are the reciprocals of the velocity ellipsoid's)."""
    mve, mfe = _from_sorted(s, ("velocity", "force"), max(shape) * np.finfo(float).eps, CHUNK)
    return mve, mfe
