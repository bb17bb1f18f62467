"""The run's summary: energies per lap, peaks, feasibility, and the correlation analysis."""

from __future__ import annotations

import numpy as np

from hydromanip._json import json_safe
from hydromanip.physics.measures import ELLIPSOIDS, MEASURES
from hydromanip.studies.correlation import analyse
from hydromanip.studies.pipeline import Result


def per_lap(power: np.ndarray, result: Result) -> float:
    """Energy per lap [J] of ``power`` [W] sampled along ``result``'s circle: the sum of power
    x dt over its whole laps divided by their number (exact for periodic signals)."""
    return float(power.sum() / result.circle.rate / result.circle.laps)


def stroke_joint_ranges_deg(result: Result) -> list[dict]:
    """Per actuator: the joint limits and the range its stroke allows [deg]."""
    from hydromanip.physics.feasibility import stroke_joint_ranges

    rows = stroke_joint_ranges(result.arm, result.traj.q.mean(axis=0))
    q = result.traj.q
    out = []
    for i, row in enumerate(rows):
        jq = result.arm.model.joints[result.arm.model.getJointId(row["joint"])].idx_q
        deg = {
            k: (None if v is None else float(np.degrees(v))) for k, v in row.items() if k != "joint"
        }
        lo, hi = row["stroke_lower"], row["stroke_upper"]
        inside = lo is not None and bool(q[:, jq].min() >= lo and q[:, jq].max() <= hi)
        kind = "cylinder" if result.arm.is_cylinder[i] else "rotary"
        out.append(
            {"joint": row["joint"], "actuator": i + 1, "kind": kind, **deg, "path_inside": inside}
        )
    return out


def summarise(result: Result, config: dict) -> dict:
    """A JSON-serialisable summary of ``result`` (see DESIGN.md "Interfaces").

    Non-finite numbers (the limits and margins of an unlimited joint) are written as null.
    """
    cols = result.columns()
    hyd = result.hyd
    err = np.linalg.norm(result.kin.x - result.traj.x_ref, axis=1)
    measures = {f"{p}_{m}": cols[f"{p}_{m}"] for p in ELLIPSOIDS for m in MEASURES} | {
        "det_J": cols["det_J"],
        "det_KL": cols["det_KL"],
    }
    analysis = analyse(measures, cols["P_pump"], result.circle.rate)
    singular = {p: int(result.measures[p].singular.sum()) for p in ELLIPSOIDS}
    return json_safe(
        {
            "config": config,
            "samples": len(result.traj.t),
            "energy_per_lap_J": {
                "mechanical": per_lap(cols["P_mech"], result),
                "mechanical_absolute": per_lap(np.abs(hyd.P_mech).sum(axis=1), result),
                "hydraulic": per_lap(cols["P_hyd"], result),
                "pump": per_lap(cols["P_pump"], result),
                "valve_loss": per_lap(hyd.valve_loss.sum(axis=1), result),
                "pump_per_actuator": [per_lap(p, result) for p in hyd.P_pump.T],
            },
            "peak_power_W": {
                "mechanical": float(np.abs(cols["P_mech"]).max()),
                "hydraulic": float(cols["P_hyd"].max()),
                "pump": float(cols["P_pump"].max()),
                "pump_per_actuator": hyd.P_pump.max(axis=0).tolist(),
            },
            "max_tracking_error_m": float(err.max()),
            "max_bernoulli_ratio": float(result.kb_ratio.max()),
            "feasibility": result.feasibility,
            "stroke_joint_ranges_deg": stroke_joint_ranges_deg(result),
            "singular_samples": singular,
            "analysis": analysis,
        }
    )


def format_summary(summary: dict) -> str:
    """The short terminal report of a run."""
    from hydromanip.studies.correlation import format_table

    e, p, f = summary["energy_per_lap_J"], summary["peak_power_W"], summary["feasibility"]
    err, kb = summary["max_tracking_error_m"], summary["max_bernoulli_ratio"]
    lines = [
        f"samples: {summary['samples']}   max tracking error: {err:.2e} m",
        "energy per lap [J]: pump {pump:.4g}, hydraulic (at the inlets) {hydraulic:.4g}, "
        "valve loss {valve_loss:.4g}, mechanical (net) {mechanical:.3g}".format(**e),
        "  mechanical (net) is the actuators' work on the arm, ~0 on a closed path (gravity is "
        "conservative): they put in {:.4g} J and take {:.4g} J back".format(
            (e["mechanical_absolute"] + e["mechanical"]) / 2,
            (e["mechanical_absolute"] - e["mechanical"]) / 2,
        ),
        f"peak pump power: {p['pump']:.4g} W   max K_b v^2/P_p (Bernoulli term / pump power): "
        f"{kb:.2e} [-]",
        f"feasible: {'yes' if f['feasible'] else 'NO'} ({f['infeasible_samples']} of "
        f"{summary['samples']} samples infeasible)",
    ]
    units = {
        "joint_limits": ("deg", np.degrees),
        "strokes": ("mm", lambda m: 1e3 * m),
        "pressures": ("MPa", lambda pa: pa / 1e6),
    }

    def show(conv, value) -> str:
        return "none" if value is None else f"{conv(value):.3g}"

    for key, (unit, conv) in units.items():
        part = f[key]
        if not part["margin_lower"]:
            continue
        margins = ", ".join(
            f"{name} {show(conv, lo)}/{show(conv, hi)}"
            for (name, lo), hi in zip(
                part["margin_lower"].items(), part["margin_upper"].values(), strict=True
            )
        )
        lines.append(f"  {key} margin lower/upper [{unit}]: {margins}")
    for row in summary["stroke_joint_ranges_deg"]:
        if row["kind"] != "cylinder":
            continue
        if row["stroke_lower"] is None:
            lines.append(
                f"  actuator {row['actuator']} ({row['joint']}): no joint angle fits the stroke"
            )
        else:
            lines.append(
                f"  actuator {row['actuator']} ({row['joint']}): stroke allows "
                f"[{row['stroke_lower']:.1f}, {row['stroke_upper']:.1f}] deg of the joint's "
                f"[{row['limit_lower']:.1f}, {row['limit_upper']:.1f}]; path inside: "
                f"{'yes' if row['path_inside'] else 'NO'}"
            )
    lines.append(
        "correlation of each measure with the total pump power P_pump [W]: Pearson, Spearman, "
        "windowed cc (eq. 24) are dimensionless [-], the cc's lag in [s]; units of the "
        "measures: docs/physics.md §9.3"
    )
    lines.append(format_table(summary["analysis"]))
    return "\n".join(lines)
