"""Maps of the workspace: manipulability and pump power per unit end-effector speed over a
grid of configurations (``hydromanip map``), to show where a task is cheap or near singular.

Two grids:

- ``joint``: a regular grid over the joint limits, about ``n`` configurations in all
  (``round(n ** (1 / nq))`` points per joint).
- ``xz``: a Cartesian slice, the plane y = ``y`` [m] over the box that the arm reaches, about
  ``n`` points; each is solved for a configuration within the joint limits by a batch
  Newton iteration (seeded coarse-to-fine), and marked unreachable where none is found.

At every configuration (DESIGN.md "Measures"; docs/map.md gives the definitions):

- ``mve_isotropy``, ``mve_yoshikawa``, ``mfe_yoshikawa``: of the task Jacobian J;
- ``mpe_isotropy``, ``mpe_yoshikawa``: of the linear power map K_L = diag(p_s A_A) D
  (P_p = p_s, every cylinder taken as extending: a map has no direction of motion);
- ``pump_worst``, ``pump_mean`` [W per m/s]: the pump power p_s sum_i A_in,i |v_i| needed to move
  the end effector at unit speed, in the worst direction (exact: the maximum over the 2^n
  choices of inlet side of |sum_i c_i g_i|, g_i the rows of D J^-1) and averaged over all
  directions (exact: p_s sum_i (A_A,i + A_B,i) / 2 |g_i| E|cos|, E|cos| = 1/2 in 3-D);
- ``near_singular``: mve_isotropy below the threshold (default 0.05);
- ``stroke_ok``: every cylinder inside its stroke.

Everything is computed in chunks (memory bounded by the outputs, stored as float32) with the
batch kinematics of :mod:`hydromanip.physics.batch`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hydromanip._chunks import chunks
from hydromanip.errors import ConfigError
from hydromanip.model.arm import Arm
from hydromanip.physics.batch import add, as_array, mul, tune_malloc
from hydromanip.physics.kinematics import chain_of, evaluate_chunk, task_rows
from hydromanip.physics.measures import singular_values_and_det, unit_ball_volume

#: Configurations per chunk.
CHUNK = 16384
#: Fields of a map, float32 each.
FIELDS = (
    "mve_isotropy",
    "mve_yoshikawa",
    "mfe_yoshikawa",
    "mpe_isotropy",
    "mpe_yoshikawa",
    "pump_worst",
    "pump_mean",
)
#: Boolean fields.
FLAGS = ("near_singular", "stroke_ok")
#: Default isotropy below which a configuration is marked near singular.
NEAR_SINGULAR = 0.05
#: Newton iterations of the xz slice: seeds of the coarse level, then of the fine level.
_NEWTON_COARSE, _NEWTON_FINE = 30, 8
#: Position tolerance of the xz slice's inverse kinematics [m].
IK_TOL = 1e-9


@dataclass(frozen=True)
class WorkspaceMap:
    """Measures over a grid of configurations.

    Attributes:
        grid: "joint" or "xz".
        axes: Grid coordinates per axis: joint names -> angles [rad] (joint grid), or
            "x", "z" -> positions [m] (xz slice).
        fields: Name -> float32 array of the grid's shape (see :data:`FIELDS`), NaN where
            ``reachable`` is False.
        flags: Name -> bool array of the grid's shape (see :data:`FLAGS`).
        reachable: Where a configuration exists (all True on a joint grid).
        q: Configurations (nq, *shape) float32 (xz slice; NaN where unreachable), or None.
        ee: End-effector positions (3, *shape) float32 [m].
        info: Settings and counts (JSON-safe).
    """

    grid: str
    axes: dict[str, np.ndarray]
    fields: dict[str, np.ndarray]
    flags: dict[str, np.ndarray]
    reachable: np.ndarray
    q: np.ndarray | None
    ee: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, ...]:
        return self.reachable.shape


def _pump_and_measures(arm: Arm, k: dict, n: int, near: float) -> dict[str, np.ndarray]:
    """The map's fields for one chunk of :func:`hydromanip.physics.kinematics.evaluate_chunk`."""
    na, nv = arm.n, arm.model.nv
    J = np.empty((3, 3, n))
    for r in range(3):
        for c in range(3):
            J[r, c] = k["J"][r][c]
    Jv = J.transpose(2, 0, 1)
    s, det = singular_values_and_det(Jv)
    s1, s3 = s[:, 0], s[:, 2]
    out = {}
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        iso = np.where(s1 > 0, s3 / s1, 0.0)
        w = np.abs(det)
        c3 = unit_ball_volume(3)
        out["mve_isotropy"] = iso
        out["mve_yoshikawa"] = c3 * w
        out["mfe_yoshikawa"] = np.where(w > 0, c3 / w, np.inf)
        # K_L = diag(p_s A_A) D: D is diagonal for the paper's arm; in general, the SVD
        p_s = arm.circuit.supply_pressure
        KL = np.empty((na, nv, n))
        for i in range(na):
            for c in range(nv):
                KL[i, c] = as_array(mul(p_s * float(arm.cap_area[i]), k["D"][i][c]), n)
        sk, dk = singular_values_and_det(KL.transpose(2, 0, 1))
        out["mpe_isotropy"] = np.where(sk[:, 0] > 0, sk[:, -1] / sk[:, 0], 0.0)
        out["mpe_yoshikawa"] = unit_ball_volume(min(na, nv)) * np.abs(dk)
        # J^-1 by the adjugate: G = D J^-1, rows g_i = dv_i / dx (rod speed per task speed)
        adj = [[None] * 3 for _ in range(3)]
        for i in range(3):
            for j in range(3):
                r0, r1 = [x for x in range(3) if x != j]
                c0, c1 = [x for x in range(3) if x != i]
                minor = J[r0, c0] * J[r1, c1] - J[r0, c1] * J[r1, c0]
                adj[i][j] = minor if (i + j) % 2 == 0 else -minor
        inv_det = 1.0 / det
        Jinv = [[adj[i][j] * inv_det for j in range(3)] for i in range(3)]
        G = [
            [
                as_array(
                    add(
                        add(mul(k["D"][i][0], Jinv[0][j]), mul(k["D"][i][1], Jinv[1][j])),
                        mul(k["D"][i][2], Jinv[2][j]),
                    ),
                    n,
                )
                for j in range(3)
            ]
            for i in range(na)
        ]
        A_A, A_B = arm.cap_area, arm.annulus_area
        norms = [np.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]) for g in G]
        mean = sum((float(A_A[i]) + float(A_B[i])) / 2 * norms[i] for i in range(na))
        out["pump_mean"] = p_s * 0.5 * mean  # E|cos| = 1/2 over the unit sphere in 3-D
        worst = np.zeros(n)
        for choice in range(2**na):
            w3 = [0.0, 0.0, 0.0]
            for i in range(na):
                ci = float(A_A[i]) if choice >> i & 1 else -float(A_B[i])
                w3 = [w3[a] + ci * G[i][a] for a in range(3)]
            np.maximum(worst, np.sqrt(w3[0] ** 2 + w3[1] ** 2 + w3[2] ** 2), out=worst)
        out["pump_worst"] = p_s * worst
        singular = ~(np.isfinite(worst) & (w > 0))
        for name in ("pump_worst", "pump_mean"):
            out[name] = np.where(singular, np.inf, out[name])
    out["near_singular"] = iso < near
    L = np.stack([as_array(v, n) for v in k["L"]])
    cyl = arm.is_cylinder
    lo, hi = arm.closed_length[:, None], (arm.closed_length + arm.stroke)[:, None]
    out["stroke_ok"] = ((lo <= L) & (hi >= L))[cyl].all(axis=0)
    return out


