"""Figures of a designed study (:mod:`hydromanip.studies.study`): energy per lap against each
measure, one figure per drive.

Drawn on an Agg canvas (no ``pyplot``), like :mod:`hydromanip.viz.plots`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from hydromanip.io.output import atomic_path, make_dir
from hydromanip.physics.measures import ELLIPSOIDS, MEASURES
from hydromanip.studies.study import StudyResult

__all__ = ["energy_vs_measures", "study_figure_names", "write_study_figures"]

_LABELS = {"mve": "MVE", "mfe": "MFE", "mpe": "MPE", "mpe_nl": "MPE nl"}
_DPI = 110


def study_figure_names(result: StudyResult) -> list[str]:
    """File names of the figures, one per drive."""
    return [f"energy_vs_measures_{d}.png" for d in result.samples]


def energy_vs_measures(result: StudyResult, drive: str) -> Figure:
    """Energy per lap against the lap mean of each measure over the sampled feasible
    placements of ``drive`` (rows MVE, MFE, MPE, MPE nonlinear; columns Yoshikawa, condition,
    isotropy, eccentricity); each title gives Spearman's rho and its 95 % interval; the
    placement each measure would choose (data's direction) is marked."""
    sample, stats = result.samples[drive], result.stats[drive]
    fig = Figure(figsize=(13.0, 11.0), dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(ELLIPSOIDS), len(MEASURES), squeeze=False)
    e = sample.energy
    for r, prefix in enumerate(ELLIPSOIDS):
        for k, name in enumerate(MEASURES):
            m, ax = f"{prefix}_{name}", axes[r][k]
            x, row = sample.measures[m], stats[m]
            ok = np.isfinite(x)
            ax.scatter(x[ok], e[ok], s=6, color="tab:blue", linewidths=0)
            if row["direction"] is not None and ok.any():
                v = np.where(ok, x if row["direction"] == "min" else -x, np.inf)
                i = int(np.argmin(v))
                ax.scatter([x[i]], [e[i]], marker="o", s=60, facecolors="none", color="red")
            ci = row["ci95"]
            ci_text = "" if ci is None else f" [{ci[0]:+.2f}, {ci[1]:+.2f}]"
            rho = "-" if row["spearman"] is None else f"{row['spearman']:+.2f}"
            ax.set_title(f"{_LABELS[prefix]} {name}\nrho {rho}{ci_text}", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(True, alpha=0.3)
            if k == 0:
                ax.set_ylabel("energy per lap [J]", fontsize=8)
            if r == len(ELLIPSOIDS) - 1:
                ax.set_xlabel("mean over the lap", fontsize=8)
    fig.suptitle(
        f"Energy per lap from the source ({drive}) against each measure, {len(e)} feasible "
        "placements drawn uniformly (red: the measure's choice)"
    )
    return fig


def write_study_figures(result: StudyResult, out_dir: str | Path) -> list[Path]:
    """Write one figure per drive into ``out_dir`` (atomically); return the paths."""
    out_dir = make_dir(out_dir)
    paths = []
    for drive, name in zip(result.samples, study_figure_names(result), strict=True):
        fig = energy_vs_measures(result, drive)
        with atomic_path(out_dir / name) as tmp:
            fig.savefig(tmp, format="png")
        paths.append(out_dir / name)
    return paths
