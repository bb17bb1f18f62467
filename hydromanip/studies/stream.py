"""A run analysed in chunks, so that its memory does not grow with its length (docs/physics.md
§12.1; docs/performance.md, "Memory of a long run").

Chunks of the joint motion go through the physics (:func:`hydromanip.studies.pipeline.
analyse_trajectory`) one after the other; each chunk's timeseries columns go to a ``sink``
(the timeseries file) as they are made, and the run keeps only

- sums, extremes and counts (energies, peaks, margins, singular and infeasible samples, the
  measured pressures' differences): :class:`Run`;
- the columns the correlation analysis ranks (:data:`RANKED`), in memory or spilled to a
  directory (one raw float64 file per column, read back one column at a time);
- every k-th sample of the run for the figures and the 3D scene (k = ceil(N /
  :data:`SHOWN_SAMPLES`), feasibility as the worst of each k samples).

A drive sized from its task (a fixed pump's flow, a motor of the electric drive) is sized
from the whole run first, by a pass of the mechanics over every chunk
(:meth:`hydromanip.physics.drives.Drive.task_peaks`); a run of one chunk needs no such pass.
A run's numbers do not depend on the chunk size beyond the order of its sums (relative
differences ~1e-15).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path as FilePath
from typing import NamedTuple

import numpy as np

from hydromanip.model.arm import Arm
from hydromanip.physics.drives import LOSS_KINDS, drive_of
from hydromanip.physics.joint_motion import LogTiming
from hydromanip.physics.measures import ELLIPSOIDS, MEASURE_NAMES
from hydromanip.physics.paths import Path
from hydromanip.physics.trajectory import JointTrajectory
from hydromanip.studies.pipeline import Result, analyse_trajectory, concatenate, task_peaks

#: Samples per chunk (about 2 minutes at 500 Hz; a chunk's arrays are ~50-100 MB on a 3-joint
#: arm, so a run of up to this many samples is one chunk, as before streaming).
CHUNK_SAMPLES = 1 << 16
#: The most samples the figures and the 3D scene are made from (a figure is ~2000 pixels wide).
SHOWN_SAMPLES = 20_000
#: The columns the correlation analysis ranks: every measure, the determinants, the power.
RANKED = (*MEASURE_NAMES, "det_J", "det_KL", "P_supply")

#: A chunk of joint motion: its trajectory and its measured pressures by column name.
Chunk = tuple[JointTrajectory, dict[str, np.ndarray]]


class Sum(NamedTuple):
    """The sum of a power series [W] over the samples, and its first and last sample (the
    trapezoidal rule's ends); (n,) arrays for a series per actuator."""

    total: np.ndarray
    first: np.ndarray
    last: np.ndarray

    @classmethod
    def of(cls, x: np.ndarray) -> Sum:
        return cls(x.sum(axis=0), x[0], x[-1])

    def merge(self, later: Sum) -> Sum:
        return Sum(self.total + later.total, self.first, later.last)

    def trapezoid(self, rate: float, samples: int) -> np.ndarray:
        """The energy [J] from the first sample to the last, by the trapezoidal rule at
        ``rate`` [Hz] over ``samples`` samples (error O(dt^2); 0 for one sample)."""
        if samples < 2:
            return np.zeros_like(self.total)
        return (self.total - (self.first + self.last) / 2) / rate


@dataclass
class _Margins:
    """The merged feasibility report of the chunks (docs/physics.md §10)."""

    report: dict | None = None

    def add(self, report: dict) -> None:
        if self.report is None:
            self.report = report
            return
        old = self.report
        old["feasible"] = old["feasible"] and report["feasible"]
        old["infeasible_samples"] += report["infeasible_samples"]
        for key in ("joint_limits", "strokes", "pressures"):
            a, b = old[key], report[key]
            a["feasible"] = a["feasible"] and b["feasible"]
            a["violating_samples"] += b["violating_samples"]
            for side in ("margin_lower", "margin_upper"):
                a[side] = {k: float(np.minimum(v, b[side][k])) for k, v in a[side].items()}


@dataclass(frozen=True)
class Run:
    """What a run keeps of its samples (the summary's inputs, :mod:`hydromanip.studies.summary`).

    Attributes:
        arm: The arm.
        path: The path (a :class:`hydromanip.physics.paths.Path`) or a log's :class:`LogTiming`.
        power_pressure: "supply" or "chamber" (the P_p variant).
        samples: N.
        sums: Per power series (see :func:`_series`), its :class:`Sum`.
        peaks: Per series, its largest value [W] ((n,) for one per actuator).
        max_tracking_error: Largest |x - x_ref| [m].
        max_bernoulli_ratio: Largest K_b v^2 / P_p [-].
        feasibility: The feasibility report of the whole run.
        first_infeasible_t: Time of the first infeasible sample [s], None if there is none.
        singular: Per ellipsoid prefix, (samples where it is singular, time of the first) [s].
        q_mean: Mean joint positions [rad or m], (nq,).
        path_length: Length of the end-effector path [m].
        differences: The measured pressures' comparison (:mod:`hydromanip.studies.measured`):
            per (actuator index, "pA" or "pB") measured, the sum of the squared differences
            model - measured, the largest |difference| and their sum [Pa^2, Pa, Pa].
        inlet: Per (actuator index, "measured" or "model") with both chambers measured, the
            :class:`Sum` of the inlet hydraulic power from the measured or modelled pressures.
        measured_columns: The names of the measured pressure columns.
        sized: What was sized from the task (``Hydraulics.sized``).
        ranked: The :data:`RANKED` columns over every sample (read when looked up).
        shown: Every k-th sample of the run (k = ceil(N / SHOWN_SAMPLES)), feasibility the
            worst of each k: what the figures and the scene are made of.
    """

    arm: Arm
    path: Path | LogTiming
    power_pressure: str
    samples: int
    sums: dict[str, Sum]
    peaks: dict[str, np.ndarray]
    max_tracking_error: float
    max_bernoulli_ratio: float
    feasibility: dict
    first_infeasible_t: float | None
    singular: dict[str, tuple[int, float | None]]
    q_mean: np.ndarray
    path_length: float
    differences: dict[tuple[int, str], np.ndarray]
    inlet: dict[tuple[int, str], Sum]
    measured_columns: tuple[str, ...]
    sized: tuple[str, ...]
    ranked: Mapping[str, np.ndarray]
    shown: Result


def _series(result: Result, cols: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The power series [W] whose energies the summary gives, (N,) or (N, n) each."""
    hyd = result.hyd
    return {
        "mechanical": cols["P_mech"],
        "mechanical_absolute": np.abs(hyd.P_mech).sum(axis=1),
        "hydraulic": cols["P_hyd"],
        "pump": cols["P_pump"],
        "valve_loss": hyd.valve_loss,
        "pump_per_actuator": hyd.P_pump,
        "supply": cols["P_supply"],
        "supply_per_actuator": hyd.P_supply,
        **{f"loss_{k}": cols[f"P_loss_{k}"] for k in LOSS_KINDS},
        "electric": cols["P_electric"],
    }


def _peaks(result: Result, cols: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The series whose largest value the summary gives."""
    return {
        "mechanical": np.abs(cols["P_mech"]),
        "hydraulic": cols["P_hyd"],
        "pump": cols["P_pump"],
        "pump_per_actuator": result.hyd.P_pump,
        "supply": cols["P_supply"],
        "electric": cols["P_electric"],
    }


class _Columns(Mapping):
    """The ranked columns, chunk by chunk: kept in memory, or appended to one raw float64 file
    per column in ``spill`` and read back one column at a time."""

    def __init__(self, spill: FilePath | None):
        self._spill = spill
        self._parts: dict[str, list[np.ndarray]] = {}

    def add(self, cols: Mapping[str, np.ndarray]) -> None:
        for name in RANKED:
            x = np.ascontiguousarray(cols[name], dtype=float)
            if self._spill is None:
                self._parts.setdefault(name, []).append(x)
            else:
                with open(self._spill / f"{name}.f64", "ab") as fh:
                    x.tofile(fh)
                self._parts.setdefault(name, [])

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._parts:
            raise KeyError(name)
        if self._spill is not None:
            return np.fromfile(self._spill / f"{name}.f64", dtype=float)
        parts = self._parts[name]
        if len(parts) > 1:  # joined once, on first use
            parts[:] = [np.concatenate(parts)]
        return parts[0]

    def __iter__(self) -> Iterator[str]:
        return iter(self._parts)

    def __len__(self) -> int:
        return len(self._parts)


@dataclass
class _Reducer:
    """Folds the chunks of one run into a :class:`Run`."""

    arm: Arm
    path: Path | LogTiming
    power_pressure: str
    k: int
    ranked: _Columns
    samples: int = 0
    sums: dict[str, Sum] = field(default_factory=dict)
    peaks: dict[str, np.ndarray] = field(default_factory=dict)
    scalars: dict[str, float] = field(default_factory=dict)
    margins: _Margins = field(default_factory=_Margins)
    first_infeasible_t: float | None = None
    singular: dict[str, tuple[int, float | None]] = field(default_factory=dict)
    q_sum: np.ndarray | None = None
    last_x: np.ndarray | None = None
    differences: dict[tuple[int, str], np.ndarray] = field(default_factory=dict)
    inlet: dict[tuple[int, str], Sum] = field(default_factory=dict)
    shown: list[Result] = field(default_factory=list)
    sized: tuple[str, ...] = ()

    def add(self, result: Result, cols: dict[str, np.ndarray]) -> None:
        self.samples += len(result.traj.t)
        for name, x in _series(result, cols).items():
            s = Sum.of(x)
            self.sums[name] = self.sums[name].merge(s) if name in self.sums else s
        for name, x in _peaks(result, cols).items():
            m = x.max(axis=0)
            self.peaks[name] = np.maximum(self.peaks[name], m) if name in self.peaks else m
        err = float(np.linalg.norm(result.kin.x - result.traj.x_ref, axis=1).max())
        self._max("max_tracking_error", err)
        self._max("max_bernoulli_ratio", float(result.kb_ratio.max()))
        self.margins.add(result.feasibility)
        t, feasible = result.traj.t, result.feasible
        if self.first_infeasible_t is None and not feasible.all():
            self.first_infeasible_t = float(t[np.argmin(feasible)])
        for p in ELLIPSOIDS:
            self._singular(p, result.measures[p].singular, t)
        q_sum = result.traj.q.sum(axis=0)
        self.q_sum = q_sum if self.q_sum is None else self.q_sum + q_sum
        self._length(result.kin.x)
        self._measured(result)
        self.ranked.add(cols)
        self.shown.append(result if self.k == 1 else _every(result, self.k))
        self.sized = result.hyd.sized

    def _max(self, name: str, value: float) -> None:
        self.scalars[name] = max(self.scalars.get(name, -math.inf), value)

    def _singular(self, prefix: str, singular: np.ndarray, t: np.ndarray) -> None:
        count, first = self.singular.get(prefix, (0, None))
        if first is None and singular.any():
            first = float(t[np.argmax(singular)])
        self.singular[prefix] = (count + int(np.count_nonzero(singular)), first)

    def _length(self, x: np.ndarray) -> None:
        steps = x if self.last_x is None else np.vstack([self.last_x, x])
        length = float(np.linalg.norm(np.diff(steps, axis=0), axis=1).sum())
        self.scalars["path_length"] = self.scalars.get("path_length", 0.0) + length
        self.last_x = x[-1:].copy()

    def _measured(self, result: Result) -> None:
        """Per measured chamber: sum of squared, largest absolute and sum of differences; per
        actuator with both chambers measured, the measured and modelled inlet power's sums."""
        hyd = result.hyd
        for i, act in enumerate(self.arm.actuators):
            meas = {}
            for side, model in (("pA", hyd.pA[:, i]), ("pB", hyd.pB[:, i])):
                m = result.measured.get(f"{side}_{act.joint}")
                if m is None:
                    continue
                meas[side] = m
                d = model - m
                part = np.array([np.square(d).sum(), np.abs(d).max(), d.sum()])
                old = self.differences.get((i, side))
                if old is not None:
                    part = np.array([old[0] + part[0], max(old[1], part[1]), old[2] + part[2]])
                self.differences[(i, side)] = part
            if len(meas) == 2:
                p_in = np.where(hyd.direction[:, i] > 0, meas["pA"], meas["pB"])
                for key, x in (("measured", p_in * hyd.Q[:, i]), ("model", hyd.P_hyd[:, i])):
                    s = Sum.of(x)
                    was = self.inlet.get((i, key))
                    self.inlet[(i, key)] = s if was is None else was.merge(s)

    def finish(self) -> Run:
        report = self.margins.report
        assert report is not None and self.q_sum is not None  # at least one chunk was added
        return Run(
            arm=self.arm,
            path=self.path,
            power_pressure=self.power_pressure,
            samples=self.samples,
            sums=self.sums,
            peaks=self.peaks,
            max_tracking_error=self.scalars["max_tracking_error"],
            max_bernoulli_ratio=self.scalars["max_bernoulli_ratio"],
            feasibility=report,
            first_infeasible_t=self.first_infeasible_t,
            singular=self.singular,
            q_mean=self.q_sum / self.samples,
            path_length=self.scalars["path_length"],
            differences=self.differences,
            inlet=self.inlet,
            measured_columns=tuple(self.shown[0].measured),
            sized=self.sized,
            ranked=self.ranked,
            shown=self.shown[0] if len(self.shown) == 1 else concatenate(self.shown),
        )


def _every(result: Result, k: int) -> Result:
    """Every k-th sample of a chunk that starts at a multiple of k, feasible only where all of
    the k samples from it are."""
    rows = np.arange(0, len(result.traj.t), k)
    part = result.take(rows)
    return replace(part, feasible=np.minimum.reduceat(result.feasible, rows))


def chunk_size(samples: int, size: int | None = None) -> int:
    """The samples per chunk of a run of ``samples``: at most about ``size`` (default
    :data:`CHUNK_SAMPLES`), a multiple of the figures' stride k = ceil(samples /
    SHOWN_SAMPLES), so that every chunk starts at a shown sample."""
    size = CHUNK_SAMPLES if size is None else size
    k = max(1, -(-samples // SHOWN_SAMPLES))
    return k * max(1, size // k)


def trajectory_chunks(traj: JointTrajectory, size: int) -> Iterator[Chunk]:
    """A whole joint trajectory in consecutive chunks of ``size`` samples (views, no copy)."""
    n = len(traj.t)
    for a in range(0, n, size):
        rows = slice(a, min(n, a + size))
        yield (
            JointTrajectory(
                t=traj.t[rows],
                q=traj.q[rows],
                dq=traj.dq[rows],
                ddq=traj.ddq[rows],
                x_ref=traj.x_ref[rows],
                dx_ref=traj.dx_ref[rows],
                task=traj.task,
                damped=None if traj.damped is None else traj.damped[rows],
            ),
            {},
        )


def analyse_chunks(
    arm: Arm,
    path: Path | LogTiming,
    samples: int,
    chunks: Callable[[int], Iterable[Chunk]],
    power_pressure_variant: str = "supply",
    sink: Callable[[dict[str, np.ndarray]], None] | None = None,
    spill: FilePath | None = None,
    progress: Callable[[float], None] | None = None,
    chunk: int | None = None,
) -> Run:
    """Analyse a run of ``samples`` samples chunk by chunk (module docstring).

    Args:
        arm: The arm.
        path: Its path, or a joint log's timing.
        samples: N, the run's samples (fixes the figures' stride and the chunk size).
        chunks: ``chunks(size)`` gives the run's consecutive chunks of ``size`` samples (the
            last may be shorter); called twice for a drive sized from a run of several chunks.
        power_pressure_variant: The P_p variant, "supply" or "chamber".
        sink: Called with each chunk's timeseries columns (:meth:`Result.columns`), in order.
        spill: A directory for the ranked columns (None: kept in memory).
        progress: Told the fraction of the samples done, in [0, 1].
        chunk: About how many samples a chunk holds (:func:`chunk_size`; default
            :data:`CHUNK_SAMPLES`).
    """
    size = chunk_size(samples, chunk)
    drive = drive_of(arm)
    if samples > size:  # sized from the whole run (module docstring)
        peaks = None
        for traj, _ in chunks(size):
            p = task_peaks(arm, traj, drive)
            if p is None:
                break
            peaks = p if peaks is None else peaks.merge(p)
        drive = drive if peaks is None else drive.for_task(arm, peaks)
    k = max(1, -(-samples // SHOWN_SAMPLES))
    reducer = _Reducer(arm, path, power_pressure_variant, k, _Columns(spill))
    for traj, measured in chunks(size):
        result = analyse_trajectory(arm, path, traj, power_pressure_variant, measured, drive)
        cols = result.columns()
        if sink is not None:
            sink(cols)
        reducer.add(result, cols)
        if progress is not None:
            progress(min(1.0, reducer.samples / samples))
    return reducer.finish()


def run_of(result: Result) -> Run:
    """The :class:`Run` of a whole analysed :class:`Result` (one chunk, ranked columns in
    memory)."""
    k = max(1, -(-len(result.traj.t) // SHOWN_SAMPLES))
    reducer = _Reducer(result.arm, result.path, result.power_pressure, k, _Columns(None))
    reducer.add(result, result.columns())
    return reducer.finish()