def _check(arm: Arm, axes: str) -> tuple[int, ...]:
    rows = task_rows(axes)
    if len(rows) != 3 or arm.model.nv != 3 or arm.n != 3:
        raise ConfigError(
            f"the map needs an arm with 3 joints and a 3-axis task; this arm has "
            f"{arm.model.nv} joints and the task {axes!r} {len(rows)} axes"
        )
    if arm.model.nq != arm.model.nv:
        raise ConfigError("the map needs joints with one coordinate each (no continuous joints)")
    if not (np.isfinite(arm.lower).all() and np.isfinite(arm.upper).all()):
        raise ConfigError("the map needs finite joint limits; set them in the URDF")
    return rows


def _progress(total: int, desc: str, enabled: bool):
    from tqdm import tqdm

    return tqdm(
        total=total,
        desc=desc,
        unit=" config",
        unit_scale=True,
        disable=not enabled,
        leave=False,
        mininterval=0.2,
    )


def _evaluate_points(arm, chain, rows, q, near, store, idx, bar):
    """Evaluate configurations ``q`` (nq, m) into the flat outputs ``store`` at ``idx``."""
    m = q.shape[1]
    for sl in chunks(m, CHUNK):
        qc = np.ascontiguousarray(q[:, sl])
        k = evaluate_chunk(arm, chain, qc, rows)
        vals = _pump_and_measures(arm, k, qc.shape[1], near)
        at = idx[sl]
        for name, v in vals.items():
            store[name][at] = v
        for a in range(3):
            store["ee"][a, at] = as_array(k["x"][a], qc.shape[1])
        bar.update(qc.shape[1])


