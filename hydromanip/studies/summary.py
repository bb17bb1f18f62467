"""The run's summary: energies per lap, peaks, feasibility, and the correlation analysis."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping

import numpy as np

from hydromanip._json import json_safe
from hydromanip.physics.drives import LOSS_KINDS
from hydromanip.physics.feasibility import stroke_joint_ranges
from hydromanip.physics.joint_motion import LogTiming
from hydromanip.physics.measures import ELLIPSOIDS, MEASURE_NAMES
from hydromanip.physics.paths import Path
from hydromanip.studies.correlation import analyse, format_table
from hydromanip.studies.measured import pressure_comparison
from hydromanip.studies.pipeline import Result
from hydromanip.studies.stream import Run, Sum, run_of


def _energy(s: Sum, path: Path | LogTiming, per: bool, samples: int) -> np.ndarray:
    """Energy [J] of a power series of sum ``s`` over ``samples`` samples along ``path``:
    ``per`` a lap, the sum of power x dt over its whole laps divided by their number (exact
    for periodic signals); else over the whole run, over whole laps of a periodic path that
    sum, else the trapezoidal rule from the first sample to the last (error O(dt^2); 0 for a
    single sample)."""
    if per:
        return s.total / path.rate / path.laps
    return s.total / path.rate if path.periodic else s.trapezoid(path.rate, samples)


def _plain(v: np.ndarray) -> float | list[float]:
    return v.tolist() if np.ndim(v) else float(v)


def per_lap(power: np.ndarray, result: Result) -> float:
    """Energy per lap [J] of ``power`` [W] (N,) sampled along ``result``'s periodic path
    (:func:`_energy`)."""
    return float(_energy(Sum.of(power), result.path, True, len(power)))


def total(power: np.ndarray, result: Result) -> float:
    """Energy [J] of ``power`` [W] (N,) over the whole run of ``result`` (:func:`_energy`;
    0 for a single sample of an open path)."""
    return float(_energy(Sum.of(power), result.path, False, len(power)))


def _energies(run: Run, per: bool) -> dict:
    """The energies of a run [J], per lap or in all: mechanical (and its absolute value),
    hydraulic, pump, valve loss, pump per actuator, supply, the losses, electric."""
    e = {k: _plain(_energy(s, run.path, per, run.samples)) for k, s in run.sums.items()}
    # the drive's source (docs/physics.md §14): supply = mechanical + losses; at the
    # electrical supply (docs/physics.md §14.1): electric = mechanical + losses
    keys = ("mechanical", "mechanical_absolute", "hydraulic", "pump", "valve_loss")
    return {
        **{k: e[k] for k in keys},
        "pump_per_actuator": e["pump_per_actuator"],
        "supply": e["supply"],
        "supply_per_actuator": e["supply_per_actuator"],
        "losses": {k: e[f"loss_{k}"] for k in LOSS_KINDS},
        "electric": e["electric"],
    }


def _scaled(energies, factor: float):
    """``energies`` (numbers, lists and dicts of them; None where a drive has none) times
    ``factor``."""
    if isinstance(energies, dict):
        return {k: _scaled(v, factor) for k, v in energies.items()}
    if isinstance(energies, list):
        return [_scaled(v, factor) for v in energies]
    return None if energies is None else energies * factor


def _path_extras(run: Run) -> dict:
    """What a run that is not a periodic path adds: its length, energies per metre of it;
    a joint log's sampling and measured pressures (:mod:`hydromanip.studies.measured`)."""
    out: dict = {}
    if not run.path.periodic:
        out["path_length_m"] = run.path_length
        if run.path_length > 0:
            out["energy_per_metre_J_per_m"] = _scaled(_energies(run, False), 1 / run.path_length)
    if isinstance(run.path, LogTiming):
        p = run.path
        out["joint_log"] = {
            "source": p.source,
            "log_rate_Hz": p.log_rate,
            "rate_Hz": p.rate,
            "resampled": p.resampled,
            "differentiation": (
                "from the log's d_ and dd_ columns"
                if p.window == 0
                else f"Savitzky-Golay, degree 3, window {p.window} samples "
                f"({p.window / p.rate:.4g} s), polynomial fits at the ends"
            ),
        }
        if run.measured_columns:
            out["measured_pressures"] = pressure_comparison(run)
    return out


