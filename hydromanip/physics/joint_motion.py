"""Joint motion given as samples (a joint log): resampling to a uniform rate, the rates and
accelerations by Savitzky-Golay differentiation, and the :class:`JointTrajectory` of the
analysis, with no inverse kinematics (docs/physics.md §4.4).

The motion comes in chunks of samples (:func:`log_motion_chunks`), so that memory does not
grow with the log beyond its own arrays (and, where it is resampled, the spline's
coefficients). A chunk [a, b) is differentiated on q[a - h : b + h] (h half the window,
clipped at the log's ends, and at least the first or last whole window near an end) and
keeps the middle: inside, the same convolution as over the whole log; within half a window of
either end, the same polynomial fitted to the first or last window. :func:`log_motion` is the
whole log as one chunk.

scipy.signal and scipy.interpolate are imported by the functions that use them: each costs
more to import than a default run (a circle) spends on any step, and only a joint log needs
them.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hydromanip._chunks import chunks
from hydromanip.errors import InputError
from hydromanip.model.arm import Arm
from hydromanip.physics.kinematics import evaluate
from hydromanip.physics.paths import check_times
from hydromanip.physics.trajectory import JointTrajectory, Task

#: Half-width of the Savitzky-Golay window [s]: the window spans 2 x 50 ms + one sample ...
SG_HALF_WIDTH = 0.05
#: ... and at least this many samples; the fitted polynomial's degree.
SG_MIN_WINDOW, SG_ORDER = 7, 3
#: Relative spread of the sample intervals below which a log counts as uniformly sampled.
UNIFORM_RTOL = 1e-6
#: Samples per chunk of :func:`log_motion_chunks`: 4x the batch evaluators' cache-sized
#: :data:`hydromanip._chunks.CHUNK`, since this is the unit that goes through the whole
#: analysis and out to a file. The per-chunk costs (two Savitzky-Golay calls with their edge
#: fits, the halo of 2 h samples: 0.08% at 500 Hz, 1.5% at 10 kHz, a row group of the output)
#: are then negligible, and the chunk's working set (~2 kB a sample through the whole
#: analysis: ~130 MB) stays a fixed cost below 10% of 150 B x 10^7 samples.
CHUNK_SAMPLES = 65536


@dataclass(frozen=True, eq=False)
class JointLog:
    """Joint samples as logged, in the arm's joint order (SI units: rad, m, Pa).

    Attributes:
        t: Sample times [s], strictly increasing, (N,).
        q: Joint positions [rad or m], (N, nq).
        dq: Joint rates [rad/s], (N, nv), or None (then differentiated).
        ddq: Joint accelerations [rad/s^2], (N, nv), or None (then differentiated).
        pA, pB: Measured cap- and rod-side pressures [Pa] by joint name, (N,) each.
        source: Where the log came from (messages).
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray | None = None
    ddq: np.ndarray | None = None
    pA: dict[str, np.ndarray] = field(default_factory=dict)
    pB: dict[str, np.ndarray] = field(default_factory=dict)
    source: str = "the joint log"


@dataclass(frozen=True)
class LogTiming:
    """How a joint log was sampled for the analysis (what the summary states); it stands
    where a run of a path has its :class:`hydromanip.physics.paths.Path`.

    Attributes:
        rate: Sampling rate of the analysis [Hz].
        log_rate: The log's median rate [Hz].
        resampled: True if the log was resampled (irregular, or another rate asked for).
        window: Savitzky-Golay window [samples] (0: the log gave dq and ddq).
        period: The log's duration [s] (an open motion: one "lap").
        source: The log.
    """

    rate: float
    log_rate: float
    resampled: bool
    window: int
    period: float
    source: str = "the joint log"

    laps = 1
    periodic = False
    name = "joint trajectory"


def sg_window(rate: float) -> int:
    """Savitzky-Golay window [samples] at ``rate`` [Hz]: 2 round(50 ms x rate) + 1, at least
    :data:`SG_MIN_WINDOW` (51 samples at 500 Hz)."""
    return max(SG_MIN_WINDOW, 2 * round(SG_HALF_WIDTH * rate) + 1)


def _check_length(n: int, rate: float, source: str) -> int:
    """The Savitzky-Golay window at ``rate`` [Hz] (:func:`sg_window`).

    Raises:
        InputError: ``n`` samples, fewer than the window.
    """
    w = sg_window(rate)
    if n < w:
        raise InputError(
            f"{source}: {n} rows, but differentiating q needs at least {w} (a "
            f"{w}-sample Savitzky-Golay window at {rate:.6g} Hz); give a longer log or the "
            "d_ and dd_ columns",
            params=("joint_trajectory",),
        )
    return w