def _new_store(size: int, nq: int, with_q: bool) -> dict:
    store = {name: np.full(size, np.nan, np.float32) for name in FIELDS}
    store |= {name: np.zeros(size, bool) for name in FLAGS}
    store["ee"] = np.full((3, size), np.nan, np.float32)
    if with_q:
        store["q"] = np.full((nq, size), np.nan, np.float32)
    return store


def joint_map(
    arm: Arm,
    n: int = 10**6,
    axes: str = "xyz",
    near: float = NEAR_SINGULAR,
    progress: bool = False,
) -> WorkspaceMap:
    """The map over a regular grid of about ``n`` configurations within the joint limits."""
    rows = _check(arm, axes)
    tune_malloc()
    chain = chain_of(arm)
    nq = arm.model.nq
    per = max(2, round(n ** (1 / nq)))
    grids = [np.linspace(arm.lower[j], arm.upper[j], per) for j in range(nq)]
    shape = (per,) * nq
    size = per**nq
    store = _new_store(size, nq, False)
    with _progress(size, "map (joint grid)", progress) as bar:
        # configurations are generated per block of the flat index: memory stays bounded
        block = CHUNK * 16
        for s in range(0, size, block):
            idx = np.arange(s, min(s + block, size))
            sub = np.unravel_index(idx, shape)
            q = np.stack([grids[j][sub[j]] for j in range(nq)])
            _evaluate_points(arm, chain, rows, q, near, store, idx, bar)
    names = arm.robot.joint_names
    return _finish(
        arm,
        "joint",
        dict(zip(names, grids, strict=True)),
        shape,
        store,
        np.ones(shape, bool),
        None,
        {"points_per_joint": per, "near_singular": near},
    )


def _ee_and_jacobian(chain, fid, joint, rows, q):
    poses = chain.poses(q)
    x = chain.frame_position(poses, fid)
    cols = chain.point_jacobian(poses, joint, x)
    n = q.shape[1]
    X = np.stack([as_array(v, n) for v in x])
    J = [[as_array(cols[c][r], n) if c in cols else np.zeros(n) for c in range(3)] for r in rows]
    return X, J


def _newton(arm, chain, rows, target, q, iters):
    """Batch Newton on the end-effector position: q <- clip(q + J^-1 (target - x)).

    Returns the final q (3, m) and the converged mask (error < IK_TOL, inside the limits).
    """
    fid = arm.robot.ee_id
    joint = arm.model.frames[fid].parentJoint
    lo, hi = arm.lower[:, None], arm.upper[:, None]
    active = np.arange(q.shape[1])
    done = np.zeros(q.shape[1], bool)
    for _ in range(iters):
        if not len(active):
            break
        qa = np.ascontiguousarray(q[:, active])
        X, J = _ee_and_jacobian(chain, fid, joint, rows, qa)
        e = target[:, active] - X[list(rows)]
        err = np.sqrt((e * e).sum(axis=0))
        conv = err < IK_TOL
        done[active[conv]] = True
        keep = ~conv
        active, qa, e = active[keep], qa[:, keep], e[:, keep]
        J = [[c[keep] for c in r] for r in J]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            a = J
            det = (
                a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
                - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
                + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
            )
            # Cramer's rule for J dq = e
            cols = [[a[r][c] for r in range(3)] for c in range(3)]
            dq = []
            for c in range(3):
                m = [list(col) for col in cols]
                m[c] = [e[0], e[1], e[2]]
                d = (
                    m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
                    - m[1][0] * (m[0][1] * m[2][2] - m[0][2] * m[2][1])
                    + m[2][0] * (m[0][1] * m[1][2] - m[0][2] * m[1][1])
                )
                dq.append(d / det)
            dq = np.nan_to_num(np.stack(dq), nan=0.0, posinf=0.0, neginf=0.0)
            # a step of at most 0.5 rad per joint keeps the iteration from jumping branches
            dq = np.clip(dq, -0.5, 0.5)
        q[:, active] = np.clip(qa + dq, lo, hi)
    if len(active):
        X, _ = _ee_and_jacobian(chain, fid, joint, rows, np.ascontiguousarray(q[:, active]))
        e = target[:, active] - X[list(rows)]
        done[active[np.sqrt((e * e).sum(axis=0)) < IK_TOL]] = True
    return q, done


