"""track()'s fast paths against their oracles: the closed-form dJ/dt dq against Pinocchio, the
dense output (RK4 steps longer than the sample interval, cubic Hermite q in between) against a
per-sample RK4 of the same problem, and the rate law on a batch from the batch kinematics
against the rate law sample by sample from Pinocchio."""

from __future__ import annotations

import warnings
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest
from paper_arm import fk_eq21
from test_batch import _configurations, _generic_model
from test_trajectory import ik_closed_form

from hydromanip.model.actuators import ActuatorConfig, load_actuators
from hydromanip.model.arm import build_arm
from hydromanip.model.robot import DEFAULT_ACTUATORS, load_robot
from hydromanip.physics import rate_law
from hydromanip.physics import trajectory as tj
from hydromanip.physics.batch import Chain, point_bias_acceleration
from hydromanip.physics.ik import solve_position
from hydromanip.physics.kinematics import EndEffector
from hydromanip.physics.trajectory import Circle, Task, check_reachable, samples_per_step, track
from hydromanip.studies.placement import place_circle

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@pytest.fixture(scope="module")
def arm():
    return build_arm(load_robot(), load_actuators(DEFAULT_ACTUATORS))


#: The bench's circle: 10,000 samples per lap (0.4 ms), RK4 steps of 2 ms (5 samples).
BENCH = Circle(laps=1, rate=2500.0)


@pytest.fixture(scope="module")
def q0(arm):
    return check_reachable(arm, BENCH)


@pytest.fixture(scope="module")
def dense(arm, q0):
    """RK4 with dense output (the fallback of the exact inverse kinematics, and the path of
    redundant arms and orientation rows)."""
    return track(arm, BENCH, q0=q0, polish=False)


@pytest.fixture(scope="module")
def fine(arm, q0):
    """The same problem, RK4 at every sample (the behaviour before dense output)."""
    return track(arm, BENCH, q0=q0, per_step=1, polish=False)


def _column(values, n):
    return np.stack([np.broadcast_to(np.asarray(v, float), (n,)) for v in values], axis=1)


# --- dJ/dt dq in closed form --------------------------------------------------------------


def _check_bias(model, qs, dqs, frames):
    data, chain = model.createData(), Chain(model)
    n = len(qs)
    poses = chain.poses(np.ascontiguousarray(qs.T))
    dqT = list(np.ascontiguousarray(dqs.T))
    worst = 0.0
    for fid in frames:
        joint = model.frames[fid].parentJoint
        p = chain.frame_position(poses, fid)
        mine = _column(point_bias_acceleration(chain, poses, joint, p, dqT, angular=True), n)
        lin = _column(point_bias_acceleration(chain, poses, joint, p, dqT), n)
        np.testing.assert_array_equal(lin, mine[:, :3])
        for s in range(n):
            pin.computeJointJacobiansTimeVariation(model, data, qs[s], dqs[s])
            ref = pin.getFrameJacobianTimeVariation(model, data, fid, LWA) @ dqs[s]
            pin.forwardKinematics(model, data, qs[s], dqs[s], np.zeros(model.nv))
            acc = pin.getFrameClassicalAcceleration(model, data, fid, LWA).vector
            # two independent evaluations of sums of a few dozen products of O(1) terms
            # (|dJ dq| up to ~10 here): ~1e-14 found; 1e-12 is the brief's bound
            np.testing.assert_allclose(mine[s], ref, rtol=0, atol=1e-12)
            np.testing.assert_allclose(mine[s], acc, rtol=0, atol=1e-12)
            worst = max(worst, np.abs(ref).max())
    assert worst > 1.0  # the bound is tight against the values compared


def test_bias_acceleration_equals_pinocchio_on_every_joint_type():
    # revolute (aligned and not), prismatic (aligned and not), continuous (its q a unit
    # complex number, as randomConfiguration draws it), rotated placements
    model = _generic_model()
    rng = np.random.default_rng(11)
    box = np.ones(model.nq)
    qs = np.array([pin.randomConfiguration(model, -box, box) for _ in range(40)])
    dqs = rng.normal(size=(40, model.nv)) * 2
    _check_bias(model, qs, dqs, [model.getFrameId(f"f{k}") for k in range(7)])


def test_bias_acceleration_equals_pinocchio_on_the_paper_arm(arm):
    rng = np.random.default_rng(12)
    qs = _configurations(arm, 200, 13)  # includes the near-singular ones
    dqs = rng.normal(size=(200, 3)) * 3
    _check_bias(arm.model, qs, dqs, [arm.robot.ee_id])


