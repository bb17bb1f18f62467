"""Feasibility of a motion for the arm: joint limits, cylinder strokes, chamber pressures."""

from __future__ import annotations

import numpy as np

from hydromanip.model.arm import Arm
from hydromanip.physics.drives import Hydraulics, drive_of
from hydromanip.physics.kinematics import evaluate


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


def _inside(x: np.ndarray, idx, lo=None, hi=None) -> np.ndarray:
    """Per row of ``x`` (N, k): lo <= x <= hi in the columns ``idx`` (x itself if bool), column
    by column (numpy's reductions along a short last axis cost ~10 ns per row)."""
    ok = np.ones(len(x), dtype=bool)
    for k, i in enumerate(idx):
        if lo is None:
            ok &= x[:, i]
        else:
            ok &= x[:, i] >= lo[k]
            ok &= x[:, i] <= hi[k]
    return ok


def feasibility(arm: Arm, q: np.ndarray, L: np.ndarray, hyd: Hydraulics) -> tuple[np.ndarray, dict]:
    """Per-sample feasibility and the margins of each limit over the run.

    Args:
        arm: The arm.
        q: Joint positions, shape (N, nq).
        L: Actuator lengths [m], shape (N, n).
        hyd: Hydraulic state (its ``pressure_ok`` by the arm's drive).

    Returns:
        ``feasible`` (N,) bool, and a report: for joints, strokes and pressures the smallest
        margin to each bound over the run (negative means violated) and the count of violating
        samples. Units: rad for joints, m for strokes, Pa for pressures (to the drive's
        ``pressure_bounds``).
    """
    p_lo, p_hi = drive_of(arm).pressure_bounds
    cyl, every = np.flatnonzero(arm.is_cylinder), range(arm.n)
    lo_L, hi_L = arm.closed_length[cyl], (arm.closed_length + arm.stroke)[cyl]
    # Per sample by comparisons (x - lo >= 0 exactly when x >= lo), and each margin from the
    # extreme sample (rounding is monotonic: min(x - lo) = min(x) - lo exactly); the same
    # numbers as forming every difference, without the temporaries.
    joints = range(q.shape[1])
    joints_ok = _inside(q, joints, arm.lower, arm.upper)
    strokes_ok = _inside(L, cyl, lo_L, hi_L)
    pressures_ok = _inside(hyd.pressure_ok, every)
    feasible = joints_ok & strokes_ok & pressures_ok
    names = [a.joint for a in arm.actuators]

    def margins(xs, idx, lo, hi, labels, ok):
        low = np.array([min(x[:, i].min() for x in xs) for i in idx])  # column by column,
        high = np.array([max(x[:, i].max() for x in xs) for i in idx])  # as _inside
        return {
            "feasible": bool(ok.all()),
            "violating_samples": int(ok.size - np.count_nonzero(ok)),
            "margin_lower": dict(zip(labels, (low - lo).tolist(), strict=True)),
            "margin_upper": dict(zip(labels, (hi - high).tolist(), strict=True)),
        }

    report = {
        "feasible": bool(feasible.all()),
        "infeasible_samples": int(feasible.size - np.count_nonzero(feasible)),
        "joint_limits": margins(
            [q], joints, arm.lower, arm.upper, list(arm.robot.joint_names), joints_ok
        ),
        "strokes": margins([L], cyl, lo_L, hi_L, [names[i] for i in cyl], strokes_ok),
        "pressures": margins([hyd.pA, hyd.pB], every, p_lo, p_hi, names, pressures_ok),
    }
    return feasible, report