def stroke_joint_ranges_deg(run: Run) -> list[dict]:
    """Per actuator: the joint limits and the intervals its stroke allows [deg]
    (:class:`hydromanip.physics.feasibility.StrokeRange`), and whether the path stays inside.

    ``path_inside`` is the stroke feasibility of that actuator along the path: every sample's
    length lies in the stroke (its margins, :func:`hydromanip.physics.feasibility.feasibility`;
    for a cylinder whose length depends on its joint alone, the same as every sample's joint
    value lying in the intervals). The intervals of a cylinder whose length depends on other
    joints too (``spans``) hold those joints at the run's mean configuration; a rotary
    actuator is inside wherever it is within its joint's limits. ``stroke_allows`` is None
    where the joint has no limits and does not turn.
    """
    arm = run.arm
    report = run.feasibility
    out = []
    for i, row in enumerate(stroke_joint_ranges(arm, run.q_mean)):
        part = report["strokes"] if arm.is_cylinder[i] else report["joint_limits"]
        margins = (part["margin_lower"].get(row.joint), part["margin_upper"].get(row.joint))
        inside = all(m is None or not m < 0 for m in margins)
        allows = None if row.intervals is None else np.degrees(row.intervals).tolist()
        out.append(
            {
                "joint": row.joint,
                "actuator": i + 1,
                "kind": "cylinder" if arm.is_cylinder[i] else "rotary",
                "limit_lower": float(np.degrees(row.limit_lower)),
                "limit_upper": float(np.degrees(row.limit_upper)),
                "stroke_allows": allows,
                "wraps": row.wraps,
                "spans": list(row.spans),
                "path_inside": inside,
            }
        )
    return out


def _stroke_line(row: dict) -> str:
    """The summary line of one cylinder's stroke range (``stroke_joint_ranges_deg``)."""
    head = f"  actuator {row['actuator']} ({row['joint']}): "
    allows = row["stroke_allows"]
    lo, hi = row["limit_lower"], row["limit_upper"]
    limits = "one turn (no limits)" if lo is None or hi is None else f"[{lo:.1f}, {hi:.1f}]"
    if allows is None:
        return head + "the joint has no limits and does not turn: no range to sweep"
    if not allows:
        return head + f"no joint angle of the joint's {limits} fits the stroke"
    if row["wraps"]:  # the last interval goes on from the first: show them as one arc
        allows = [allows[-1], *allows[:-1]]
    union = " U ".join(f"[{a:.1f}, {b:.1f}]" for a, b in allows)
    arc = " (one arc through the end of the turn)" if row["wraps"] else ""
    held = f" with {', '.join(row['spans'])} at the run's mean" if row["spans"] else ""
    inside = "yes" if row["path_inside"] else "NO"
    return (
        head
        + f"stroke allows {union} deg{arc} of the joint's {limits}{held}; path inside: {inside}"
    )