def differentiate(
    q: np.ndarray, rate: float, source: str = "the joint log"
) -> tuple[np.ndarray, np.ndarray, int]:
    """(dq, ddq, window) of uniformly sampled ``q`` (N, n) at ``rate`` [Hz]: Savitzky-Golay
    derivatives (degree 3, window :func:`sg_window`; within half a window of either end the
    polynomial fitted to the first or last window, scipy's mode "interp").

    Raises:
        InputError: Fewer samples than the window.
    """
    from scipy.signal import savgol_filter  # heavy and optional: see the module docstring

    w = _check_length(len(q), rate, source)
    kw = dict(window_length=w, polyorder=SG_ORDER, delta=1.0 / rate, axis=0, mode="interp")
    return savgol_filter(q, deriv=1, **kw), savgol_filter(q, deriv=2, **kw), w


def _halo(a: int, b: int, n: int, window: int) -> tuple[int, int]:
    """Rows [lo, hi) of q whose :func:`differentiate` gives rows [a, b) of the whole log's: h =
    window // 2 either side, clipped at the ends, and there at least the first or last
    ``window`` rows (the fits of mode "interp"); ``n`` >= ``window``."""
    h = window // 2
    lo, hi = max(0, a - h), min(n, b + h)
    if lo == 0:
        hi = max(hi, window)
    if hi == n:
        lo = min(lo, n - window)
    return lo, hi


@dataclass(frozen=True, eq=False)
class _Grid:
    """The log's columns on the analysis grid, row ranges at a time (:func:`_grid`).

    Attributes:
        n: Samples N of the grid.
        rate: Its rate [Hz].
        log_rate: The log's median rate [Hz].
        t0: The log's first time [s].
        t: The log's times [s] (N,), or None where resampled (the grid is t0 + k / rate).
        columns: The log's arrays by name ("q", "dq", "ddq", "pA_<joint>", "pB_<joint>"),
            or where resampled their not-a-knot cubic splines (scipy CubicSpline: 4
            coefficients a sample and column, 32 bytes).
    """

    n: int
    rate: float
    log_rate: float
    t0: float
    t: np.ndarray | None
    columns: dict[str, Any]

    def times(self, lo: int, hi: int) -> np.ndarray:
        """Times [s] of rows [lo, hi) (from the log's clock)."""
        return self.t0 + np.arange(lo, hi) / self.rate if self.t is None else self.t[lo:hi]

    def rows(self, name: str, lo: int, hi: int) -> np.ndarray:
        """Rows [lo, hi) of column ``name``: a view of the log's array, or the spline there."""
        col = self.columns[name]
        return col(self.times(lo, hi)) if self.t is None else col[lo:hi]


def _rates(t: np.ndarray, rate: float | None) -> tuple[float, bool]:
    """(the median rate [Hz] of the times ``t`` [s], True if the log is analysed as logged:
    uniform, at ``rate`` or with no rate asked for)."""
    step = np.diff(t)
    median = float(np.median(step))
    uniform = np.ptp(step) <= UNIFORM_RTOL * median
    return 1.0 / median, bool(uniform and (rate is None or abs(rate * median - 1) <= UNIFORM_RTOL))


def resampled(t: np.ndarray, rate: float | None) -> bool:
    """True if a joint log of increasing times ``t`` [s] is resampled for the analysis at
    ``rate`` [Hz] (None: as logged): irregular, or another rate asked for (its splines then
    hold the log). False for fewer than 2 times, which :func:`log_motion_chunks` refuses."""
    t = np.asarray(t, float)
    return len(t) >= 2 and not _rates(t, rate)[1]


def _grid(t: np.ndarray, arrays: dict[str, np.ndarray], rate: float | None) -> _Grid:
    """The log on a uniform grid from t[0] at ``rate`` [Hz] (default the median rate), each
    array by a not-a-knot cubic spline (scipy.interpolate.CubicSpline, built once over the
    whole log); the arrays as they are where the log is already uniform at that rate."""
    from scipy.interpolate import CubicSpline  # heavy and optional: see the module docstring

    log_rate, keep = _rates(t, rate)
    rate = log_rate if rate is None else float(rate)
    t0 = float(t[0])
    if keep:
        return _Grid(len(t), log_rate, log_rate, t0, t, arrays)
    n = math.floor((t[-1] - t[0]) * rate * (1 + 1e-12)) + 1
    splines = {k: CubicSpline(t, a, axis=0) for k, a in arrays.items()}
    return _Grid(n, rate, log_rate, t0, None, splines)


