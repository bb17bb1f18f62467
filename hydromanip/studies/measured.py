"""Measured chamber pressures of a joint log beside the model's: differences per actuator and
the inlet hydraulic energy the measured pressures give (docs/physics.md §7.4)."""

from __future__ import annotations

import math

from hydromanip.studies.pipeline import Result
from hydromanip.studies.stream import Run, run_of


def pressure_comparison(run: Run | Result) -> list[dict]:
    """Per actuator with a measured pressure: RMS, largest |model - measured| and mean
    (model - measured) of each measured chamber [Pa]; where both chambers are measured, the
    inlet hydraulic energy from the measured pressures, sum p_in,meas Q dt [J] (Q the
    modelled inlet flow: a log holds no flow), beside the model's, sum p_in Q dt.

    Measured pressures equal to the model's give zeros; a constant offset c gives RMS, max
    and mean c."""
    run = run if isinstance(run, Run) else run_of(run)
    n, out = run.samples, []
    for i, act in enumerate(run.arm.actuators):
        row: dict = {"actuator": i + 1, "joint": act.joint}
        sides = [side for side in ("pA", "pB") if (i, side) in run.differences]
        for side in sides:
            squares, largest, total = run.differences[(i, side)]
            row[f"{side}_rms_diff_Pa"] = math.sqrt(squares / n)
            row[f"{side}_max_abs_diff_Pa"] = float(largest)
            row[f"{side}_mean_diff_Pa"] = float(total / n)
        if not sides:
            continue
        if len(sides) == 2:
            for key in ("measured", "model"):
                energy = run.inlet[(i, key)].trapezoid(run.path.rate, n)
                row[f"hydraulic_energy_{key}_J"] = float(energy)
        out.append(row)
    return out