class _Some(Mapping[str, np.ndarray]):
    """The columns ``names`` of ``columns``, each read only when looked up: the analysis
    takes a long run's spilled columns one group at a time, never all at once."""

    def __init__(self, columns: Mapping[str, np.ndarray], names: tuple[str, ...]):
        self._columns, self._names = columns, names

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._names:
            raise KeyError(name)
        return self._columns[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


def summarise(run: Run | Result, config: dict) -> dict:
    """A JSON-serialisable summary of a run (a :class:`~hydromanip.studies.stream.Run`, or a
    whole :class:`Result`; docs/physics.md §12; energies §7.2).

    Non-finite numbers (the limits and margins of an unlimited joint) are written as null.
    """
    run = run if isinstance(run, Run) else run_of(run)
    ranked = run.ranked
    measures = _Some(ranked, (*MEASURE_NAMES, "det_J", "det_KL"))
    analysis = analyse(measures, ranked["P_supply"], run.path.rate)
    periodic = run.path.periodic
    peaks = {k: _plain(v) for k, v in run.peaks.items()}
    return json_safe(
        {
            "config": config,
            "samples": run.samples,
            **({"energy_per_lap_J": _energies(run, True)} if periodic else {}),
            "energy_total_J": _energies(run, False),
            **_path_extras(run),
            "peak_power_W": peaks,
            "drive": run.arm.circuit.kind,
            "ideal": run.arm.circuit.ideal,
            "sized": list(run.sized),
            "max_tracking_error_m": run.max_tracking_error,
            "max_bernoulli_ratio": run.max_bernoulli_ratio,
            "feasibility": run.feasibility,
            "stroke_joint_ranges_deg": stroke_joint_ranges_deg(run),
            "singular_samples": {p: run.singular[p][0] for p in ELLIPSOIDS},
            "analysis": analysis,
            **_rotary_mpe_note(run),
        }
    )


#: The note of a run whose power maps are constant (docs/physics.md, "The MPE of rotary
#: actuators").
ROTARY_MPE_NOTE = (
    "every actuator is rotary and the MPE measures are constant: K_L = P_p diag(D) does not "
    "depend on q, so the power ellipsoid is the displacement set and has no correlation with "
    "power ('-', 0 in Table 2); the task-space MPE J K_L^-1 is J with column i divided by "
    "P_p D_i"
)


def _rotary_mpe_note(run: Run) -> dict:
    """{"mpe_note": ROTARY_MPE_NOTE} when every actuator is rotary and every MPE measure is
    constant along the path (to the last bit but one), else {}."""
    if run.arm.is_cylinder.any():
        return {}
    for name in MEASURE_NAMES:
        v = run.ranked[name] if name.startswith("mpe_") else None
        if v is not None and not np.ptp(v) <= 2 * np.finfo(float).eps * np.abs(v).max():
            return {}
    return {"mpe_note": ROTARY_MPE_NOTE}


def _g(value: float | None, spec: str = ".4g") -> str:
    """``value`` in ``spec``, or "n/a" (None: a quantity the drive does not have)."""
    return "n/a" if value is None else format(value, spec)


#: How the margins of each kind of limit are printed: unit and conversion from SI (rad, m, Pa).
_MARGIN_UNITS: dict[str, tuple[str, Callable[[float], float]]] = {
    "joint_limits": ("deg", math.degrees),
    "strokes": ("mm", lambda m: 1e3 * m),
    "pressures": ("MPa", lambda pa: pa / 1e6),
}


def _margin_lines(feasibility: dict) -> list[str]:
    """One line per kind of limit: each joint's or actuator's lower/upper margin."""
    lines = []
    for key, (unit, conv) in _MARGIN_UNITS.items():
        part = feasibility[key]
        if not part["margin_lower"]:
            continue
        margins = ", ".join(
            f"{name} {_shown(lo, conv)}/{_shown(hi, conv)}"
            for (name, lo), hi in zip(
                part["margin_lower"].items(), part["margin_upper"].values(), strict=True
            )
        )
        lines.append(f"  {key} margin lower/upper [{unit}]: {margins}")
    return lines


def _shown(value: float | None, conv: Callable[[float], float]) -> str:
    return "none" if value is None else f"{conv(value):.3g}"


def format_summary(summary: dict) -> str:
    """The short terminal report of a run."""
    per = "energy_per_lap_J" in summary
    e = summary["energy_per_lap_J" if per else "energy_total_J"]
    p, f = summary["peak_power_W"], summary["feasibility"]
    err, kb = summary["max_tracking_error_m"], summary["max_bernoulli_ratio"]
    lines = [
        f"samples: {summary['samples']}   max tracking error: {err:.2e} m",
        f"energy {'per lap' if per else 'total'} [J]: pump {_g(e['pump'])}, hydraulic (at the "
        f"inlets) {_g(e['hydraulic'])}, valve loss {_g(e['valve_loss'])}, mechanical (net) "
        f"{_g(e['mechanical'], '.3g')}",
        "  mechanical (net) is the actuators' work on the arm, ~0 on a closed path (gravity is "
        "conservative): they put in {:.4g} J and take {:.4g} J back".format(
            (e["mechanical_absolute"] + e["mechanical"]) / 2,
            (e["mechanical_absolute"] - e["mechanical"]) / 2,
        ),
        f"peak pump power: {_g(p['pump'])} W   max K_b v^2/P_p (Bernoulli term / pump power): "
        f"{kb:.2e} [-]",
        f"feasible: {'yes' if f['feasible'] else 'NO'} ({f['infeasible_samples']} of "
        f"{summary['samples']} samples infeasible)",
    ]
    losses = ", ".join(f"{k} {_g(v)}" for k, v in e["losses"].items() if v)
    lines.append(
        f"drive {summary['drive']}: electric (at the electrical supply) {_g(e['electric'])} J, "
        f"supply (the drive's source) {_g(e['supply'])} J {'per lap' if per else 'in all'}; "
        f"losses [J]: {losses or 'none'}"
    )
    lines += _margin_lines(f)
    for row in summary["stroke_joint_ranges_deg"]:
        if row["kind"] == "cylinder":
            lines.append(_stroke_line(row))
    for row in summary.get("measured_pressures", []):
        diffs = ", ".join(
            f"{side} RMS {row[f'{side}_rms_diff_Pa'] / 1e6:.3g} max "
            f"{row[f'{side}_max_abs_diff_Pa'] / 1e6:.3g}"
            for side in ("pA", "pB")
            if f"{side}_rms_diff_Pa" in row
        )
        lines.append(
            f"  measured vs model, actuator {row['actuator']} ({row['joint']}) [MPa]: {diffs}"
        )
    lines.append(
        "correlation of each measure with the total supply power P_supply [W]: Pearson, Spearman, "
        "windowed cc (eq. 24) are dimensionless [-], the cc's lag in [s]; units of the "
        "measures: docs/physics.md §9.3"
    )
    lines.append(format_table(summary["analysis"]))
    if "mpe_note" in summary:
        lines.append("note: " + summary["mpe_note"])
    return "\n".join(lines)
