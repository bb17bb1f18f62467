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
    """``n`` configurations (n, nq) of a scrambled Latin hypercube over :func:`joint_box`
    (scipy.stats.qmc, seeded): every joint's range is cut into n equal strata and each holds
    exactly one sample, so extremes of the workspace (its reach, its bounding box) are found
    with fewer samples than by independent uniform draws."""
    from scipy.stats import qmc

    lower, upper = joint_box(arm)
    unit = qmc.LatinHypercube(d=len(lower), seed=seed).random(n)
    return qmc.scale(unit, lower, upper)
