"""Manipulability measures of a mapping matrix (DESIGN.md, "Measures").

For a batch of mapping matrices M (the Jacobian J for the velocity and force
ellipsoids, J K^-1 for the power ellipsoid drawn in task space) the semi-axes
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

from dataclasses import dataclass

import numpy as np
import scipy.special

from .errors import InputError

_KINDS = ("velocity", "force")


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
    return float(np.pi ** (n / 2) / scipy.special.gamma(n / 2 + 1))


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
        return {
            f"{prefix}_yoshikawa": self.yoshikawa,
            f"{prefix}_condition": self.condition,
            f"{prefix}_isotropy": self.isotropy,
            f"{prefix}_eccentricity": self.eccentricity,
        }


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
