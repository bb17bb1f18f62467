"""The work a command would do, estimated before it allocates anything, and the limit it keeps.

A rate, a period, a number of laps, trail ellipsoids, map configurations or a search effort
can ask for more memory than the machine has (``--rate 1e6`` once used 3.4 GB for half a
minute before a MemoryError). :func:`estimate` turns the sizes of a run, a map or a search
into bytes and seconds from per-item costs measured on the paper's 3-joint arm (stated with
each constant, scaled linearly with the joints), and :meth:`Budget.check` refuses work above
the limit with the estimate and the limit, before the work starts.

The costs are upper estimates of the peak, the command's own process and the figure processes
together, rounded up; the time is a rough guide (a 2-core machine shared with other work) and
is reported, not limited.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass

from hydromanip.errors import ConfigError

#: Peak bytes per path sample and per joint of a run analysed whole (reproduce, an optimize
#: evaluation) or of one chunk of a streamed run: ~1.6 kB per sample on the 3-joint arm (peak
#: resident memory of ``run`` as one whole result: 188 MB, 396 MB and 1.83 GB at 4000, 10^5
#: and 10^6 samples; the figure processes draw at most 20000 samples, so their memory is in
#: BASE_BYTES), rounded up.
RESULT_BYTES_PER_SAMPLE_JOINT = 700
#: Peak bytes per path sample and per joint that a streamed run holds beyond its chunk: the
#: joint log or the tracked path, and the analysis of the ranked columns one group at a time
#: (docs/performance.md, "Memory of a long run": from 10^6 to 10^7 samples on the 3-joint
#: arm, 98 B a sample of a joint log and 161 B of a circle, which holds its tracked path),
#: rounded up.
STREAM_BYTES_PER_SAMPLE_JOINT = 60
#: Peak bytes per value that the splines of a resampled joint log hold (a value: one row of
#: one column of q, dq, ddq, pA, pB): the cubic's four float64 coefficients, rounded up
#: (a 10^6-row log resampled at 400 Hz: +120 MB over the log analysed as logged).
SPLINE_BYTES_PER_VALUE = 40
#: Seconds per path sample and per joint of a run (~40 us per sample on the 3-joint arm: 39 s
#: at 10^6 samples), rounded up.
RUN_SECONDS_PER_SAMPLE_JOINT = 2e-5
#: Bytes per trail ellipsoid frame of the 3D scene, its page included (~3.8 kB measured for
#: the scene of 20000 frames, twice that for ellipsoids.html), and seconds (~45 us measured).
TRAIL_BYTES_PER_FRAME = 8_000
TRAIL_SECONDS_PER_FRAME = 1e-4
#: Peak bytes per map configuration (42 bytes of outputs, ~43 measured for 10^7 configurations;
#: the heatmaps and map.npz round it up) and seconds (0.5-1.6 us measured: joint, xz grid).
MAP_BYTES_PER_CONFIGURATION = 64
MAP_SECONDS_PER_CONFIGURATION = 2e-6
#: Bytes kept per optimize evaluation (its candidate's measures, margins and energies).
OPTIMIZE_BYTES_PER_EVALUATION = 4_000
#: Fixed cost of a command (the interpreter, numpy, scipy, Pinocchio, pyarrow; matplotlib in
#: each of the two figure processes): ~250 MB + 2 x 150-185 MB measured for ``run`` at 24000
#: samples (a forked process's resident set counts the pages it shares with the command, so
#: the sum over-counts: an upper bound, as the budget should be).
BASE_BYTES = 768 * 2**20
#: The default limit: half the machine's memory, at most this [MiB].
DEFAULT_LIMIT_MB = 4096


def machine_memory() -> int | None:
    """The machine's physical memory [bytes], or None where it cannot be read."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return None