def xz_map(
    arm: Arm,
    n: int = 10**6,
    y: float = 0.0,
    axes: str = "xyz",
    near: float = NEAR_SINGULAR,
    progress: bool = False,
) -> WorkspaceMap:
    """The map over the plane y = ``y`` [m]: about ``n`` points on a square-celled grid over the
    box the arm reaches, each solved for a configuration within the joint limits."""
    rows = _check(arm, axes)
    if rows != (0, 1, 2):
        raise ConfigError("the xz slice needs the position task xyz")
    tune_malloc()
    chain = chain_of(arm)
    fid = arm.robot.ee_id
    joint = arm.model.frames[fid].parentJoint
    rng = np.random.default_rng(0)
    # the reachable box, from a sample of the joint space
    qs = rng.uniform(arm.lower, arm.upper, size=(200_000, 3)).T.copy()
    X, _ = _ee_and_jacobian(chain, fid, joint, rows, qs)
    pad = 0.02 * (X.max(axis=1) - X.min(axis=1))
    (x0, _, z0), (x1, _, z1) = X.min(axis=1) - pad, X.max(axis=1) + pad
    ratio = (x1 - x0) / (z1 - z0)
    nz = max(2, round(math.sqrt(n / ratio)))
    nx = max(2, round(n / nz))
    xs, zs = np.linspace(x0, x1, nx), np.linspace(z0, z1, nz)
    # coarse level: seeds from the nearest joint-space sample
    from scipy.spatial import cKDTree

    cx, cz = min(nx, 64), min(nz, 64)
    gx, gz = np.linspace(x0, x1, cx), np.linspace(z0, z1, cz)
    CX, CZ = np.meshgrid(gx, gz, indexing="ij")
    target_c = np.stack([CX.ravel(), np.full(CX.size, y), CZ.ravel()])
    _, near_idx = cKDTree(X.T).query(target_c.T)
    qc, okc = _newton(arm, chain, rows, target_c, qs[:, near_idx].copy(), _NEWTON_COARSE)
    okc = okc.reshape(cx, cz)
    qc = qc.reshape(3, cx, cz)
    shape = (nx, nz)
    size = nx * nz
    store = _new_store(size, 3, True)
    reachable = np.zeros(size, bool)
    tree = cKDTree(np.stack([CX[okc], CZ[okc]], axis=1)) if okc.any() else None
    qc_ok = qc[:, okc]
    with _progress(size, "map (xz slice)", progress) as bar:
        block = CHUNK * 8
        for s in range(0, size, block):
            idx = np.arange(s, min(s + block, size))
            ix, iz = np.unravel_index(idx, shape)
            # try points whose coarse cell has a reachable corner; seed from the nearest one
            fx, fz = ix * (cx - 1) / max(nx - 1, 1), iz * (cz - 1) / max(nz - 1, 1)
            corner = np.zeros(len(idx), bool)
            for dx in (0, 1):
                for dz in (0, 1):
                    corner |= okc[
                        np.minimum(np.floor(fx).astype(int) + dx, cx - 1),
                        np.minimum(np.floor(fz).astype(int) + dz, cz - 1),
                    ]
            bar.update(int((~corner).sum()))
            try_idx = idx[corner]
            if tree is None or not len(try_idx):
                continue
            pts = np.stack([xs[ix[corner]], zs[iz[corner]]], axis=1)
            _, nearest = tree.query(pts)
            target = np.stack([pts[:, 0], np.full(len(pts), y), pts[:, 1]])
            q, ok = _newton(arm, chain, rows, target, qc_ok[:, nearest].copy(), _NEWTON_FINE)
            reachable[try_idx[ok]] = True
            bar.update(int((~ok).sum()))
            store["q"][:, try_idx[ok]] = q[:, ok]
            _evaluate_points(arm, chain, rows, q[:, ok], near, store, try_idx[ok], bar)
    info = {
        "y_m": y,
        "points_x": nx,
        "points_z": nz,
        "near_singular": near,
        "reachable": int(reachable.sum()),
    }
    return _finish(
        arm, "xz", {"x": xs, "z": zs}, shape, store, reachable.reshape(shape), store["q"], info
    )


