"""The configuration sampler shared by placement, optimize and the map: inside the joint box,
seeded, and uniform over it."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from hydromanip.model.actuators import load_actuators
from hydromanip.model.arm import build_arm
from hydromanip.model.robot import DEFAULT_ACTUATORS, load_robot
from hydromanip.studies.sampling import configurations, joint_box


@pytest.fixture(scope="module")
def arm():
    return build_arm(load_robot(), load_actuators(DEFAULT_ACTUATORS))


def test_samples_are_uniform_inside_the_joint_box(arm):
    from scipy.stats import kstest

    q = configurations(arm, 4000, seed=3)
    lo, hi = joint_box(arm)
    assert q.shape == (4000, arm.model.nq)
    assert (q >= lo).all() and (q <= hi).all()
    for j in range(q.shape[1]):
        # Kolmogorov-Smirnov against the uniform law on the joint's range (seeded: the same
        # p-value on every machine; a sampler off by 5 % of the range gives p < 1e-6)
        assert kstest((q[:, j] - lo[j]) / (hi[j] - lo[j]), "uniform").pvalue > 1e-3


def test_samples_are_seeded(arm):
    np.testing.assert_array_equal(configurations(arm, 50, seed=1), configurations(arm, 50, 1))
    assert not np.array_equal(configurations(arm, 50, seed=1), configurations(arm, 50, seed=2))


def test_unlimited_joints_span_a_full_turn():
    # joint_box reads only the limits: an arm whose second joint has none (a continuous joint)
    limits = SimpleNamespace(lower=np.array([-1.0, -np.inf]), upper=np.array([2.0, np.inf]))
    lo, hi = joint_box(limits)
    np.testing.assert_array_equal(lo, [-1.0, -np.pi])
    np.testing.assert_array_equal(hi, [2.0, np.pi])
