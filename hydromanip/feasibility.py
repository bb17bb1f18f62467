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
    joint_lo, joint_hi = q - arm.lower, arm.upper - q
    stroke_lo = L - arm.closed_length
    stroke_hi = arm.closed_length + arm.stroke - L
    cyl = arm.is_cylinder
    stroke_lo, stroke_hi = stroke_lo[:, cyl], stroke_hi[:, cyl]
    joints_ok = (joint_lo >= 0).all(axis=1) & (joint_hi >= 0).all(axis=1)
    strokes_ok = (stroke_lo >= 0).all(axis=1) & (stroke_hi >= 0).all(axis=1)
    pressures_ok = hyd.pressure_ok.all(axis=1)
    feasible = joints_ok & strokes_ok & pressures_ok
    names = [a.joint for a in arm.actuators]

    def margins(lo, hi, labels, ok):
        return {
            "feasible": bool(ok.all()),
            "violating_samples": int((~ok).sum()),
            "margin_lower": dict(zip(labels, lo.min(axis=0).tolist(), strict=True)),
            "margin_upper": dict(zip(labels, hi.min(axis=0).tolist(), strict=True)),
        }

    p_lo = np.minimum(hyd.pA, hyd.pB) - p_t
    p_hi = p_s - np.maximum(hyd.pA, hyd.pB)
    report = {
        "feasible": bool(feasible.all()),
        "infeasible_samples": int((~feasible).sum()),
        "joint_limits": margins(joint_lo, joint_hi, list(arm.robot.joint_names), joints_ok),
        "strokes": margins(
            stroke_lo, stroke_hi, [n for n, c in zip(names, cyl, strict=True) if c], strokes_ok
        ),
        "pressures": margins(p_lo, p_hi, names, pressures_ok),
    }
    return feasible, report
