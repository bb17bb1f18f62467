"""Measured chamber pressures of a joint log beside the model's: differences per actuator and
the inlet hydraulic energy the measured pressures give (docs/physics.md §7.4)."""

from __future__ import annotations

import numpy as np

from hydromanip.studies.pipeline import Result


def _energy(power: np.ndarray, rate: float) -> float:
    """Energy [J] of ``power`` [W] sampled at ``rate`` [Hz] from the first sample to the last
    (trapezoidal rule)."""
    return float(np.trapezoid(power, dx=1.0 / rate)) if len(power) > 1 else 0.0


def pressure_comparison(result: Result) -> list[dict]:
    """Per actuator with a measured pressure: RMS, largest |model - measured| and mean
    (model - measured) of each measured chamber [Pa]; where both chambers are measured, the
    inlet hydraulic energy from the measured pressures, sum p_in,meas Q dt [J] (Q the
    modelled inlet flow: a log holds no flow), beside the model's, sum p_in Q dt.

    Measured pressures equal to the model's give zeros; a constant offset c gives RMS, max
    and mean c."""
    hyd, rate, out = result.hyd, result.path.rate, []
    for i, act in enumerate(result.arm.actuators):
        row: dict = {"actuator": i + 1, "joint": act.joint}
        meas = {}
        for side, model in (("pA", hyd.pA[:, i]), ("pB", hyd.pB[:, i])):
            m = result.measured.get(f"{side}_{act.joint}")
            if m is None:
                continue
            meas[side] = m
            d = model - m
            row[f"{side}_rms_diff_Pa"] = float(np.sqrt(np.mean(d**2)))
            row[f"{side}_max_abs_diff_Pa"] = float(np.abs(d).max())
            row[f"{side}_mean_diff_Pa"] = float(d.mean())
        if not meas:
            continue
        if len(meas) == 2:
            p_in = np.where(hyd.direction[:, i] > 0, meas["pA"], meas["pB"])
            row["hydraulic_energy_measured_J"] = _energy(p_in * hyd.Q[:, i], rate)
            row["hydraulic_energy_model_J"] = _energy(hyd.P_hyd[:, i], rate)
        out.append(row)
    return out
