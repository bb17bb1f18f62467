"""The circle and its joint trajectory: RK4 resolved-rate IK against the paper's arm's closed-form
inverse kinematics, time derivatives against finite differences, circle geometry and bad input."""

from __future__ import annotations

import itertools
import math
import re

import numpy as np
import pytest
from paper_arm import L1, L2, L3, fk_eq21, jacobian_eq22

from hydromanip.errors import ConfigError, TrajectoryError
from hydromanip.model.actuators import load_actuators
from hydromanip.model.arm import build_arm
from hydromanip.model.robot import DEFAULT_ACTUATORS, load_robot
from hydromanip.physics.kinematics import evaluate
from hydromanip.physics.trajectory import Circle, track


@pytest.fixture(scope="module")
def arm():
    return build_arm(load_robot(), load_actuators(DEFAULT_ACTUATORS))


@pytest.fixture(scope="module")
def circle():
    return Circle()


@pytest.fixture(scope="module")
def traj(arm, circle):
    return track(arm, circle)


def ik_closed_form(x: np.ndarray) -> np.ndarray:
    """Closed-form IK of eq. 21 with link 3 bent down (q3 > 0) and link 2 raised (q2 < 0).

    q1 = atan2(y, x); in the arm's vertical plane the 2R chain from joint 2 reaches
    (u, w) = (hypot(x, y) - l1, -z) = l2 (c2, s2) + l3 (c23, s23), so
    cos q3 = (u^2 + w^2 - l2^2 - l3^2) / (2 l2 l3), q3 = +acos(.), and
    q2 = atan2(w, u) - atan2(l3 s3, l2 + l3 c3).
    """
    x = np.atleast_2d(x)
    q1 = np.arctan2(x[:, 1], x[:, 0])
    u = np.hypot(x[:, 0], x[:, 1]) - L1
    w = -x[:, 2]
    c3 = (u**2 + w**2 - L2**2 - L3**2) / (2 * L2 * L3)
    q3 = np.arccos(c3)
    q2 = np.arctan2(w, u) - np.arctan2(L3 * np.sin(q3), L2 + L3 * np.cos(q3))
    return np.stack([q1, q2, q3], 1)


def test_closed_form_ik_inverts_eq21(arm, circle):
    rng = np.random.default_rng(21)
    # configurations in the limits with q2 < 0 and q3 > 0: the branch the closed form picks
    lo = arm.lower
    hi = np.minimum(arm.upper, [np.inf, -1e-3, np.inf])
    q = rng.uniform(lo, hi, size=(1000, 3))
    # acos/atan2 round trips: ~3e-15 rad measured (acos loses digits near the stretched elbow,
    # q3 = 10 deg); 1e-10 leaves room for that and is far below any branch or sign error
    np.testing.assert_allclose(ik_closed_form(fk_eq21(q)), q, rtol=0, atol=1e-10)
    x_ref = circle.reference(circle.times())[0]
    np.testing.assert_allclose(fk_eq21(ik_closed_form(x_ref)), x_ref, rtol=0, atol=1e-14)


# The RK4 resolved-rate loop with feedback k = 20/s keeps the drift at the 1e-11 m level on
# the default circle; docs/physics.md §4.2 asks for well under 1e-6 m, the bound checked here.
TRACK_TOL_M = 1e-6
# The closed-form IK is exact and |J^-1| <= 4.6 rad/m on the default path, so a position error
# e maps to a joint error <= 4.6 e: the measured ~1e-11 m gives ~5e-11 rad; 1e-6 rad is the
# brief's bound (a real fault, a wrong branch or drift, is >> 1e-6).
Q_TOL_RAD = 1e-6


def test_rk4_end_effector_follows_circle(arm, traj):
    x = evaluate(arm, traj.q).x
    err = np.linalg.norm(x - traj.x_ref, axis=1)
    assert err.max() < TRACK_TOL_M


def test_rk4_joint_angles_equal_closed_form_ik(traj):
    np.testing.assert_allclose(traj.q, ik_closed_form(traj.x_ref), rtol=0, atol=Q_TOL_RAD)


