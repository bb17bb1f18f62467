"""Feasibility of a motion for the arm: joint limits, cylinder strokes, chamber pressures."""

from __future__ import annotations

import numpy as np

from .arm import Arm
from .hydraulics import Hydraulics
from .kinematics import evaluate


def stroke_joint_ranges(arm: Arm, q_ref: np.ndarray, samples: int = 2001) -> list[dict]:
    """The range of each actuated joint that its cylinder's stroke allows.

    Each joint is swept over its limits on a grid of ``samples`` points (resolution
    (upper - lower) / (samples - 1)) with the other joints held at ``q_ref``; the allowed range
    is where closed_length <= L <= closed_length + stroke. Rotary actuators allow the full range.

    Returns:
        One dict per actuator: joint, lower/upper of the joint limits and of the allowed range
        [rad] (None if no point of the range fits the stroke).
    """
    model = arm.model
    out = []
    for i, act in enumerate(arm.actuators):
        jq = model.joints[model.getJointId(act.joint)].idx_q
        lo, hi = float(arm.lower[jq]), float(arm.upper[jq])
        row = {"joint": act.joint, "limit_lower": lo, "limit_upper": hi}
        if not arm.is_cylinder[i] or not (np.isfinite(lo) and np.isfinite(hi)):
            out.append(row | {"stroke_lower": lo, "stroke_upper": hi})
            continue
        grid = np.linspace(lo, hi, samples)
        qs = np.repeat(np.asarray(q_ref, float)[None], samples, axis=0)
        qs[:, jq] = grid
        L = evaluate(arm, qs).L[:, i]
        ok = (arm.closed_length[i] <= L) & (arm.closed_length[i] + arm.stroke[i] >= L)
        inside = grid[ok]
        row |= {
            "stroke_lower": float(inside.min()) if ok.any() else None,
            "stroke_upper": float(inside.max()) if ok.any() else None,
        }
        out.append(row)
    return out


def feasibility(arm: Arm, q: np.ndarray, L: np.ndarray, hyd: Hydraulics) -> tuple[np.ndarray, dict]:
    """Per-sample feasibility and the margins of each limit over the run.

    Args:
        arm: The arm.
        q: Joint positions, shape (N, nq).
        L: Actuator lengths [m], shape (N, n).
        hyd: Hydraulic state.

    Returns:
        ``feasible`` (N,) bool, and a report: for joints, strokes and pressures the smallest
        margin to each bound over the run (negative means violated) and the count of violating
        samples. Units: rad for joints, m for strokes, Pa for pressures.
    """
    p_s, p_t = arm.circuit.supply_pressure, arm.circuit.tank_pressure
    cyl = arm.is_cylinder
    lengths = L[:, cyl]
    lo_L, hi_L = arm.closed_length[cyl], (arm.closed_length + arm.stroke)[cyl]
    # Per sample by comparisons (x - lo >= 0 exactly when x >= lo), and each margin from the
    # extreme sample (rounding is monotonic: min(x - lo) = min(x) - lo exactly); the same
    # numbers as forming every difference, without the temporaries.
    joints_ok = ((q >= arm.lower) & (q <= arm.upper)).all(axis=1)
    strokes_ok = ((lengths >= lo_L) & (lengths <= hi_L)).all(axis=1)
    pressures_ok = hyd.pressure_ok.all(axis=1)
    feasible = joints_ok & strokes_ok & pressures_ok
    names = [a.joint for a in arm.actuators]

    def margins(x, lo, hi, labels, ok, pair=None):
        low, high = x.min(axis=0), x.max(axis=0)
        if pair is not None:
            low, high = np.minimum(low, pair.min(axis=0)), np.maximum(high, pair.max(axis=0))
        return {
            "feasible": bool(ok.all()),
            "violating_samples": int(ok.size - np.count_nonzero(ok)),
            "margin_lower": dict(zip(labels, (low - lo).tolist(), strict=True)),
            "margin_upper": dict(zip(labels, (hi - high).tolist(), strict=True)),
        }

    cylinders = [n for n, c in zip(names, cyl, strict=True) if c]
    report = {
        "feasible": bool(feasible.all()),
        "infeasible_samples": int(feasible.size - np.count_nonzero(feasible)),
        "joint_limits": margins(q, arm.lower, arm.upper, list(arm.robot.joint_names), joints_ok),
        "strokes": margins(lengths, lo_L, hi_L, cylinders, strokes_ok),
        "pressures": margins(hyd.pA, p_t, p_s, names, pressures_ok, pair=hyd.pB),
    }
    return feasible, report