@dataclass(frozen=True, eq=False)
class LogMotion:
    """The motion of a joint log, chunk by chunk (:func:`log_motion_chunks`).

    Attributes:
        timing: How the log is sampled for the analysis.
        samples: Samples N of the analysis.
        chunk: Samples per chunk of :meth:`chunks`.
        task: The task space of the trajectories.
    """

    timing: LogTiming
    samples: int
    chunk: int
    task: Task
    _arm: Arm = field(repr=False)
    _grid: _Grid = field(repr=False)

    def chunks(self) -> Iterator[tuple[JointTrajectory, dict[str, np.ndarray]]]:
        """(trajectory, measured pressures) of rows [0, chunk), [chunk, 2 chunk), ... up to
        N, each :meth:`rows`."""
        for sl in chunks(self.samples, self.chunk):
            yield self.rows(sl.start, sl.stop)

    def rows(self, a: int, b: int) -> tuple[JointTrajectory, dict[str, np.ndarray]]:
        """(trajectory, measured pressures [Pa] by "pA_<joint>", "pB_<joint>") of rows [a, b)
        (0 <= a < b <= N): t [s] from the first sample, q, dq and ddq as given or by
        :func:`differentiate` of q over :func:`_halo`, x_ref [m] the forward kinematics of q,
        dx_ref = J dq [m/s]; the rows a..b of the whole log's."""
        g, w = self._grid, self.timing.window
        lo, hi = _halo(a, b, g.n, w) if w else (a, b)
        q_halo = g.rows("q", lo, hi)
        q = q_halo[a - lo : b - lo]
        if w:
            d1, d2, _ = differentiate(q_halo, g.rate, self.timing.source)
        dq = g.rows("dq", a, b) if "dq" in g.columns else d1[a - lo : b - lo]
        ddq = g.rows("ddq", a, b) if "ddq" in g.columns else d2[a - lo : b - lo]
        kin = evaluate(self._arm, q, (0, 1, 2))
        traj = JointTrajectory(
            t=g.times(a, b) - g.t0,
            q=q,
            dq=dq,
            ddq=ddq,
            x_ref=kin.x,
            dx_ref=(kin.J @ dq[..., None])[..., 0],
            task=self.task,
            damped=np.zeros(b - a, dtype=bool),
        )
        measured = {k: g.rows(k, a, b) for k in g.columns if k.startswith(("pA_", "pB_"))}
        return traj, measured


def log_motion_chunks(
    arm: Arm,
    log: JointLog,
    rate: float | None = None,
    task: Task | None = None,
    chunk: int = CHUNK_SAMPLES,
) -> LogMotion:
    """The motion of a joint log in chunks of at most ``chunk`` samples: resampled at
    ``rate`` [Hz] where needed (:func:`_grid`), dq and ddq from the log or
    :func:`differentiate`, x_ref the forward kinematics of q and dx_ref = J dq (no path to
    follow: the tracking error is zero by definition). The log is checked here, before any
    chunk; a chunk's memory is its own rows' (and a halo's), never the whole log's.

    Raises:
        InputError: Times not increasing, fewer than 2 rows, or fewer than a Savitzky-Golay
            window where q is differentiated.
        ValueError: ``chunk`` < 1.
    """
    if chunk < 1:
        raise ValueError(f"chunk must be at least 1 sample, got {chunk}")
    t = np.asarray(log.t, float)
    check_times(t, log.source, params=("joint_trajectory",))
    if len(t) < 2:
        raise InputError(
            f"{log.source}: a joint log needs at least 2 rows, got {len(t)}",
            params=("joint_trajectory",),
        )
    arrays = {"q": log.q} | {k: v for k, v in (("dq", log.dq), ("ddq", log.ddq)) if v is not None}
    arrays |= {f"pA_{k}": v for k, v in log.pA.items()} | {f"pB_{k}": v for k, v in log.pB.items()}
    g = _grid(t, arrays, rate)
    given = "dq" in arrays and "ddq" in arrays
    window = 0 if given else _check_length(g.n, g.rate, log.source)
    timing = LogTiming(
        rate=g.rate,
        log_rate=g.log_rate,
        resampled=g.t is None,
        window=window,
        period=float(g.times(g.n - 1, g.n)[0] - g.t0),
        source=log.source,
    )
    return LogMotion(timing, g.n, chunk, task or Task(), arm, g)


def log_motion(
    arm: Arm, log: JointLog, rate: float | None = None, task: Task | None = None
) -> tuple[JointTrajectory, LogTiming, dict[str, np.ndarray]]:
    """(trajectory, timing, measured pressures) of a joint log: :func:`log_motion_chunks`
    as one chunk of all its samples."""
    motion = log_motion_chunks(arm, log, rate, task)
    traj, measured = motion.rows(0, motion.samples)
    return traj, motion.timing, measured