def test_trajectory_stays_inside_joint_limits(arm, traj):
    assert np.all(traj.q >= arm.lower) and np.all(traj.q <= arm.upper)


def _central(y: np.ndarray, h: float) -> np.ndarray:
    """Central differences in time at the interior samples, shape (N - 2, ...)."""
    return (y[2:] - y[:-2]) / (2 * h)


def _check_central_difference(y: np.ndarray, dy: np.ndarray, d3y: np.ndarray, h: float) -> None:
    """Central differences of y against its derivative dy at the interior samples.

    The error is (y[k+1] - y[k-1]) / 2h - dy[k] = h^2/6 y'''(t_k) + O(h^4). With h = 2 ms and
    |y'''| <~ 1 that is <~ 1e-6; the bound per joint is h^2/6 max|y'''| (5% margin for the
    O(h^4) term and for the finite-difference estimate d3y of y''') plus 1e-8 for RK4 drift and
    round-off (eps |y| / h ~ 1e-13). The error minus its leading term must also be < 5% of the
    bound: the mismatch is the O(h^2) truncation and nothing else.
    """
    err = _central(y, h) - dy[1:-1]
    leading = h**2 / 6 * d3y
    bound = 1.05 * np.abs(leading).max(axis=0) + 1e-8
    assert np.all(np.abs(err).max(axis=0) < bound), (np.abs(err).max(axis=0), bound)
    assert np.all(np.abs(err - leading).max(axis=0) < 0.05 * bound)
    assert bound.max() < 1e-5  # the O(h^2) level itself is small: no loose bound


def test_dq_matches_central_differences_of_q(traj, circle):
    h = 1.0 / circle.rate
    jerk = _central(traj.ddq, h)  # q''' from the analytic ddq
    _check_central_difference(traj.q, traj.dq, jerk, h)


def test_ddq_matches_central_differences_of_dq(traj, circle):
    h = 1.0 / circle.rate
    snap = (traj.ddq[2:] - 2 * traj.ddq[1:-1] + traj.ddq[:-2]) / h**2  # q'''' from ddq
    _check_central_difference(traj.dq, traj.ddq, snap, h)


def test_dq_equals_closed_form_inverse_jacobian_times_reference_velocity(traj):
    # the feedback term k (x_ref - x) is ~20/s * 1e-11 m, times |J^-1| <= 4.6 rad/m: the rates
    # agree to ~1e-9 rad/s (measured), so 1e-6 rad/s (the brief's bound) holds with margin
    dq = np.linalg.solve(jacobian_eq22(traj.q), traj.dx_ref[..., None])[..., 0]
    np.testing.assert_allclose(traj.dq, dq, rtol=0, atol=1e-6)


def _check_circle_geometry(c: Circle) -> None:
    t = c.times()
    x, dx, ddx = c.reference(t)
    n = np.asarray(c.normal, float) / np.linalg.norm(c.normal)
    rel = x - np.asarray(c.center)
    # cos/sin of the phase times unit axes: a few ulps of values ~1 m
    tol = 1e-12
    np.testing.assert_allclose(np.linalg.norm(rel, axis=1), c.radius, rtol=0, atol=tol)
    np.testing.assert_allclose(rel @ n, 0.0, rtol=0, atol=tol)
    np.testing.assert_allclose(dx @ n, 0.0, rtol=0, atol=tol)
    speed = 2 * math.pi * c.radius / c.period
    np.testing.assert_allclose(np.linalg.norm(dx, axis=1), speed, rtol=1e-12, atol=0)
    # counter-clockwise about the normal: (x - c) x dx points along +n, with |.| = r v
    np.testing.assert_allclose(np.cross(rel, dx) @ n, c.radius * speed, rtol=1e-12, atol=0)
    # uniform circular motion: centripetal acceleration v^2 / r towards the centre
    np.testing.assert_allclose(ddx, -((speed / c.radius) ** 2) * rel, rtol=0, atol=1e-12)
    assert len(t) == round(c.laps * c.period * c.rate)
    np.testing.assert_allclose(np.diff(t), 1 / c.rate, rtol=1e-9, atol=0)  # arange round-off
    assert t[0] == 0.0
    # whole laps: one step after the last sample is back at the start
    x_end = c.reference(t[-1] + 1 / c.rate)[0]
    np.testing.assert_allclose(x_end[0], x[0], rtol=0, atol=1e-12)  # sin/cos of 2 pi laps


