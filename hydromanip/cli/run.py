"""``hydromanip run`` (and ``scripts/run_circle.py``): analyse a circular end-effector path,
waypoints (--path) or a joint log (--joint-trajectory)."""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

from hydromanip.cli.common import (
    DEFAULT_OUT,
    add_arm_options,
    add_budget_option,
    add_circle_options,
    add_out_option,
    add_path_options,
    add_task_options,
    add_viewer_options,
    circle_of_options,
    load_arm,
    log_rate,
    memory_limit,
    path_from_args,
    place_from_options,
    run_config,
)
from hydromanip.cli.view import check_viewer_options, scene, show

if TYPE_CHECKING:
    from hydromanip._progress import StagedBar
    from hydromanip.model.arm import Arm
    from hydromanip.physics.joint_motion import LogTiming
    from hydromanip.physics.paths import Path as TaskPath
    from hydromanip.studies.pipeline import Result
    from hydromanip.studies.stream import Chunk
    from hydromanip.viz.scene import Scene

#: The columns that may hold inf (the measures and determinants at a singular pose); NaN is
#: never written.
INFINITE_COLUMNS = ("mve_", "mfe_", "mpe_", "det_")


def add_options(p: argparse.ArgumentParser) -> None:
    add_arm_options(p)
    add_circle_options(p)
    add_path_options(p)
    add_task_options(p)
    add_out_option(p, DEFAULT_OUT)
    p.add_argument(
        "--no-viewer",
        action="store_true",
        help="do not start the Meshcat viewer (files, ellipsoids.html included, are still "
        "written; Meshcat is never loaded)",
    )
    add_viewer_options(p)
    add_budget_option(p)
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p.add_argument(
        "--format",
        choices=("csv", "parquet"),
        default="csv",
        help="file format of the timeseries: timeseries.csv (default) or timeseries.parquet "
        "(columnar, for pandas or polars)",
    )
    p.add_argument(
        "--strict",
        action="store_true",
        help="make a violated joint limit, stroke or pressure bound an error (exit 2, nothing "
        "written) instead of a warning",
    )


#: Seconds before the progress bar of ``run`` appears: a shorter run shows none.
BAR_DELAY_S = 2.0
#: Rough times of the stages of ``run`` [s] (measured on a shared 2-core machine: loading an
#: example-robot-data arm 1.4 s, placing its circle 0.1-1.5 s, the analysis 0.1-0.3 ms per
#: sample, files and figures ~1.5 s plus ~20 us per sample): the weights of its progress bar.
_ROBOT_S, _PLACE_S, _ANALYSIS_S_PER_SAMPLE, _FILES_S, _FILES_S_PER_SAMPLE = (
    1.0,
    1.0,
    2e-4,
    1.5,
    2e-5,
)


def _stages(args: argparse.Namespace):
    """The stages of a run's progress bar, weighted before the robot is loaded (by the circle
    options' samples: a path's or log's own length is not known yet)."""
    from hydromanip._progress import Stage

    samples = args.period * args.rate * args.laps
    return [
        Stage("robot", 1, _ROBOT_S),
        Stage("placement", 1, _PLACE_S),
        Stage("analysis", 1, samples * _ANALYSIS_S_PER_SAMPLE),
        Stage("files and figures", 4, _FILES_S + samples * _FILES_S_PER_SAMPLE),
    ]


class Motion(NamedTuple):
    """The joint motion of a run, before the physics: what :func:`analyse_chunks` reads.

    Attributes:
        arm: The arm.
        config: The run's configuration as its summary records it.
        path: The path, or a joint log's timing.
        samples: Its samples.
        chunks: ``chunks(size)``: its consecutive chunks of ``size`` samples.
    """

    arm: Arm
    config: dict
    path: TaskPath | LogTiming
    samples: int
    chunks: Callable[[int], Iterable[Chunk]]