def test_step_rule():
    arm3 = build_arm(load_robot(), load_actuators(DEFAULT_ACTUATORS))
    assert samples_per_step(arm3, Circle()) == 1  # 500 Hz, 4 s: a step per sample (the paper)
    assert samples_per_step(arm3, BENCH) == 5  # 2 ms steps
    assert samples_per_step(arm3, Circle(rate=100)) == 1  # never longer than H_max...
    assert samples_per_step(arm3, Circle(period=1.0, rate=2500)) == 1  # period / 2000 = 0.5 ms
    assert samples_per_step(arm3, Circle(period=20.0, rate=2500)) == 5  # ... nor than 2 ms
    # a continuous joint's q (cos, sin) is no plain vector: a step per sample
    generic = SimpleNamespace(model=_generic_model())
    assert samples_per_step(generic, BENCH) == 1
    # steps of whole samples, as equal as possible, none longer than the rule's
    for n_lap, per in [(10000, 5), (9999, 5), (7, 3), (5, 5), (4, 1)]:
        nodes = tj._step_nodes(n_lap, per)
        assert nodes[0] == 0 and nodes[-1] == n_lap
        steps = np.diff(nodes)
        assert steps.min() >= 1 and steps.max() <= per and np.ptp(steps) <= 1


def test_dense_output_at_the_step_ends_is_rk4_at_the_step_rate(arm, q0, dense):
    # RK4 at 500 Hz (a step per sample) visits the same states: the same steps from the same
    # q0, references at the same times (k/500 s against 5k/2500 s: equal up to an ulp)
    coarse = track(arm, Circle(laps=1, rate=500.0), q0=q0, polish=False)
    np.testing.assert_allclose(dense.q[::5], coarse.q, rtol=0, atol=1e-14)


def test_dense_output_equals_per_sample_rk4(arm, dense, fine):
    """The dense q differs from RK4 at every sample by (i) RK4's global error at the 2 ms step
    against the 0.4 ms one (H^4: 625x apart, so (i) is the 2 ms error itself, ~5e-11 rad),
    measured at the step ends where the interpolant is exact, plus (ii) the cubic Hermite
    error between them, <= H^4/384 max|q''''| (q'''' from second differences of ddq); (i) is
    smooth in time, so between the step ends it interpolates to within 5% of its end values."""
    at_nodes = np.abs(dense.q[::5] - fine.q[::5]).max(axis=0)
    h, H = 1 / BENCH.rate, 5 / BENCH.rate
    snap = np.abs(fine.ddq[2:] - 2 * fine.ddq[1:-1] + fine.ddq[:-2]).max(axis=0) / h**2
    hermite = H**4 / 384 * snap
    diff = np.abs(dense.q - fine.q).max(axis=0)
    assert np.all(diff <= 1.05 * at_nodes + hermite), (diff, at_nodes, hermite)
    assert at_nodes.max() < 1e-10 and hermite.max() < 1e-12  # both small: no loose bound
    # the RK4 error of the 2 ms step, not the interpolant, is what is left: against the
    # closed-form IK the dense q is as good as RK4 at the paper's 2 ms (5e-11 rad found)
    exact = ik_closed_form(dense.x_ref)
    assert np.abs(dense.q - exact).max() < 1e-10
    assert np.abs(fine.q - exact).max() < 1e-12  # 0.4 ms: 625x better (8e-14 found)


def test_dense_output_tracks_at_the_default_circles_level(arm, dense):
    default = track(arm, Circle(laps=1), polish=False)
    err = np.linalg.norm(fk_eq21(dense.q) - dense.x_ref, axis=1).max()
    err_default = np.linalg.norm(fk_eq21(default.q) - default.x_ref, axis=1).max()
    assert err <= 1.05 * err_default  # found 1.55e-11 against 1.54e-11 m
    assert err < 3e-11


def test_dense_rates_are_the_rate_law_at_the_interpolated_q(dense):
    # dq = J^-1 (dx_ref + k (x_ref - x)) at each q, through the closed forms of eq. 21 and 22
    from paper_arm import jacobian_eq22

    b = dense.dx_ref + 20.0 * (dense.x_ref - fk_eq21(dense.q))
    dq = np.linalg.solve(jacobian_eq22(dense.q), b[..., None])[..., 0]
    # |J^-1| <= 4.6 rad/m, |b| ~ 0.13 m/s, and dx_ref + k x_ref is formed first (|.| ~ 16 m/s,
    # its rounding ~4e-15): ~1e-14 rad/s found
    np.testing.assert_allclose(dense.dq, dq, rtol=0, atol=1e-12)