def test_default_circle_geometry():
    c = Circle()
    assert (c.center, c.radius, c.normal, c.period, c.laps, c.rate) == (
        (0.80, 0.0, 0.0),
        0.08,
        (0.0, 0.0, 1.0),
        4.0,
        2,
        500.0,
    )
    assert len(c.times()) == 4000
    _check_circle_geometry(c)


@pytest.mark.parametrize(
    "normal", [(0.0, 1.0, 1.0), (1.0, 0.0, 0.0), (0.3, -0.2, 2.0), (0.0, 0.0, -1.0)]
)
def test_circle_geometry_with_other_normals(normal):
    _check_circle_geometry(
        Circle(center=(0.7, 0.1, -0.2), radius=0.05, normal=normal, period=3, laps=3, rate=100)
    )


def test_tilted_circle_is_tracked(arm):
    c = Circle(center=(0.75, 0.0, 0.0), radius=0.06, normal=(0.0, 1.0, 1.0), laps=1, rate=100)
    tr = track(arm, c)
    x = evaluate(arm, tr.q).x
    assert np.linalg.norm(x - tr.x_ref, axis=1).max() < TRACK_TOL_M
    # the path is really tilted: it moves in z by +-r sin(45 deg)
    assert np.ptp(tr.x_ref[:, 2]) == pytest.approx(2 * 0.06 * math.sqrt(0.5), rel=1e-3)
    np.testing.assert_allclose(tr.q, ik_closed_form(tr.x_ref), rtol=0, atol=Q_TOL_RAD)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"radius": 0.0}, "radius"),
        ({"radius": -0.1}, "radius"),
        ({"radius": float("nan")}, "radius"),
        ({"rate": 0.0}, "rate"),
        ({"rate": -500.0}, "rate"),
        ({"period": 0.0}, "period"),
        ({"laps": 0}, "laps"),
        ({"laps": 1.5}, "laps"),
        ({"center": (float("nan"), 0.0, 0.0)}, "center"),
        ({"center": (0.8, 0.0)}, "center"),
        ({"normal": (0.0, 0.0, 0.0)}, "normal"),
        ({"normal": (0.0, float("inf"), 1.0)}, "normal"),
    ],
)
def test_bad_circle_values_raise_config_error_naming_parameter(kwargs, name):
    with pytest.raises(ConfigError, match=name) as info:
        Circle(**kwargs)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("laps", [float("nan"), float("inf")])
def test_non_finite_laps_raise_config_error(laps):
    with pytest.raises(ConfigError, match="laps"):
        Circle(laps=laps)


def test_unreachable_centre_raises_trajectory_error_with_distance(arm):
    c = Circle(center=(3.0, 0.0, 0.0), laps=1, rate=50)
    # the first path point is (3.08, 0, 0); the arm's reach (joint limits aside: a circle
    # reachable only beyond them is followed and flagged infeasible) is l1 + l2 + l3, stretched
    distance = 3.08 - (L1 + L2 + L3)
    with pytest.raises(TrajectoryError, match="outside") as info:
        track(arm, c)
    found = re.search(r"is ([0-9.]+) m outside", str(info.value))
    assert found, str(info.value)
    # the message prints 4 decimals
    assert float(found.group(1)) == pytest.approx(distance, abs=1e-4)


@pytest.mark.parametrize("polish", [True, False], ids=["exact IK", "RK4"])
def test_the_tracking_reports_its_progress_increasing_to_the_end(arm, polish):
    fractions: list[float] = []
    track(arm, Circle(laps=1), polish=polish, progress=fractions.append)
    assert len(fractions) >= 2  # the phases report as they go, not only at the end
    assert all(0.0 < f <= 1.0 for f in fractions)
    assert all(b > a for a, b in itertools.pairwise(fractions))
    assert fractions[-1] == 1.0
