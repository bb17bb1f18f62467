"""A joint log's motion chunk by chunk (physics/joint_motion.py, log_motion_chunks): the chunks
cover the log in order and, put together, are the whole log's motion (log_motion, and scipy's
Savitzky-Golay filter over the whole log), for uniform, resampled and rate-giving logs."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import savgol_filter

from hydromanip.errors import InputError
from hydromanip.model.actuators import load_actuators
from hydromanip.model.arm import build_arm
from hydromanip.model.robot import DEFAULT_ACTUATORS, load_robot
from hydromanip.physics.joint_motion import (
    CHUNK_SAMPLES,
    JointLog,
    log_motion,
    log_motion_chunks,
    sg_window,
)
from hydromanip.physics.kinematics import evaluate
from hydromanip.physics.trajectory import Task

EPS = np.finfo(float).eps
FIELDS = ("t", "q", "dq", "ddq", "x_ref", "dx_ref", "damped")


@pytest.fixture(scope="module")
def arm():
    return build_arm(load_robot(), load_actuators(DEFAULT_ACTUATORS))


def smooth_q(t: np.ndarray, seed: int) -> np.ndarray:
    """Three joints, each a mid-range angle plus three seeded sines (0.1-2 Hz), inside the
    default arm's joint limits (|q1| < 0.48, q2 in [-1.31, 0.26], q3 in [0.17, 2.44] rad)."""
    rng = np.random.default_rng(seed)
    mid, amp = np.array([0.0, -0.5, 1.3]), np.array([0.12, 0.2, 0.3])
    f, phase = rng.uniform(0.1, 2.0, (3, 3)), rng.uniform(0, 2 * np.pi, (3, 3))
    waves = np.sin(2 * np.pi * f[None] * t[:, None, None] + phase[None]).sum(axis=2)
    return mid + amp * waves


def sg_tolerance(q: np.ndarray, window: int, rate: float, k: int) -> float:
    """How far two evaluations of the same k-th Savitzky-Golay derivative may differ: each is
    a sum of ``window`` products c_j q_j / dt^k, rounded within window x eps x sum |c_j q_j|
    / dt^k; sum |c_j| <= 1.2 for degree 3 and any window >= 7 (1.17 at 7, 0.15 at 51 for
    k = 1; 0.48 and 0.009 for k = 2), and the edge fits are the same least-squares
    projection of the same window. Two of those, rounded: 4 x window x eps x max|q| / dt^k
    (at 500 Hz, window 51, |q| < 2.2 rad: 5e-11 rad/s and 2.5e-8 rad/s^2, far below what an
    overlap one sample short gets wrong, 2.5e-3 rad/s). On this machine the chunks give the
    whole log's bits; the tolerance keeps the test true on any CPU/BLAS."""
    return 4 * window * EPS * float(np.abs(q).max()) * rate**k