# --- batched rate law against the per-sample one ------------------------------------------


def _per_sample_only(monkeypatch):
    """Make track() evaluate the rate law's kinematics by Pinocchio sample by sample."""
    monkeypatch.setattr(rate_law, "_batch_chain", lambda arm, task: None)


def _check_same(fast, ref):
    np.testing.assert_array_equal(fast.q, ref.q)
    # the same formulas, one batched with the closed-form dJ dq, one with Pinocchio's dJ:
    # rounding only (|dq| ~ 0.3 rad/s, |ddq| ~ 1 rad/s^2; ~1e-15 found)
    np.testing.assert_allclose(fast.dq, ref.dq, rtol=0, atol=1e-13)
    np.testing.assert_allclose(fast.ddq, ref.ddq, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(fast.damped, ref.damped)


def test_batched_rates_equal_per_sample_rates(arm, q0, dense, monkeypatch):
    _per_sample_only(monkeypatch)
    _check_same(dense, track(arm, BENCH, q0=q0, polish=False))


def test_rate_law_of_a_batch_equals_the_rate_law_of_each_sample_alone():
    # one formula for one sample and a batch: random, near-singular (damped), rank-deficient
    # and redundant Jacobians, with a posture term; the batch's SVD and the single sample's
    # run the same LAPACK routine, so rounding only
    rng = np.random.default_rng(23)
    for m, n in ((3, 3), (2, 3), (6, 6), (3, 6)):
        J = rng.normal(size=(60, m, n))
        J[:10, 0] = J[:10, 1] * (1 + 1e-6)  # s_min ~1e-6 s_max: damped
        J[10:15, :, 0] = 0.0  # rank deficient where m == n
        b, z = rng.normal(size=(60, m)), rng.normal(size=(60, n))
        inv = rate_law.damped_inverse(J)
        batch = rate_law.apply_inverse(inv, b, z)
        assert inv.damped[:10].all() and not inv.damped[15:].any()
        for k in range(len(J)):
            one = rate_law.damped_inverse(J[k : k + 1])
            assert one.damped[0] == inv.damped[k]
            alone = rate_law.apply_inverse(one, b[k : k + 1], z[k : k + 1])[0]
            # |J^+| <= 1 / (2 lambda) ~ 1e3 |J|^-1 where damped: its rounding ~1e-13
            np.testing.assert_allclose(batch[k], alone, rtol=0, atol=1e-12)


def test_the_batchs_lu_solve_equals_the_svd_inverse_it_replaces():
    # rate_law._Solver (the batch's fast path) against apply_inverse(damped_inverse(J)): 3x3
    # Jacobians from well conditioned (the LU solve) to damped and rank deficient (the SVD);
    # both are backward stable, so they differ by ~cond eps |J^+ b|
    rng = np.random.default_rng(31)
    J = rng.normal(size=(300, 3, 3))
    J[:40, 0] = J[:40, 1] * (1 + 1e-6)  # damped
    J[40:60, 0] = J[40:60, 1] * (1 + 1e-3)  # s_1 / s_3 ~ 1e3: undamped, SVD
    J[60:70, :, 0] = 0.0  # rank deficient
    J[70:80] *= 1e-9  # small but well conditioned: scale free
    b = rng.normal(size=(300, 3))
    inv = rate_law.damped_inverse(J)
    solver = rate_law._Solver(J)
    assert np.array_equal(solver.damped, inv.damped) and solver.easy[80:].sum() > 150
    assert not solver.easy[:70].any()
    plain, fast = rate_law.apply_inverse(inv, b), solver(b)
    s = np.linalg.svd(J, compute_uv=False)
    cond = s[:, 0] / np.maximum(s[:, -1], 1e-300)
    bound = 16 * np.finfo(float).eps * cond * np.linalg.norm(plain, axis=1)
    assert (np.linalg.norm(fast - plain, axis=1) <= bound)[solver.easy].all()
    assert np.array_equal(fast[~solver.easy], plain[~solver.easy])  # the same SVD there


def test_undamped_rate_law_is_the_pseudo_inverse():
    # the SVD formula against numpy's pinv (square: the inverse) and the null-space projector
    rng = np.random.default_rng(24)
    J, b, z = rng.normal(size=(40, 3, 5)), rng.normal(size=(40, 3)), rng.normal(size=(40, 5))
    inv = rate_law.damped_inverse(J)
    assert not inv.damped.any()
    Jp = np.linalg.pinv(J)
    ref = (Jp @ b[..., None])[..., 0] + z - (Jp @ J @ z[..., None])[..., 0]
    np.testing.assert_allclose(rate_law.apply_inverse(inv, b, z), ref, rtol=0, atol=1e-12)


def test_planar_arm_batched_rates_equal_per_sample_rates(monkeypatch):
    # a square 2-row position task (xy) of a 2-DOF arm
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        two = build_arm(load_robot("asr_twodof"), ActuatorConfig())
        task = Task("xy")
        circle = place_circle(two, Circle(laps=1, rate=1000.0, normal=(0, 0, 1)), task).circle
    assert samples_per_step(two, circle) == 2
    fast = track(two, circle, task)
    _per_sample_only(monkeypatch)
    _check_same(fast, track(two, circle, task))


# --- orientation rows and redundant arms: dense q, per-sample rates -------------------------


@pytest.fixture(scope="module")
def ur5():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return build_arm(load_robot("ur5"), ActuatorConfig())


@pytest.mark.parametrize("axes", ["xyzrxryrz", "xyz"])
def test_ur5_dense_output_equals_per_sample_rk4(ur5, axes):
    task = Task(axes, length_scale=0.5)
    template = Circle(laps=1, period=2.0, rate=2000.0)
    circle = place_circle(ur5, template, task).circle
    assert samples_per_step(ur5, circle) == 2  # period / 2000 = 1 ms: 2 samples
    dense = track(ur5, circle, task)
    fine = track(ur5, circle, task, per_step=1)
    # as for the paper's arm: the 1 ms step's RK4 error at the step ends, plus the Hermite
    # error between them (H^4/384 |q''''|, with |q''''| < 1e3 rad/s^4 here: < 3e-12 rad)
    at_nodes = np.abs(dense.q[::2] - fine.q[::2]).max()
    assert np.abs(dense.q - fine.q).max() <= 1.05 * at_nodes + 3e-12
    assert at_nodes < 1e-9
    # the end effector follows the circle, and in 6D the orientation is held
    ee = EndEffector(ur5)
    poses = [ee(q) for q in dense.q[::50]]
    x = np.array([p[0] for p in poses])
    assert np.abs(x - dense.x_ref[::50]).max() < 1e-9
    if axes == "xyzrxryrz":
        R0 = poses[0][1]
        assert max(np.linalg.norm(pin.log3(R0 @ p[1].T)) for p in poses) < 1e-9


def test_batched_rates_do_not_depend_on_the_chunk_size(arm, q0, dense, monkeypatch):
    monkeypatch.setattr(tj, "CHUNK", 999)
    monkeypatch.setattr(rate_law, "CHUNK", 999)
    chunked = track(arm, BENCH, q0=q0, polish=False)
    for field in ("q", "dq", "ddq", "damped"):
        np.testing.assert_array_equal(getattr(chunked, field), getattr(dense, field))


@pytest.mark.parametrize(("period", "rate"), [(1.0, 8000.0), (8.0, 2500.0)])
def test_step_rule_keeps_other_circles_at_the_default_level(arm, period, rate):
    # RK4's error goes as (H / period)^4 x period^2 (measured): period / 2000 steps on fast
    # circles (0.5 ms here, 4 samples), 2 ms on slow ones (5 samples) stay at or below the
    # default circle's 1.5e-11 m
    c = Circle(center=(0.8, 0.0, 0.0), period=period, rate=rate, laps=1)
    tr = track(arm, c)
    assert samples_per_step(arm, c) == (4 if period == 1.0 else 5)
    err = np.linalg.norm(fk_eq21(tr.q) - tr.x_ref, axis=1).max()
    assert err < 1.6e-11
    np.testing.assert_allclose(tr.q, ik_closed_form(tr.x_ref), rtol=0, atol=1e-10)


def test_warm_started_newton_finds_the_closed_form_ik(arm):
    # the reachability check's fast path: from the previous point's solution, Gauss-Newton
    # lands on the same branch as the closed form, inside the limits; a point outside the
    # reach does not converge (the caller then runs the bounded least squares)
    c = Circle()
    x = c.reference(np.arange(24) * c.period / 24)[0]
    q = ik_closed_form(x[0])[0]
    for k in range(1, 24):
        sol = solve_position(arm, x[k], q, iterations=8)
        assert sol.converged and sol.distance < 1e-12
        q = sol.q
        # acos of the closed form near the stretched elbow: ~1e-15 rad; 1e-10 as above
        np.testing.assert_allclose(q, ik_closed_form(x[k])[0], rtol=0, atol=1e-10)
    assert not solve_position(arm, np.array([3.0, 0.0, 0.0]), q, iterations=8).converged


def test_batched_newton_equals_the_closed_form_within_the_limits(arm):
    # a batch of targets from the closed form's configurations, started 0.2 rad away: every
    # one converges to its own configuration (the branch inside the limits), and the single
    # configuration call (Pinocchio's kinematics) agrees with the batch (numpy's)
    rng = np.random.default_rng(16)
    q_true = rng.uniform(arm.lower + 0.3, arm.upper - 0.3, size=(500, 3))
    x = fk_eq21(q_true)
    start = np.clip(q_true + rng.uniform(-0.2, 0.2, size=q_true.shape), arm.lower, arm.upper)
    sol = solve_position(arm, x, start, tol=1e-12)
    ok = sol.converged
    assert ok.mean() > 0.95
    assert (sol.q >= arm.lower).all() and (sol.q <= arm.upper).all()
    # Newton's fixed point is the closed form's to the conditioning of J times rounding
    np.testing.assert_allclose(sol.q[ok], q_true[ok], rtol=0, atol=1e-9)
    one = solve_position(arm, x[0], start[0], tol=1e-12)
    np.testing.assert_allclose(one.q, sol.q[0], rtol=0, atol=1e-9)


# --- the exact inverse kinematics of every sample ------------------------------------------


@pytest.mark.parametrize("circle", [Circle(), BENCH, Circle(period=1.0, rate=200.0, laps=3)])
def test_exact_tracking_equals_the_closed_form_ik(arm, circle):
    """q against the paper arm's closed-form IK (an independent oracle): Newton iterates to
    the rounding of x (|x| ~ 1 m: ~1e-16 m), and |J^-1| <= 4.6 rad/m on these circles, so q
    is exact to ~1e-15 rad; the closed form's acos near the stretched elbow adds ~1e-15 rad.
    1e-13 rad is 500x below RK4's 5e-11 rad at 2 ms, which it replaces."""
    tr = track(arm, circle)
    np.testing.assert_allclose(tr.q, ik_closed_form(tr.x_ref), rtol=0, atol=1e-13)
    err = np.linalg.norm(fk_eq21(tr.q) - tr.x_ref, axis=1).max()
    assert err < 1e-14  # RK4 at 2 ms: 1.5e-11 m


def test_exact_tracking_rates_are_consistent_with_q(arm):
    """dq and ddq at the exact q against central differences of q and dq at 2500 Hz: the
    differences' error is h^2/6 max|d3q| (|d3q| < 3 rad/s^3 here: < 1e-7 rad/s; as much for
    ddq from |d4q| < 4 rad/s^4) plus rounding 1e-16 / h (~3e-13)."""
    tr = track(arm, BENCH)
    h = 1 / BENCH.rate
    dq_fd = (tr.q[2:] - tr.q[:-2]) / (2 * h)
    ddq_fd = (tr.dq[2:] - tr.dq[:-2]) / (2 * h)
    np.testing.assert_allclose(tr.dq[1:-1], dq_fd, rtol=0, atol=1e-7)
    np.testing.assert_allclose(tr.ddq[1:-1], ddq_fd, rtol=0, atol=1e-7)
    assert np.abs(tr.dq).max() > 0.1 and np.abs(tr.ddq).max() > 0.1  # the bounds are tight


def test_exact_tracking_equals_converged_per_sample_newton(arm):
    """Against solve_position run sample by sample from the closed form (Pinocchio's
    kinematics, not the batch's) to 1e-14 m: the same configuration to 1e-13 rad."""
    tr = track(arm, Circle(laps=1, rate=50.0))
    for k in range(0, len(tr.t), 7):
        sol = solve_position(arm, tr.x_ref[k], ik_closed_form(tr.x_ref[k])[0], tol=1e-14)
        np.testing.assert_allclose(tr.q[k], sol.q, rtol=0, atol=1e-13)


def test_a_failed_exact_ik_falls_back_to_rk4(arm, monkeypatch):
    # an exact IK that gives up (e.g. a branch change): the fine RK4 result, unchanged
    monkeypatch.setattr(tj, "_exact_ik", lambda *a: None)
    c = Circle(laps=1)
    np.testing.assert_array_equal(track(arm, c).q, track(arm, c, polish=False).q)