def motion(args: argparse.Namespace, bar: StagedBar | None = None, whole: bool = False) -> Motion:
    """The joint motion of the options: the arm loaded, the work budgeted (for an analysis in
    chunks, or ``whole``), a circle placed and a path tracked (the analysis stage's first
    half), or a joint log's motion in chunks; ``bar``: a progress bar of :func:`_stages` (or
    None)."""
    _start(bar, "robot")
    arm, config = load_arm(args)
    from hydromanip.physics.joint_motion import JointLog
    from hydromanip.physics.trajectory import Task, track
    from hydromanip.studies.budget import OWN_PATH_SIZES, run_budget

    task = Task(args.task_axes, args.length_scale)
    own = path_from_args(args, arm)
    trail = getattr(args, "trail", 0)  # reproduce reuses this analysis and draws no scene
    if isinstance(own, JointLog):
        return _log_motion(args, arm, config, task, own, whole)
    path: TaskPath
    source: dict
    if own is not None:
        path, source = own, {"path": own.source, "closed": own.periodic, "rate_Hz": own.rate}
        samples = path.laps * float(path.samples_per_lap)
        budget = run_budget(samples, arm.n, trail, OWN_PATH_SIZES, _chunk(samples, whole))
        budget.check(memory_limit(args))
    else:
        circle, center_given, radius_given = circle_of_options(args, config)
        samples = circle.laps * float(circle.samples_per_lap)  # the circle checked its numbers
        run_budget(samples, arm.n, trail, chunk=_chunk(samples, whole)).check(memory_limit(args))
        _start(bar, "placement")
        circle, placement = place_from_options(arm, task, circle, center_given, radius_given)
        if placement is not None and not args.quiet:
            c = ", ".join(f"{v:.3f}" for v in circle.center)
            _write(bar, f"circle placed at ({c}) m, radius {circle.radius:.3f} m")
        path, source = circle, {"circle": circle}
        source["placement"] = placement.as_dict() if placement else None
    _start(bar, "analysis")
    from hydromanip.studies.stream import trajectory_chunks

    traj = track(arm, path, task, progress=_scaled(bar, 0.0, 0.5))
    summary_config = run_config(args, arm, config, task, **source)
    return Motion(arm, summary_config, path, len(traj.t), lambda n: trajectory_chunks(traj, n))


def _chunk(samples: float, whole: bool) -> float | None:
    """The samples analysed at once (None: all of them) of a run of ``samples``."""
    from hydromanip.studies.stream import chunk_size

    return None if whole else chunk_size(int(min(samples, 2**62)))


def _log_motion(args, arm, config, task, log, whole: bool) -> Motion:
    """The :class:`Motion` of a joint log, resampled at --rate if given, else as logged."""
    from hydromanip.physics.joint_motion import log_motion_chunks, resampled
    from hydromanip.studies.budget import OWN_PATH_SIZES, run_budget

    rate = log_rate(args)
    samples = len(log.t) if rate is None else (log.t[-1] - log.t[0]) * rate + 1
    trail = getattr(args, "trail", 0)
    columns = sum(a.shape[1] for a in (log.q, log.dq, log.ddq) if a is not None)
    columns += len(log.pA) + len(log.pB)
    splined = len(log.t) * columns if resampled(log.t, rate) else 0
    chunk = _chunk(samples, whole)
    budget = run_budget(samples, arm.n, trail, OWN_PATH_SIZES, chunk, splined)
    budget.check(memory_limit(args))
    lm = log_motion_chunks(arm, log, rate, task)
    source = {"joint_trajectory": log.source, "joint_units": args.joint_units}
    summary_config = run_config(args, arm, config, task, **source)

    def chunks(size: int) -> Iterator[Chunk]:
        return (lm.rows(a, min(a + size, lm.samples)) for a in range(0, lm.samples, size))

    return Motion(arm, summary_config, lm.timing, lm.samples, chunks)


def analyse(args: argparse.Namespace) -> tuple[Result, dict]:
    """The whole analysed run of the options as one :class:`Result` (what ``reproduce`` reads
    of the paper's circle), and its configuration."""
    from hydromanip.studies.checks import check_result
    from hydromanip.studies.pipeline import analyse_trajectory, concatenate

    m = motion(args, whole=True)
    parts = [
        analyse_trajectory(m.arm, m.path, traj, args.power_pressure, measured)
        for traj, measured in m.chunks(m.samples)
    ]
    result = concatenate(parts)
    check_result(result, strict=args.strict)
    return result, m.config


def _scaled(bar, start: float, share: float):
    """A progress callback filling ``share`` of the analysis stage of ``bar`` from ``start``
    (None: no bar)."""
    return None if bar is None else lambda f: bar.advance_to(start + share * f)


def _start(bar, stage: str) -> None:
    if bar is not None:
        bar.start(stage)


def _write(bar, line: str) -> None:
    """Print ``line`` above the progress bar (if any)."""
    if bar is None:
        print(line)
    else:
        bar.write(line)


class _FiniteColumns:
    """The check of every chunk's columns before it is written (no NaN, inf only in the
    measures; :func:`hydromanip.io.output.check_values`), with the rule for a column NaN at
    every sample (a quantity the drive does not have) over the whole run: a column all NaN in
    one chunk must be all NaN in every chunk."""

    def __init__(self):
        self.nan: set[str] | None = None

    def __call__(self, columns: dict) -> None:
        import numpy as np

        from hydromanip.errors import OutputError
        from hydromanip.io.output import check_values

        check_values(columns, None, INFINITE_COLUMNS)
        nan = {k for k, v in columns.items() if np.isnan(v).all()}
        self.nan = nan if self.nan is None else self.nan
        if nan != self.nan:
            name = sorted(nan ^ self.nan)[0]
            raise OutputError(
                f"the results are not finite: column {name} holds NaN over a part of the run; "
                "an input far outside the model's range made the computation overflow; nothing "
                "was written: check those inputs"
            )


