"""The verdict on a completed run: singular poses and violated limits become one-line warnings
(or, in strict mode, a :class:`~hydromanip.errors.FeasibilityError`)."""

from __future__ import annotations

import warnings

import numpy as np

from hydromanip.errors import FeasibilityError, FeasibilityWarning, SingularityWarning
from hydromanip.physics.joint_motion import LogTiming
from hydromanip.physics.paths import Circle
from hydromanip.studies.pipeline import Result
from hydromanip.studies.stream import Run, run_of

#: Report key -> (label, unit, factor from SI).
_LIMITS = {
    "joint_limits": ("joint limit", "deg", 180.0 / np.pi),
    "strokes": ("cylinder stroke", "mm", 1e3),
    "pressures": ("chamber pressure bound", "MPa", 1e-6),
}


def _task(run: Run) -> tuple[str, str]:
    """What the run followed and what to change in it: (noun, remedy)."""
    if isinstance(run.path, LogTiming):
        return "joint log", "check the log's values and units"
    if isinstance(run.path, Circle):
        return "path", "move or shrink the circle"
    return "path", "move the path's waypoints"


def singular_message(run: Run | Result) -> str | None:
    """The warning for singular samples of the Jacobian (MVE/MFE) or of the power map K_L
    (a zero moment arm), or None if there are none."""
    run = run_of(run) if isinstance(run, Result) else run
    parts = []
    for prefix, what in (("mve", "the Jacobian J"), ("mpe", "the power map K_L")):
        count, first = run.singular[prefix]
        if count:
            parts.append(f"{what} at {count} of {run.samples} samples, first at t = {first:.3f} s")
    if not parts:
        return None
    noun, remedy = _task(run)
    # a joint log's poses are what was measured: nothing to move
    fix = "" if noun == "joint log" else f"; {remedy} for finite measures"
    return (
        f"the {noun} passes through a singular pose ({'; '.join(parts)}): the measures there "
        f"are isotropy 0 and condition inf, counted in summary.json 'singular_samples'{fix}"
    )


def feasibility_message(run: Run | Result, strict: bool = False) -> str | None:
    """What is violated along the path (or joint log), where first and by how much, and what
    that means for the files: flagged rows, or with ``strict`` nothing written; None if nothing
    is violated."""
    run = run_of(run) if isinstance(run, Result) else run
    report = run.feasibility
    if report["feasible"]:
        return None
    parts = []
    for key, (label, unit, factor) in _LIMITS.items():
        part = report.get(key, {})
        if not part.get("violating_samples"):
            continue
        margins = {**part.get("margin_lower", {})}
        for name, value in part.get("margin_upper", {}).items():
            margins[name] = min(value, margins.get(name, np.inf))
        name, worst = min(margins.items(), key=lambda item: item[1], default=("?", 0.0))
        parts.append(
            f"{label} ({name} by {-worst * factor:.3g} {unit}, {part['violating_samples']} samples)"
        )
    noun, remedy = _task(run)
    if strict:
        files = "nothing was written (strict mode makes a violated limit an error)"
    else:
        files = (
            "those rows have feasible = 0 in the timeseries (margins in summary.json 'feasibility')"
        )
    end = "" if strict else "; strict mode makes this an error"
    return (
        f"the {noun} is infeasible at {report['infeasible_samples']} of {run.samples} samples, "
        f"first at t = {run.first_infeasible_t:.3f} s: {', '.join(parts) or 'limits'} violated; "
        f"{files}; {remedy}, or change the actuators{end}"
    )


def check_result(result: Run | Result, strict: bool = False) -> None:
    """Warn about singular poses and violated limits of a completed run.

    Args:
        result: A :class:`hydromanip.studies.stream.Run` or a whole
            :class:`hydromanip.studies.pipeline.Result`.
        strict: Raise FeasibilityError for violated limits instead of warning.

    Raises:
        FeasibilityError: In strict mode, if a joint limit, stroke or pressure bound is violated.
    """
    result = run_of(result) if isinstance(result, Result) else result
    message = singular_message(result)
    if message:
        warnings.warn(message, SingularityWarning, stacklevel=2)
    message = feasibility_message(result, strict)
    if message and strict:
        raise FeasibilityError(message, report=result.feasibility, params=("strict",))
    if message:
        warnings.warn(message, FeasibilityWarning, stacklevel=2)
