"""Seeded samples of an arm's configurations, spread over its joint ranges."""

from __future__ import annotations

import numpy as np

from hydromanip.model.arm import Arm


def joint_box(arm: Arm) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) of each joint coordinate: its limits, -pi and pi where it has none."""
    lower = np.where(np.isfinite(arm.lower), arm.lower, -np.pi)
    upper = np.where(np.isfinite(arm.upper), arm.upper, np.pi)
    return lower, upper


def configurations(arm: Arm, n: int, seed: int = 0) -> np.ndarray:
    """``n`` configurations (n, nq) drawn independently and uniformly over :func:`joint_box`
    by numpy's seeded generator (``np.random.default_rng(seed)``).

    Independent draws rather than a quasi-random design (scipy.stats.qmc): the users keep the
    samples that pass a test (cylinders inside their strokes, a reachable point) and take the
    extremes of those, where a Latin hypercube's strata give no guarantee (on the paper's arm
    its box of stroke-fitting positions came out narrower at 20000 samples).
    """
    lower, upper = joint_box(arm)
    return np.random.default_rng(seed).uniform(lower, upper, size=(n, len(lower)))