def default_limit_mb() -> float:
    """The default limit [MiB]: half the machine's memory, at most :data:`DEFAULT_LIMIT_MB`."""
    total = machine_memory()
    if not total:
        return float(DEFAULT_LIMIT_MB)
    return float(min(DEFAULT_LIMIT_MB, total // 2 // 2**20))


class BudgetError(ConfigError):
    """The work asked for needs more memory than the limit.

    Attributes:
        budget: The :class:`Budget` of the work.
        limit: The limit [bytes].
    """

    def __init__(self, message: str, budget: Budget, limit: float, params: Iterable[str] = ()):
        self.budget = budget
        self.limit = limit
        super().__init__(message, params=params)


@dataclass(frozen=True)
class Budget:
    """The estimated cost of a command's work.

    Attributes:
        what: The work, in words ("8000 path samples of a 3-joint arm").
        bytes: Estimated peak memory [bytes].
        seconds: Rough time [s].
        params: The parameters that set the size (for the message's options).
    """

    what: str
    bytes: float
    seconds: float
    params: tuple[str, ...] = ()

    def check(self, limit_mb: float) -> Budget:
        """Return self if :attr:`bytes` is within ``limit_mb``, else raise.

        Raises:
            BudgetError: Above the limit; the message gives the estimate and the limit.
        """
        limit = limit_mb * 2**20
        if self.bytes <= limit:
            return self
        raise BudgetError(
            f"{self.what} would need about {_size(self.bytes)} of memory and "
            f"{_time(self.seconds)}, above the limit of {_size(limit)}; ask for less work, or "
            "raise the limit (max_memory)",
            budget=self,
            limit=limit,
            params=(*self.params, "max_memory"),
        )


def _size(n: float) -> str:
    for unit, scale in (("TiB", 2**40), ("GiB", 2**30)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n / 2**20:.3g} MiB"


def _time(s: float) -> str:
    if s >= 86400 * 365:
        return f"{s / (86400 * 365):.3g} years"
    if s >= 3600:
        return f"{s / 3600:.3g} h"
    return f"{s:.3g} s"


#: The parameters that set the samples of a run along the circle, and of a waypoint path or a
#: joint log (their own length, or its resampling rate).
CIRCLE_SIZES, OWN_PATH_SIZES = ("rate", "period", "laps"), ("rate",)


def run_budget(
    samples: float,
    joints: int,
    trail: float = 0,
    sizes: tuple[str, ...] = CIRCLE_SIZES,
    chunk: float | None = None,
    spline_values: float = 0,
) -> Budget:
    """The cost of a run of ``samples`` path samples (laps x period x rate, a float so that an
    absurd product cannot overflow) of a ``joints``-joint arm with ``trail`` trail frames;
    ``sizes`` names the parameters that set the samples (for the message's options).

    Analysed in chunks of ``chunk`` samples (None: the whole run at once), a run costs one
    chunk as a whole result plus :data:`STREAM_BYTES_PER_SAMPLE_JOINT` a sample; a resampled
    joint log's splines hold ``spline_values`` values."""
    per = max(joints, 1)
    what = f"{_count(samples)} path samples of a {joints}-joint arm"
    if trail:
        what += f" and {_count(trail)} trail ellipsoids"
    if chunk is None:
        held = samples * per * RESULT_BYTES_PER_SAMPLE_JOINT
    else:
        held = min(samples, chunk) * per * RESULT_BYTES_PER_SAMPLE_JOINT
        held += samples * per * STREAM_BYTES_PER_SAMPLE_JOINT
    return Budget(
        what,
        BASE_BYTES + held + spline_values * SPLINE_BYTES_PER_VALUE + trail * TRAIL_BYTES_PER_FRAME,
        samples * per * RUN_SECONDS_PER_SAMPLE_JOINT + trail * TRAIL_SECONDS_PER_FRAME,
        (*sizes, "trail") if trail else sizes,
    )


def trail_budget(trail: float) -> Budget:
    """The cost of ``trail`` trail ellipsoid frames of a scene shown again (``view``)."""
    return Budget(
        f"{_count(trail)} trail ellipsoids",
        BASE_BYTES + trail * TRAIL_BYTES_PER_FRAME,
        trail * TRAIL_SECONDS_PER_FRAME,
        ("trail",),
    )


def map_budget(configurations: float) -> Budget:
    """The cost of a workspace map of ``configurations`` configurations."""
    return Budget(
        f"a map of {_count(configurations)} configurations",
        BASE_BYTES + configurations * MAP_BYTES_PER_CONFIGURATION,
        configurations * MAP_SECONDS_PER_CONFIGURATION,
        ("n",),
    )


def optimize_budget(
    evaluations: float, samples_per_evaluation: float, joints: int, workers: int
) -> Budget:
    """The cost of a placement search of at most ``evaluations`` evaluations of
    ``samples_per_evaluation`` samples each, ``workers`` of them at a time."""
    per = max(joints, 1) * RESULT_BYTES_PER_SAMPLE_JOINT
    return Budget(
        f"a search of up to {_count(evaluations)} evaluations of {_count(samples_per_evaluation)} "
        "samples",
        BASE_BYTES * max(workers, 1)
        + evaluations * OPTIMIZE_BYTES_PER_EVALUATION
        + max(workers, 1) * samples_per_evaluation * per,
        evaluations * samples_per_evaluation * max(joints, 1) * RUN_SECONDS_PER_SAMPLE_JOINT,
        ("grid", "popsize", "maxiter", "refine", "index_refine", "search_rate"),
    )


def search_evaluations(
    grid: int, popsize: int, maxiter: int, refine: int, index_refine: int, dims: int, indices: int
) -> float:
    """Most evaluations of a placement search: the (x, z) grid, the differential evolution
    (popsize x dims per generation, maxiter + 1 generations), the refinement of energy and two
    refinements of each of ``indices`` index optima."""
    evolution = popsize * dims * (maxiter + 1.0)
    return float(grid) ** 2 + evolution + refine + 2.0 * index_refine * indices


def _count(n: float) -> str:
    return f"{n:,.0f}" if n < 1e15 else f"{n:.3g}"
