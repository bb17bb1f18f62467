"""Heatmaps of a workspace map (``map_*.png``): matplotlib Figure objects on the Agg canvas, no
pyplot. matplotlib is imported when the figures are drawn, not when this module is."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hydromanip.io.output import atomic_path

if TYPE_CHECKING:
    from hydromanip.studies.workspace_map import WorkspaceMap


def _slice2d(wmap: WorkspaceMap):
    """(x values, y values, x label, y label, index into the grid) of the 2-D view: the xz
    slice itself, or for a joint grid the last two joints with the others at mid-range."""
    if wmap.grid == "xz":
        return wmap.axes["x"], wmap.axes["z"], "x [m]", "z [m]", (slice(None), slice(None))
    names = list(wmap.axes)
    idx = (*(len(wmap.axes[k]) // 2 for k in names[:-2]), slice(None), slice(None))
    a, b = names[-2], names[-1]
    return (np.degrees(wmap.axes[a]), np.degrees(wmap.axes[b]), f"{a} [deg]", f"{b} [deg]", idx)


#: Heatmaps written by :func:`write_figures`: field, title, colour scale ("log" or "linear").
FIGURES = (
    ("mve_isotropy", "MVE isotropy sigma_min / sigma_max of J", "linear"),
    ("mpe_isotropy", "MPE isotropy of K_L", "linear"),
    ("pump_worst", "pump power per unit EE speed, worst direction [W/(m/s)]", "log"),
    ("pump_mean", "pump power per unit EE speed, mean over directions [W/(m/s)]", "log"),
    ("mve_yoshikawa", "MVE volume (Yoshikawa) [m^3/rad^3]", "log"),
)


def write_figures(wmap: WorkspaceMap, out_dir: str | Path, max_pixels: int = 800) -> list[Path]:
    """PNG heatmaps of :data:`FIGURES` with the near-singular region hatched and cylinder
    stroke limits outlined (matplotlib Figure objects, Agg; no pyplot), in the order of
    :data:`FIGURES`, drawn in this process."""
    out_dir = Path(out_dir)
    xa, ya, xl, yl, idx = _slice2d(wmap)
    step = [max(1, math.ceil(len(v) / max_pixels)) for v in (xa, ya)]
    xa, ya = xa[:: step[0]], ya[:: step[1]]
    reach = wmap.reachable[idx][:: step[0], :: step[1]]
    near = wmap.flags["near_singular"][idx][:: step[0], :: step[1]]
    stroke = wmap.flags["stroke_ok"][idx][:: step[0], :: step[1]]
    where = "" if wmap.grid == "xz" else ", other joints at mid-range"
    specs = {name: (title, scale) for name, title, scale in FIGURES}

    def heatmap(name: str) -> Path:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.colors import LogNorm
        from matplotlib.figure import Figure

        title, scale = specs[name]
        z = np.asarray(wmap.fields[name][idx][:: step[0], :: step[1]], float)
        z = np.where(reach & np.isfinite(z), z, np.nan)
        fig = Figure(figsize=(6.4, 5.0), dpi=100)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        pos = z[np.isfinite(z) & (z > 0)]
        norm = None
        if scale == "log" and pos.size:
            norm = LogNorm(vmin=max(pos.min(), np.percentile(pos, 1) / 10), vmax=pos.max())
        mesh = ax.pcolormesh(
            xa, ya, z.T, shading="nearest", norm=norm, cmap="viridis", rasterized=True
        )
        fig.colorbar(mesh, ax=ax)
        if near.any():
            ax.contourf(
                xa, ya, near.T.astype(float), levels=[0.5, 1.5], colors="none", hatches=["xx"]
            )
            ax.contour(xa, ya, near.T.astype(float), levels=[0.5], colors="red", linewidths=0.8)
        if (~stroke & reach).any() and stroke.any():
            ax.contour(
                xa,
                ya,
                stroke.T.astype(float),
                levels=[0.5],
                colors="white",
                linewidths=1.0,
                linestyles="dashed",
            )
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.set_title(
            f"{title}\n(red, hatched: isotropy < {wmap.info['near_singular']}; "
            f"white dashed: stroke limit{where})",
            fontsize=8,
        )
        path = out_dir / f"map_{name}.png"
        with atomic_path(path) as tmp:  # zlib level 1, as plots.py: faster, files ~10 % larger
            fig.savefig(tmp, format="png", pil_kwargs={"compress_level": 1})
        return path

    return [heatmap(name) for name in specs]
