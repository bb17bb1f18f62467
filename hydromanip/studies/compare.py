"""The same task under several drives (docs/physics.md, "Drives"): the energy per lap, where it
goes, and how well each measure follows the source power when the power depends on the loads.

One trajectory is tracked; each drive analyses it on the arm with its circuit replaced
(:func:`hydromanip.physics.drives.with_drive`) by the pipeline's
:func:`~hydromanip.studies.pipeline.analyse_trajectory` and is summarised by
:func:`~hydromanip.studies.summary.summarise` (its correlations are against ``P_supply``).
The drives are ranked by the energy drawn at the electrical supply (docs/physics.md §14.1).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from hydromanip.errors import ConfigError
from hydromanip.model.actuators import Circuit
from hydromanip.model.arm import Arm
from hydromanip.physics.drives import LOSS_KINDS, with_drive
from hydromanip.physics.joint_motion import LogTiming
from hydromanip.physics.paths import Path
from hydromanip.physics.trajectory import JointTrajectory, Task, track
from hydromanip.studies.correlation import degenerate_note
from hydromanip.studies.pipeline import Result, analyse_trajectory
from hydromanip.studies.summary import summarise

#: A drive to compare: its kind and its overrides (``[circuit]`` keys, or a whole Circuit).
DriveSpec = tuple[str, dict | Circuit | None]


@dataclass(frozen=True)
class DriveRun:
    """One drive's analysis of the task.

    Attributes:
        kind: The drive (one of :data:`hydromanip.physics.drives.DRIVE_KINDS`).
        result: The pipeline's result on the arm with that drive.
        summary: Its :func:`~hydromanip.studies.summary.summarise` (energies per lap [J],
            peaks [W], feasibility, the correlation analysis against P_supply).
    """

    kind: str
    result: Result
    summary: dict

    def as_dict(self) -> dict:
        """The JSON entry of the drive: energies per lap [J] (electric, supply, mechanical and
        each loss), peak electric and supply power [W], feasibility, the Spearman and Pearson
        correlation of each measure with P_supply, the Table 2 check, what was sized from the
        task, and for an electric drive its motors."""
        s, key = self.summary, energy_key(self.summary)
        entry = {
            "drive": self.kind,
            key: {k: s[key][k] for k in ("electric", "supply", "mechanical", "losses")},
            "peak_electric_W": s["peak_power_W"]["electric"],
            "peak_supply_W": s["peak_power_W"]["supply"],
            "feasible": s["feasibility"]["feasible"],
            "infeasible_samples": s["feasibility"]["infeasible_samples"],
            "correlation_with_supply": {
                row["measure"]: {"spearman": row["spearman"], "pearson": row["pearson"]}
                for row in s["analysis"]["correlations"]
            },
            "table2": s["analysis"]["table2"],
            "sized": s["sized"],
        }
        motors = self.result.hyd.motors
        if motors:
            sized = {line.split(":")[0] for line in s["sized"]}
            entry["motors"] = [
                {**{k: v for k, v in vars(m).items() if k != "friction"}, "sized": m.joint in sized}
                for m in motors
            ]
        return entry


@dataclass(frozen=True)
class Comparison:
    """The runs of :func:`compare_drives`, in the order asked for."""

    runs: tuple[DriveRun, ...]

    def as_dict(self, config: dict | None = None) -> dict:
        """``compare.json``: the configuration and one entry per drive."""
        return {"config": config or {}, "drives": [run.as_dict() for run in self.runs]}


def _progress(total: int, enabled: bool):
    from hydromanip._progress import progress_bar

    # shown only when the comparison takes more than 2 s
    return progress_bar(total, "drives", enabled, unit=" drive", delay=2.0)


def energy_key(summary: dict) -> str:
    """``"energy_per_lap_J"`` for a periodic path, else ``"energy_total_J"`` (the whole run)."""
    return "energy_per_lap_J" if "energy_per_lap_J" in summary else "energy_total_J"


def compare_drives(
    arm: Arm,
    circle: Path | LogTiming,
    drives: Sequence[DriveSpec],
    task: Task | None = None,
    power_pressure_variant: str = "supply",
    config: dict | None = None,
    progress: bool = False,
    traj: JointTrajectory | None = None,
) -> Comparison:
    """Follow ``circle`` once (any path of :func:`~hydromanip.physics.trajectory.track`) and
    analyse the motion under each of ``drives``.

    Args:
        arm: The arm (its own circuit is replaced by each drive in turn).
        circle: The path (with ``traj``: its timing, e.g. a joint log's).
        drives: (kind, overrides) pairs: see :func:`hydromanip.physics.drives.with_drive`.
        task: The task space (default: position).
        power_pressure_variant: P_p of the power maps for the valve drives ("supply": p_s or
            p_LS); the electric drive has only "supply".
        config: Recorded in each summary.
        progress: A tqdm bar on stderr (shown after 2 s).
        traj: The joint motion, when it is given (a joint log) rather than tracked.

    Raises:
        ConfigError: A bad drive kind or parameter (before any analysis).
    """
    arms = [(kind, with_drive(arm, kind, overrides)) for kind, overrides in drives]
    if traj is None:
        if isinstance(circle, LogTiming):
            raise ConfigError("a joint log's timing needs its joint motion (traj)")
        traj = track(arm, circle, task)
    runs = []
    with _progress(len(arms), progress) as bar:
        for kind, driven in arms:
            result = analyse_trajectory(driven, circle, traj, power_pressure_variant)
            runs.append(DriveRun(kind, result, summarise(result, config or {})))
            bar.update()
    return Comparison(tuple(runs))


def energy_rows(comparison: Comparison) -> list[dict]:
    """Per drive, ranked by the electrical energy (lowest first): electric, supply, net
    mechanical work and each loss per lap (or over the whole run of an open path) [J]
    (electric = mechanical + the losses, (P57); ``losses`` by kind), the peak electrical
    power [W] and whether the run is feasible."""
    rows = []
    for run in comparison.runs:
        e = run.summary[energy_key(run.summary)]
        rows.append(
            {"drive": run.kind, "electric": e["electric"], "supply": e["supply"]}
            | {"mechanical": e["mechanical"], "losses": {k: e["losses"][k] for k in LOSS_KINDS}}
            | {"peak_electric_W": run.summary["peak_power_W"]["electric"]}
            | {"feasible": run.summary["feasibility"]["feasible"]}
        )
    return sorted(rows, key=lambda r: r["electric"])


def _shown_losses(rows: list[dict]) -> list[str]:
    """The loss kinds that are not zero for every drive."""
    return [k for k in LOSS_KINDS if any(r["losses"][k] != 0 for r in rows)]


def format_comparison(comparison: Comparison) -> str:
    """The terminal report: energy per lap by drive [J], ranked by the electrical energy, with
    the losses that are not zero for every drive, what was sized from the task, and the
    Spearman rho of each MPE measure with the supply power per drive."""
    rows = energy_rows(comparison)
    shown = _shown_losses(rows)
    head = ["drive", "P_electric", "P_supply", "mech.", *shown, "peak [kW]", "feasible"]
    widths = [22, 11, 11, 11, *(11 for _ in shown), 11, 10]
    fmt = "".join(f"{{:>{w}}}" if i else f"{{:<{w}}}" for i, w in enumerate(widths))
    per = "per lap" if energy_key(comparison.runs[0].summary) == "energy_per_lap_J" else "total"
    lines = [f"energy {per} [J] at the electrical supply (P_electric = mech. + the losses)"]
    lines.append(fmt.format(*head))
    for row in rows:
        values = [
            row["electric"],
            row["supply"],
            row["mechanical"],
            *(row["losses"][k] for k in shown),
        ]
        lines.append(
            fmt.format(
                row["drive"],
                *(f"{v:.4g}" for v in values),
                f"{row['peak_electric_W'] / 1e3:.3g}",
                "yes" if row["feasible"] else "NO",
            )
        )
    lines += ["", *_correlation_lines(comparison)]
    for run in comparison.runs:
        lines.extend(f"{run.kind}: {line}" for line in run.summary["sized"])
    return "\n".join(lines)


def _correlation_lines(comparison: Comparison) -> list[str]:
    """The table of Spearman's rho of each measure with P_supply, a column per drive: a
    degenerate measure is named so with its share (:func:`~hydromanip.studies.correlation.
    degenerate_note`), a measure without a coefficient (too few finite samples) is "-"."""
    kinds = [run.kind for run in comparison.runs]
    by_run = [
        {r["measure"]: r for r in run.summary["analysis"]["correlations"]}
        for run in comparison.runs
    ]
    table = [
        [m]
        + [
            degenerate_note(rows[m]) if rows[m]["degenerate"] else _rho(rows[m]["spearman"])
            for rows in by_run
        ]
        for m in by_run[0]
    ]
    width = max([22, *(len(cell) + 2 for row in table for cell in row[1:])])
    head = f"{'measure':<22}" + "".join(f"{k:>{width}}" for k in kinds)
    lines = ["Spearman rho of each measure with the supply power P_supply [-]", head]
    lines += [f"{row[0]:<22}" + "".join(f"{c:>{width}}" for c in row[1:]) for row in table]
    return lines


def _rho(rho: float | None) -> str:
    return "-" if rho is None else f"{rho:+.3f}"