def assert_chunks_are_the_whole(arm, log: JointLog, chunk: int, rate: float | None = None):
    """The chunks cover [0, N) in order, each of at most ``chunk`` rows, and put together are
    log_motion's arrays: t and q bit for bit (slices of the log, or the same spline at the
    same times), dq and ddq to :func:`sg_tolerance` where differentiated (bit for bit where the
    log gives them), x_ref to 4 ulp (the same per-sample kinematics; SIMD kernels may round
    differently by position) and dx_ref = J dq to |J| times dq's tolerance; measured pressures
    bit for bit. Returns the whole trajectory and its timing."""
    whole, timing, measured = log_motion(arm, log, rate)
    motion = log_motion_chunks(arm, log, rate, chunk=chunk)
    assert motion.timing == timing and motion.samples == len(whole.t)
    parts = list(motion.chunks())
    sizes = [len(tr.t) for tr, _ in parts]
    assert sum(sizes) == motion.samples and max(sizes) <= chunk
    assert len(parts) == -(-motion.samples // chunk)
    cat = {f: np.concatenate([getattr(tr, f) for tr, _ in parts]) for f in FIELDS}
    for f in ("t", "q", "damped"):
        np.testing.assert_array_equal(cat[f], getattr(whole, f), err_msg=f)
    w, r = timing.window, timing.rate
    tol = {
        "dq": sg_tolerance(whole.q, w, r, 1) if log.dq is None else 0.0,
        "ddq": sg_tolerance(whole.q, w, r, 2) if log.ddq is None else 0.0,
    }
    for f in ("dq", "ddq"):
        np.testing.assert_allclose(cat[f], getattr(whole, f), rtol=0, atol=tol[f], err_msg=f)
    x_tol = 4 * EPS * np.abs(whole.x_ref).max()
    np.testing.assert_allclose(cat["x_ref"], whole.x_ref, rtol=0, atol=x_tol)
    J = evaluate(arm, whole.q).J
    dx_tol = 3 * np.abs(J).max() * tol["dq"] + 4 * EPS * np.abs(whole.dx_ref).max()
    np.testing.assert_allclose(cat["dx_ref"], whole.dx_ref, rtol=0, atol=dx_tol)
    assert all(tr.task == whole.task for tr, _ in parts)
    assert all(m.keys() == measured.keys() for _, m in parts)
    for k, v in measured.items():
        np.testing.assert_array_equal(np.concatenate([m[k] for _, m in parts]), v, err_msg=k)
    return whole, timing


@pytest.mark.parametrize(
    ("n", "chunk"),
    [
        (160, 1),  # 160 one-sample chunks: both edge fits and the interior (10 ms a chunk)
        (5000, 7),
        (5000, 25),  # half the 51-sample window
        (5000, 64),
        (5000, 1000),
        (5000, 4999),
        (5000, 5000),
        (5000, CHUNK_SAMPLES),
    ],
)
def test_chunks_of_a_uniform_log_are_its_whole_motion(arm, n, chunk):
    """q alone at 500 Hz (window 51): the whole log's derivatives are scipy's savgol_filter
    over the whole log (mode "interp"), x_ref its forward kinematics; the chunks give the same."""
    t = np.arange(n) / 500.0
    log = JointLog(t=t, q=smooth_q(t, seed=24))
    whole, timing = assert_chunks_are_the_whole(arm, log, chunk)
    assert sg_window(500.0) == 51 and timing.window == 51
    for k, f in ((1, "dq"), (2, "ddq")):  # dt: 1 / the median rate
        ref = savgol_filter(log.q, 51, 3, deriv=k, delta=1 / timing.rate, axis=0, mode="interp")
        np.testing.assert_array_equal(getattr(whole, f), ref, err_msg=f)
    np.testing.assert_array_equal(whole.x_ref, evaluate(arm, log.q).x)


@pytest.mark.parametrize("chunk", [1, 25, 1000])
def test_chunks_of_a_resampled_log_with_pressures_are_its_whole_motion(arm, chunk):
    """An irregular log (every third sample up to 1 ms late) with measured pressures, resampled
    at its median rate onto a 500 Hz grid by one spline per column over the whole log; and a
    uniform one at --rate 100 (window 11). Chunks of one sample on the first 200 rows only."""
    rng = np.random.default_rng(7)
    n = 200 if chunk == 1 else 2000
    t = np.arange(n) / 500.0
    t[1::3] += rng.uniform(0, 1e-3, len(t[1::3]))
    p = {j: 2e6 + 5e5 * np.sin(3 * t + i) for i, j in enumerate(("joint1", "joint2"))}
    log = JointLog(t=t, q=smooth_q(t, seed=5), pA=p, pB={"joint3": 1e6 + 0 * t})
    assert_chunks_are_the_whole(arm, log, chunk)
    uniform = JointLog(t=np.arange(n) / 500.0, q=smooth_q(np.arange(n) / 500.0, seed=6))
    assert_chunks_are_the_whole(arm, uniform, chunk, rate=100.0)
    motion = log_motion_chunks(arm, log, chunk=chunk)
    assert motion.timing.resampled and motion.timing.window == 51
    assert log_motion_chunks(arm, uniform, 100.0, chunk=chunk).timing.window == 11


@pytest.mark.parametrize("given_rates", ["dq", "ddq", "both"])
@pytest.mark.parametrize("chunk", [25, 1000])
def test_rates_and_pressures_of_the_log_are_sliced(arm, given_rates, chunk):
    """d_ and dd_ columns are the log's own (bit for bit, no window: 0 where both are given);
    one alone is given, the other differentiated; pA_ and pB_ columns are sliced."""
    t = np.arange(2000) / 500.0
    q = smooth_q(t, seed=11)
    rates = {"dq": np.cos(q), "ddq": -np.sin(q)}
    keep = ("dq", "ddq") if given_rates == "both" else (given_rates,)
    p = {"joint2": 3e6 + 1e5 * np.cos(t)}
    log = JointLog(t=t, q=q, pA=p, pB=p, **{k: rates[k] for k in keep})
    whole, _ = assert_chunks_are_the_whole(arm, log, chunk)
    for k in keep:
        np.testing.assert_array_equal(getattr(whole, k), rates[k])
    assert log_motion_chunks(arm, log, chunk=chunk).timing.window == (
        0 if given_rates == "both" else 51
    )


@settings(max_examples=25, deadline=None, derandomize=True)
@given(
    rate=st.sampled_from([100.0, 250.0, 500.0]),
    extra=st.integers(0, 300),
    n_chunks=st.integers(1, 12),
    seed=st.integers(0, 2**32 - 1),
)
def test_any_chunk_size_and_log_length_give_the_whole_motion(arm, rate, extra, n_chunks, seed):
    """Logs from one window (11, 25 or 51 samples) to 300 samples more, cut into 1 to 12
    chunks (chunk sizes from 1 sample to the whole log)."""
    n = sg_window(rate) + extra
    t = np.arange(n) / rate
    log = JointLog(t=t, q=smooth_q(t, seed))
    assert_chunks_are_the_whole(arm, log, -(-n // n_chunks))


def test_a_short_log_is_refused_before_any_chunk(arm):
    """The window is checked over the whole log, when the motion is made: no chunk starts."""
    t = np.arange(50) / 500.0
    with pytest.raises(InputError, match="50 rows, but differentiating q needs at least 51"):
        log_motion_chunks(arm, JointLog(t=t, q=smooth_q(t, 1)), chunk=7)
    with pytest.raises(ValueError, match="chunk must be at least 1"):
        log_motion_chunks(arm, JointLog(t=t, q=smooth_q(t, 1)), chunk=0)


def test_the_motion_states_its_timing_and_task(arm):
    t = np.arange(600) / 500.0
    task = Task()
    motion = log_motion_chunks(arm, JointLog(t=t, q=smooth_q(t, 2)), task=task)
    assert motion.samples == 600 and motion.chunk == CHUNK_SAMPLES and motion.task is task
    assert motion.timing.period == pytest.approx(599 / 500.0, rel=1e-15)
    assert not motion.timing.resampled
