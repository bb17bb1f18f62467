"""The fast paths of hydromanip.physics._fast against the plain functions they stand for: the
same results on the shapes each fast path takes and on the ones it hands back."""

from __future__ import annotations

import numpy as np
import pytest
from test_batch import _matrices

from hydromanip.physics import _fast, dynamics, measures


def _one_per_row(rng: np.random.Generator, N: int, n: int, perm: list[int]) -> np.ndarray:
    """Moment-arm matrices with one non-zero per row and column, in the columns ``perm``."""
    D = np.zeros((N, n, n))
    D[:, np.arange(n), perm] = rng.uniform(0.02, 0.2, (N, n)) * rng.choice([-1, 1], (N, n))
    return D


@pytest.mark.parametrize("perm", [[0, 1, 2], [2, 0, 1]], ids=["diagonal", "permuted"])
def test_fast_forces_and_rod_velocities_equal_the_plain_ones(perm):
    # F_i = tau_j / D_ij is the LU solve of a one-entry-per-row matrix exactly (the solve
    # divides by the pivot and subtracts zeros); v = D dq leaves out products with 0 only
    rng = np.random.default_rng(31)
    D = _one_per_row(rng, 5000, 3, perm)
    tau, dq = rng.normal(size=(5000, 3)) * 100, rng.normal(size=(5000, 3))
    np.testing.assert_array_equal(_fast.actuator_forces(D, tau), dynamics.actuator_forces(D, tau))
    np.testing.assert_array_equal(_fast.rod_velocities(D, dq), dynamics.rod_velocities(D, dq))


def test_fast_forces_and_rod_velocities_of_a_general_moment_arm_are_the_plain_ones():
    rng = np.random.default_rng(32)
    D = _one_per_row(rng, 300, 3, [0, 1, 2])
    D[7, 0, 1] = 0.05  # one sample off the pattern: the whole batch takes the plain path
    tau, dq = rng.normal(size=(300, 3)), rng.normal(size=(300, 3))
    np.testing.assert_array_equal(_fast.actuator_forces(D, tau), dynamics.actuator_forces(D, tau))
    # the plain sum (einsum) and the fast path's column sum add the same three products in
    # another order: one rounding
    np.testing.assert_allclose(
        _fast.rod_velocities(D, dq), dynamics.rod_velocities(D, dq), rtol=0, atol=1e-15
    )


@pytest.mark.parametrize("kind", ["closed form 3x3", "diagonal", "other shapes"])
def test_fast_singular_values_and_det_equal_the_plain_ones(kind):
    rng = np.random.default_rng(33)
    if kind == "closed form 3x3":
        # condition up to 1e8, (nearly) double and zero singular values, scaled by 1e-200 and
        # 1e150 (tests/test_batch.py): both of the fast path's branches
        batches = [_matrices(20000, 34)]
        _, _, ok = _fast._closed_form_3x3(batches[0])
        assert 0.05 < ok.mean() < 0.95
    elif kind == "diagonal":
        d = rng.normal(size=(2000, 3)) * 10 ** rng.uniform(-5, 5, (2000, 3))
        d[:10, 1] = 0.0
        batches = [np.zeros((2000, 3, 3))]
        batches[0][:, [0, 1, 2], [0, 1, 2]] = d
    else:
        batches = [rng.normal(size=(300, *shape)) for shape in [(2, 2), (4, 4), (3, 6), (6, 3)]]
    for M in batches:
        s_fast, det_fast = _fast.singular_values_and_det(M, chunk=7000)
        s_plain, det_plain = measures.singular_values_and_det(M, chunk=7000)
        # the closed form is as exact as the SVD: ~1e-13 relative of sigma_1 found
        scale = np.maximum(s_plain[:, :1], 1e-300)
        np.testing.assert_allclose(s_fast / scale, s_plain / scale, rtol=0, atol=1e-12)
        if det_plain is None:
            assert det_fast is None
            continue
        # a perturbation of M by eps |M| moves det M by ~eps s_1^(n-1) |dM|: compared on the
        # scale s_1^n where that is a normal float (a few eps found; 1e-13 allows n^2 of them)
        with np.errstate(over="ignore", under="ignore"):
            scale = s_plain[:, 0] ** M.shape[1]
        normal = np.isfinite(scale) & (scale > 1e-290)
        np.testing.assert_allclose(
            det_fast[normal] / scale[normal], det_plain[normal] / scale[normal], atol=1e-13
        )


def test_well_conditioned_3x3_marks_only_matrices_with_a_condition_below_the_bound():
    # the rate law solves J dq = b by LU only where this holds: never near its damping
    rng = np.random.default_rng(41)
    M = rng.normal(size=(400, 3, 3))
    M[:100, 0] = M[:100, 1] * (1 + rng.uniform(1e-8, 1e-1, size=(100, 1)))  # ill-conditioned
    M[100:120, :, 2] = 0.0  # singular
    ok = _fast.well_conditioned_3x3(M)
    s = np.linalg.svd(M, compute_uv=False)
    assert (s[ok, 0] < _fast.CLOSED_FORM_COND * s[ok, 2]).all()
    assert not ok[100:120].any() and ok[120:].sum() > 150