def _finish(arm, grid, axes, shape, store, reachable, q, info) -> WorkspaceMap:
    fields = {name: store[name].reshape(shape) for name in FIELDS}
    flags = {name: store[name].reshape(shape) & reachable for name in FLAGS}
    qq = None if q is None else q.reshape(q.shape[0], *shape)
    info = {
        "grid": grid,
        "configurations": int(np.prod(shape)),
        "shape": list(shape),
        "robot": arm.robot.source,
        "supply_pressure_Pa": arm.circuit.supply_pressure,
    } | info
    return WorkspaceMap(
        grid=grid,
        axes=axes,
        fields=fields,
        flags=flags,
        reachable=reachable,
        q=qq,
        ee=store["ee"].reshape(3, *shape),
        info=info,
    )


def workspace_map(arm: Arm, grid: str = "joint", n: int = 10**6, **kwargs) -> WorkspaceMap:
    """:func:`joint_map` or :func:`xz_map` by name."""
    if not isinstance(n, int) or n < 4:
        raise ConfigError(f"--n must be a whole number >= 4, got {n}")
    if grid == "joint":
        kwargs.pop("y", None)
        return joint_map(arm, n, **kwargs)
    if grid == "xz":
        return xz_map(arm, n, **kwargs)
    raise ConfigError(f"grid {grid!r} is not one of: joint, xz")


# --- files ----------------------------------------------------------------------------------


def write_npz(wmap: WorkspaceMap, path: str | Path) -> Path:
    """All of the map in one .npz (atomic): fields, flags, reachable, axes, q, ee, info."""
    import json

    from hydromanip.io.output import atomic_path

    arrays = {f"axis_{k}": v for k, v in wmap.axes.items()}
    arrays |= dict(wmap.fields) | dict(wmap.flags)
    arrays |= {"reachable": wmap.reachable, "ee": wmap.ee}
    if wmap.q is not None:
        arrays["q"] = wmap.q
    arrays["info"] = np.array(json.dumps(wmap.info))
    path = Path(path)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
    return path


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

        from hydromanip.io.output import atomic_path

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


def map_command(args) -> int:
    """``hydromanip map``: compute, write ``map.npz`` and ``map_*.png`` into ``args.out``."""
    import time

    from hydromanip.cli import _load_arm
    from hydromanip.io.output import check_writable, write_json

    check_writable(args.out)
    if not (0 <= args.near_singular <= 1):
        raise ConfigError(f"--near-singular must be in [0, 1], got {args.near_singular}")
    arm, _ = _load_arm(args)
    t0 = time.perf_counter()
    wmap = workspace_map(
        arm, args.grid, args.n, y=args.y, near=args.near_singular, progress=not args.quiet
    )
    t1 = time.perf_counter()
    out = Path(args.out)
    write_npz(wmap, out / "map.npz")
    figures = write_figures(wmap, out)
    t2 = time.perf_counter()
    wmap.info["seconds"] = {"compute": round(t1 - t0, 3), "write": round(t2 - t1, 3)}
    write_json(out / "map.json", summary(wmap))
    if not args.quiet:
        n = wmap.info["configurations"]
        print(
            f"{n} configurations ({' x '.join(map(str, wmap.shape))}, {wmap.grid} grid) in "
            f"{t1 - t0:.2f} s ({n / (t1 - t0):,.0f} /s); files in {t2 - t1:.2f} s"
        )
        for line in format_summary(wmap):
            print(line)
        print(f"map written to {out}/ (map.npz, map.json, {len(figures)} figures)")
    return 0


def summary(wmap: WorkspaceMap) -> dict:
    """Ranges of every field over the reachable grid, and the share of flagged points."""
    reach = wmap.reachable
    out = dict(wmap.info)
    out["fields"] = {}
    for name, v in wmap.fields.items():
        x = v[reach]
        x = x[np.isfinite(x)]
        out["fields"][name] = {
            "min": float(x.min()) if x.size else None,
            "median": float(np.median(x)) if x.size else None,
            "max": float(x.max()) if x.size else None,
            "infinite": int((~np.isfinite(v[reach])).sum()),
        }
    out["flags"] = {
        k: float(v[reach].mean()) if reach.any() else 0.0 for k, v in wmap.flags.items()
    }
    return out


def format_summary(wmap: WorkspaceMap) -> list[str]:
    """Lines of the terminal report."""
    s = summary(wmap)
    lines = [f"  {'field':14s} {'min':>11s} {'median':>11s} {'max':>11s}"]
    for name, r in s["fields"].items():
        if r["min"] is None:
            continue
        lines.append(f"  {name:14s} {r['min']:11.4g} {r['median']:11.4g} {r['max']:11.4g}")
    lines.append(
        f"  near singular: {100 * s['flags']['near_singular']:.1f} % of the reachable grid; "
        f"inside every stroke: {100 * s['flags']['stroke_ok']:.1f} %"
    )
    return lines
