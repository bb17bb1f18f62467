"""Time ``analyse()`` against the per-lag direct method: ``python scripts/bench_analysis.py``.

4000 samples (8 s at the paper's 500 Hz) and 24 measure columns (smooth, noisy and spiky,
like condition numbers near a singularity), the default 2 s windows, 1 s steps and 0.5 s
lags: window 1000, 7 windows, 501 lags. The baseline is ``analyse()`` with the eq. 24
windowed cross-correlation replaced by one vectorised two-pass Pearson per lag (below).
``--old-module path/to/correlation.py`` also times the ``analyse()`` of a whole other version
of the module (e.g. one from ``git show``).

Prints the median wall time of 5 runs after a warm-up (and the process CPU time, which is
less disturbed by other load), the ratio and the largest difference of any reported number.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import sys
import time
from collections.abc import Callable
from unittest import mock

import numpy as np

from hydromanip.physics.measures import MEASURES
from hydromanip.studies import correlation as analysis

RATE = 500.0


def direct_pearson(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Eq. 24 at lag 0 along the last axis, two passes."""
    ac = a - a.mean(axis=-1, keepdims=True)
    bc = b - b.mean(axis=-1, keepdims=True)
    num = np.mean(ac * bc, axis=-1)
    den = np.sqrt(np.mean(ac * ac, axis=-1)) * np.sqrt(np.mean(bc * bc, axis=-1))
    ok = ~(analysis._flat(a) | analysis._flat(b)) & (den > 0)
    return np.clip(np.divide(num, den, out=np.zeros_like(num), where=ok), -1.0, 1.0)


def direct_lagged_cc(a: np.ndarray, b: np.ndarray, max_lag: int) -> np.ndarray:
    """``_lagged_cc`` lag by lag: one Pearson pass over the rows of ``a`` per lag."""
    lags, n = np.arange(-max_lag, max_lag + 1), a.shape[-1]
    cc = np.empty((len(a), lags.size))
    for k, tau in enumerate(lags):
        i0, i1 = max(0, -tau), n - max(0, tau)  # pairs (a_i, b_{i+tau}), i0 <= i < i1
        cc[:, k] = direct_pearson(a[:, i0:i1], b[i0 + tau : i1 + tau])
    return cc


def signals(n: int, n_columns: int, seed: int = 0) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Pump-power-like signal and ``n_columns`` measure-like columns (smooth, noisy, spiky)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / RATE
    power = 300.0 + 80.0 * np.sin(2 * np.pi * t / 4.0) + 5.0 * rng.standard_normal(n)
    columns = {}
    for i in range(n_columns):
        prefix = ("mpe", "mpe_nl", "mve", "mfe")[i % 4]
        phase = rng.uniform(0, 2 * np.pi)
        smooth = np.sin(2 * np.pi * t / 4.0 + phase) + 0.3 * np.sin(2 * np.pi * t / 1.3)
        x = 1.0 + 0.2 * smooth + 1e-3 * rng.standard_normal(n)
        if i % 3 == 2:
            x = 1.0 / np.abs(x - 0.85)  # spiky, like a condition number near a singularity
        columns[f"{prefix}_{MEASURES[(i // 4) % 4]}_{i}"] = x
    return columns, power


def median_time(f: Callable[[], object], runs: int) -> tuple[float, float]:
    """Median wall and CPU time of ``runs`` calls of ``f`` after one warm-up call."""
    f()
    wall, cpu = [], []
    for _ in range(runs):
        t0, c0 = time.perf_counter(), time.process_time()
        f()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu)


def load_module(path: str):
    """Another version of hydromanip/analysis.py, importable beside the installed one."""
    name = "hydromanip._bench_other_analysis"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def _numbers(obj: object) -> list[float]:
    if isinstance(obj, dict):
        return [v for k in sorted(obj) for v in _numbers(obj[k])]
    if isinstance(obj, list):
        return [v for x in obj for v in _numbers(x)]
    return [float(obj)] if isinstance(obj, int | float) and not isinstance(obj, bool) else []


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=4000)
    parser.add_argument("--columns", type=int, default=24)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--old-module", help="path of another analysis.py to time as well")
    args = parser.parse_args(argv)
    columns, power = signals(args.samples, args.columns)

    def new() -> dict:
        return analysis.analyse(columns, power, RATE)

    def old() -> dict:
        with mock.patch.object(analysis, "_lagged_cc", direct_lagged_cc):
            return analysis.analyse(columns, power, RATE)

    runs = {"old (per-lag direct)": old, "new (all lags at once)": new}
    if args.old_module:
        other = load_module(args.old_module)
        runs[f"{args.old_module}"] = lambda: other.analyse(columns, power, RATE)
    times = {name: median_time(f, args.runs) for name, f in runs.items()}
    w = new()["window"]
    print(
        f"analyse(): {args.samples} samples x {args.columns} columns, window {w['window']}, "
        f"step {w['step']}, {2 * w['max_lag'] + 1} lags; median of {args.runs} runs"
    )
    reference = _numbers(new())
    for name, (wall, cpu) in times.items():
        out = _numbers(runs[name]())
        assert len(out) == len(reference)
        diff = max((abs(x - y) for x, y in zip(out, reference, strict=True)), default=0.0)
        print(f"  {name:24s} {wall * 1e3:8.1f} ms  (CPU {cpu * 1e3:7.1f} ms)  max diff {diff:.1e}")
    (t_old, c_old), (t_new, c_new) = times["old (per-lag direct)"], times["new (all lags at once)"]
    print(f"  speed-up {t_old / t_new:.1f}x (CPU {c_old / c_new:.1f}x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