def run(args: argparse.Namespace) -> int:
    """Analyse a circular end-effector path: cylinder forces, pressures and pump power, and the
    MVE/MFE/MPE measures, written to --out (timeseries.csv, summary.json, figures/,
    ellipsoids.html); see README.md.

    The analysis streams (:mod:`hydromanip.studies.stream`): each chunk's columns are checked
    and handed to the timeseries writer as they are made, the ranked columns of a run of more
    than one chunk are spilled beside --out, and the figures and the scene are made from the
    run's shown samples."""
    from hydromanip._progress import StagedBar
    from hydromanip.cli._process import figure_pool
    from hydromanip.io.output import check_values, check_writable, result_set
    from hydromanip.io.timeseries import TimeseriesWriter, timeseries_name
    from hydromanip.studies.checks import check_result
    from hydromanip.studies.stream import chunk_size
    from hydromanip.studies.summary import format_summary, summarise

    check_viewer_options(args)
    # fail before the long computation, creating nothing
    check_writable(args.out, "run", args.replace)
    out: Path = args.out
    bar = StagedBar(_stages(args), "run", enabled=not args.quiet, delay=BAR_DELAY_S)
    # Started before the analysis: matplotlib loads in the figure processes meanwhile.
    with bar, figure_pool() as pool:
        m = motion(args, bar)
        _start(bar, "analysis")
        with (
            # all files or none: earlier results survive any failure
            result_set(out, "run", args.replace) as stage,
            _spill(out, m.samples > chunk_size(m.samples)) as spill,
            TimeseriesWriter(stage / timeseries_name(args.format), args.format) as writer,
        ):
            run_ = _streamed(args, m, bar, writer, spill)
            check_result(run_, strict=args.strict)
            bar.start("files and figures")
            config = m.config
            del m  # a joint log's arrays go before the analysis of the whole run
            summary = summarise(run_, config)
            check_values({}, summary)  # before the commit, as the text is
            text = format_summary(summary)
            built = _files_and_figures(args, stage, pool, bar, summary, run_.shown)
    if not args.quiet:
        print(text)
        print(f"results written to {out}/")
    return show(args, out, built)


def _streamed(args, m: Motion, bar, writer, spill: Path | None):
    """The :class:`~hydromanip.studies.stream.Run` of the motion ``m``, each chunk's columns
    checked (:class:`_FiniteColumns`) and written by ``writer`` as they are made."""
    from hydromanip.physics.joint_motion import LogTiming
    from hydromanip.studies.stream import analyse_chunks

    check = _FiniteColumns()

    def sink(columns: dict) -> None:
        check(columns)
        writer.write(columns)

    start = 0.0 if isinstance(m.path, LogTiming) else 0.5  # a tracked path: the second half
    progress = _scaled(bar, start, 1.0 - start)
    return analyse_chunks(
        m.arm, m.path, m.samples, m.chunks, args.power_pressure, sink, spill, progress
    )


def _files_and_figures(args, stage: Path, pool, bar, summary: dict, shown) -> Scene:
    """summary.json, the figures (drawn by ``pool``'s processes), the measured pressures'
    figure of a log, and the scene, of the ``shown`` samples into ``stage``; the scene."""
    from hydromanip.io.output import write_json
    from hydromanip.viz import plots

    columns = shown.columns()
    built: list[Scene] = []

    def write_the_rest() -> None:  # while the figure processes draw
        write_json(stage / "summary.json", summary)
        bar.update(1)
        if shown.measured:
            from hydromanip.viz.log_plots import write_measured_pressures

            joints = [a.joint for a in shown.arm.actuators]
            write_measured_pressures(stage / "figures", columns, shown.measured, joints)
        built.append(scene(args, stage, shown))
        bar.update(2)

    try:
        plots.write_figures(
            columns,
            stage / "figures",
            analysis=summary["analysis"],
            executor=pool,
            meanwhile=write_the_rest,
        )
    except BaseException:  # Ctrl-C, an error: no figure process may write into the
        if pool is not None:  # staging folder once it is removed, so end them first
            pool.shutdown(wait=True, cancel_futures=True)
        raise
    return built[0]


@contextlib.contextmanager
def _spill(out: Path, needed: bool) -> Iterator[Path | None]:
    """A temporary directory beside ``out`` for the ranked columns of a long run (removed on
    exit), or None where they stay in memory."""
    if not needed:
        yield None
        return
    import tempfile

    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f".{out.name}-ranked-", dir=out.parent) as tmp:
        yield Path(tmp)
