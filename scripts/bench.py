"""Benchmark of the analysis of the paper's arm: samples/s of each stage and of the whole, for
N = 10^3 .. 10^6 samples, against (a) the straightforward per-sample loop over Pinocchio (the
arm's "pinocchio" backend) and (b) roboticstoolbox-python where it is installed
(``pip install -e ".[bench]"``).

    python scripts/bench.py [--sizes 1e3,1e4,1e5,1e6] [--repeats 5] [--json FILE] [--quick]

Every figure is the median of ``--repeats`` timed runs after one untimed warm-up run. The
baselines are timed on at most ``--loop-max`` / ``--rtb-max`` samples of the same trajectory
(their cost per sample does not depend on N) and the ratios compare samples per second.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import pinocchio as pin  # noqa: E402
import scipy  # noqa: E402

from hydromanip.model.actuators import load_actuators  # noqa: E402
from hydromanip.model.arm import build_arm  # noqa: E402
from hydromanip.model.robot import DEFAULT_ACTUATORS, load_robot  # noqa: E402
from hydromanip.physics import _fast, dynamics  # noqa: E402
from hydromanip.physics import measures as plain_measures  # noqa: E402
from hydromanip.physics._fast import (  # noqa: E402
    actuator_forces,
    rod_velocities,
    singular_values_and_det,
)
from hydromanip.physics.drives import bernoulli_ratio, drive_of  # noqa: E402
from hydromanip.physics.dynamics import joint_torques  # noqa: E402
from hydromanip.physics.feasibility import feasibility  # noqa: E402
from hydromanip.physics.kinematics import evaluate  # noqa: E402
from hydromanip.physics.measures import (  # noqa: E402
    measures_from_singular_values,
    rank_rtol,
)
from hydromanip.physics.trajectory import Circle, track  # noqa: E402
from hydromanip.studies import correlation as analysis  # noqa: E402
from hydromanip.studies import pipeline  # noqa: E402

#: The environment variables that change how this process gets memory: glibc's malloc
#: tunables and numpy's huge-page advice (README, "Speed": repeated analyses in one process).
MEMORY_SETTINGS = ("GLIBC_TUNABLES", "NUMPY_MADVISE_HUGEPAGE")

STAGES = ("trajectory", "kinematics", "dynamics", "hydraulics", "measures", "analysis")


def timed(fn, repeats: int) -> tuple[float, object]:
    """Median wall time [s] of ``repeats`` calls after one warm-up call, and the last result."""
    out = fn()
    times = []
    for _ in range(repeats):
        out = None  # free the previous result first: one result alive at a time
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times)), out


def machine() -> dict:
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions = {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "pinocchio": pin.__version__,
    }
    try:
        import roboticstoolbox

        versions["roboticstoolbox-python"] = roboticstoolbox.__version__
    except ImportError:
        versions["roboticstoolbox-python"] = None
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "system": f"{platform.system()} {platform.release()}",
        "versions": versions,
        "threads_rnea": int(os.environ.get("HYDROMANIP_THREADS", os.cpu_count() or 1)),
        "load_average_at_start": [round(x, 2) for x in os.getloadavg()],
        "memory_settings": {k: os.environ[k] for k in MEMORY_SETTINGS if k in os.environ},
    }


def trajectory_of(arm, traj, circle, n: int):
    """``traj`` repeated lap after lap to ``n`` samples (the analysis cost does not depend on
    the values; the laps are whole, so the tiled motion is the periodic motion itself)."""
    idx = np.arange(n) % len(traj.t)
    fields = {k: getattr(traj, k)[idx] for k in ("q", "dq", "ddq", "x_ref", "dx_ref")}
    damped = None if traj.damped is None else traj.damped[idx]
    return dataclasses.replace(traj, t=np.arange(n) / circle.rate, damped=damped, **fields)


def fast_stages(arm, circle, traj, repeats: int, analysis_max: int) -> dict:
    """Seconds of each fast stage on ``traj`` (the stages chained as the pipeline does)."""
    q, dq, ddq = traj.q, traj.dq, traj.ddq
    out = {}
    out["kinematics"], kin = timed(lambda: evaluate(arm, q), repeats)

    def dyn():
        tau = joint_torques(arm, q, dq, ddq)
        return tau, actuator_forces(kin.D, tau), rod_velocities(kin.D, dq)

    out["dynamics"], (_, F, v) = timed(dyn, repeats)

    def hyd():
        drive = drive_of(arm)
        h = drive.state(arm, F, v)
        P_p = drive.power_pressure(h)
        K_L, K = drive.power_maps(kin.D, h, P_p, v)
        feasibility(arm, q, kin.L, h)
        bernoulli_ratio(h, P_p, v)
        return K_L, K

    out["hydraulics"], (K_L, K) = timed(hyd, repeats)

    def measures():  # as the pipeline: J's singular values once for both of its ellipsoids
        s, _ = singular_values_and_det(kin.J)
        rtol = rank_rtol(kin.J.shape)
        J = [measures_from_singular_values(s, kind, rtol) for kind in ("velocity", "force")]
        P = [singular_values_and_det(M)[0] for M in (K_L, K)]
        return J, [measures_from_singular_values(p, "velocity", rtol) for p in P]

    out["measures"], _ = timed(measures, repeats)
    out["whole"], result = timed(lambda: pipeline.analyse_trajectory(arm, circle, traj), repeats)
    cols = result.columns()
    m = min(len(q), analysis_max)
    measures = {k: v[:m] for k, v in cols.items() if k.startswith(("mve_", "mfe_", "mpe", "det_"))}
    t, _ = timed(lambda: analysis.analyse(measures, cols["P_pump"][:m], circle.rate), 1)
    out["analysis"] = t * len(q) / m  # per-sample rate measured on m samples
    out["analysis_samples"] = m
    return out, result


#: The fast paths of hydromanip.physics._fast and the plain functions they stand for.
FAST_PATHS = {
    "singular values + det of J": ("singular_values_and_det", "measures", "J"),
    "singular values + det of K_L": ("singular_values_and_det", "measures", "K_L"),
    "actuator forces": ("actuator_forces", "dynamics", "F"),
    "rod velocities": ("rod_velocities", "dynamics", "v"),
}


def fast_against_plain(result, repeats: int) -> dict:
    """Seconds of each fast path of hydromanip.physics._fast and of its plain version on the
    same arrays (``result``: the whole analysis), one after the other."""
    args = {
        "J": (result.kin.J,),
        "K_L": (result.K_L,),
        "F": (result.kin.D, result.tau),
        "v": (result.kin.D, result.traj.dq),
    }
    plain = {"measures": plain_measures, "dynamics": dynamics}
    out = {}
    for label, (name, module, key) in FAST_PATHS.items():
        fast_fn, plain_fn = getattr(_fast, name), getattr(plain[module], name)
        a = args[key]
        t_fast, _ = timed(lambda f=fast_fn, a=a: f(*a), repeats)
        t_plain, _ = timed(lambda f=plain_fn, a=a: f(*a), repeats)
        out[label] = {"fast": t_fast, "plain": t_plain}
    return out


def minimal_loop(arm, traj, n: int) -> float:
    """Seconds per sample of the leanest per-sample loop: frame Jacobian + rnea."""
    model, data = arm.model, arm.data
    fid = arm.robot.ee_id
    q, dq, ddq = traj.q[:n], traj.dq[:n], traj.ddq[:n]

    def run():
        for k in range(n):
            pin.computeFrameJacobian(model, data, q[k], fid, pin.LOCAL_WORLD_ALIGNED)
            pin.rnea(model, data, q[k], dq[k], ddq[k])

    return timed(run, 2)[0] / n


def rtb_loop(arm, traj, n: int) -> dict | None:
    """Seconds per sample of roboticstoolbox-python: jacob0 + manipulability, and rne."""
    try:
        import roboticstoolbox as rtb
    except ImportError:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "arm.urdf"
        path.write_text(arm.robot.urdf)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            robot = rtb.Robot.URDF(str(path))
    q, dq, ddq = traj.q[:n], traj.dq[:n], traj.ddq[:n]
    ee = arm.robot.ee_frame

    def kin():
        for k in range(n):
            J = robot.jacob0(q[k], end=ee)
            robot.manipulability(J=J, axes="trans")

    n_dyn = max(1, n // 4)  # rne is ~1 ms per sample

    def dyn():
        for k in range(n_dyn):
            robot.rne(q[k], dq[k], ddq[k])

    import contextlib
    import io

    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("ignore")
        t_kin = timed(kin, 2)[0] / n
        t_dyn = timed(dyn, 1)[0] / n_dyn
    return {
        "jacob0_manipulability": t_kin,
        "rne": t_dyn,
        "whole": t_kin + t_dyn,
        "samples": n,
        "rne_samples": n_dyn,
    }


def max_difference(fast, ref) -> float:
    """Largest relative difference over all timeseries columns (floor: 1e-3 of the column's
    largest magnitude, of the largest coordinate for the positions x, y, z: as
    tests/test_batch.py)."""
    worst = 0.0
    cf, cr = fast.columns(), ref.columns()
    reach = np.abs(ref.kin.x).max()
    for name, b in cr.items():
        a, b = np.asarray(cf[name], float), np.asarray(b, float)
        fin = np.isfinite(b)
        if not fin.any():
            continue
        magnitude = reach if name in ("x", "y", "z") else np.abs(b[fin]).max()
        scale = np.maximum(np.abs(b[fin]), 1e-3 * magnitude)
        scale[scale == 0] = 1.0
        worst = max(worst, float((np.abs(a[fin] - b[fin]) / scale).max()))
    return worst


def _children_cpu() -> float:
    """CPU time [s] (user + system) of this process's ended children and theirs."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def shell_timing(cmd: list[str], repeats: int, root: Path = ROOT) -> dict:
    """Median wall time [s] of a command (imports and file writing included), and the median
    CPU time [s] of its processes (the figure processes included): on a loaded machine the
    CPU time is the steadier figure. It runs in ``root``, whose hydromanip it imports."""
    times, cpu = [], []
    env = os.environ | {"PYTHONPATH": str(root)}
    for _ in range(repeats):
        t, c = time.perf_counter(), _children_cpu()
        subprocess.run(
            cmd,
            check=True,
            cwd=root,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        times.append(time.perf_counter() - t)
        cpu.append(_children_cpu() - c)
    return {"seconds": float(np.median(times)), "runs": times, "cpu_seconds": float(np.median(cpu))}


def run_command(extra: list[str], repeats: int, root: Path = ROOT) -> dict:
    """Median wall time [s] of ``run_circle.py --no-viewer`` of the checkout ``root`` with
    ``extra`` options (every file written), its samples (the rows of timeseries.csv) and the
    size of its standalone page [bytes]."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "scripts/run_circle.py", "--no-viewer", "--quiet", "--out", tmp]
        out = shell_timing([*cmd, *extra], repeats, root)
        summary = json.loads((Path(tmp) / "summary.json").read_text())
        out["samples"] = int(summary["samples"])
        out["page_bytes"] = (Path(tmp) / "ellipsoids.html").stat().st_size
    return out


def peak_run(cmd: list[str]) -> dict:
    """Wall time [s], CPU time [s] and peak resident memory [bytes] of one command: the
    ``ru_maxrss`` of ``wait4``, the largest of the command's process and of its waited
    descendants (the figure processes)."""
    t = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode:
        sys.exit(f"{' '.join(cmd)} failed: {proc.stderr.read().decode().strip()}")
    return {
        "seconds": wall,
        "cpu_seconds": usage.ru_utime + usage.ru_stime,
        "peak_bytes": usage.ru_maxrss * 1024,
    }


#: The command line of the checkout (``python -c``, run from its root).
_CLI = "import sys; from hydromanip.cli import main; sys.exit(main(sys.argv[1:]))"
#: The longest circle of :func:`memory_costs` [samples] (10^7 would take ~10 min).
CIRCLE_MEMORY_MAX = 10**6


def _peak_text(r: dict) -> str:
    return (
        f"{r['seconds']:.1f} s, {r['cpu_seconds']:.1f} s CPU, {r['peak_bytes'] / 1e6:.0f} MB peak"
    )


def memory_costs(rows: list[int]) -> list[dict]:
    """Peak memory of ``hydromanip run --joint-trajectory LOG --format parquet`` on logs of
    ``rows`` rows (scripts/make_long_log.py: the example arm's log at 500 Hz, repeated), and of
    the circle at as many samples (``--laps``, parquet); the slope between sizes is the memory
    of an extra sample."""
    sys.path.insert(0, str(ROOT / "scripts"))
    from make_long_log import write_long_log

    out = []
    cli = [sys.executable, "-c", _CLI, "run", "--no-viewer", "--quiet"]
    cli += ["--format", "parquet", "--max-memory", "1e6"]
    for n in rows:
        with tempfile.TemporaryDirectory() as tmp:
            log = Path(tmp) / "log.csv"
            write_long_log(log, n, 500.0)
            size = log.stat().st_size
            entry = {"rows": n, "log_bytes": size}
            entry["log"] = peak_run([*cli, "--joint-trajectory", str(log), "--out", f"{tmp}/l"])
        text = _peak_text(entry["log"])
        if n <= CIRCLE_MEMORY_MAX:
            with tempfile.TemporaryDirectory() as tmp:
                laps = max(1, round(n / Circle().samples_per_lap))
                entry["circle"] = peak_run([*cli, "--laps", str(laps), "--out", f"{tmp}/c"])
            text += f"; circle {_peak_text(entry['circle'])}"
        out.append(entry)
        print(f"{n:.0e} samples: log ({size / 1e6:.0f} MB) {text}", flush=True)
    for a, b in itertools.pairwise(out):
        for kind in (k for k in ("log", "circle") if k in a and k in b):
            slope = (b[kind]["peak_bytes"] - a[kind]["peak_bytes"]) / (b["rows"] - a["rows"])
            print(f"{kind}: {a['rows']:.0e} -> {b['rows']:.0e}: {slope:.0f} bytes per sample")
    return out


def _per_extra_sample(short: dict, long: dict) -> dict:
    extra = long["samples"] - short["samples"]
    return {
        "us_per_extra_sample": 1e6 * (long["seconds"] - short["seconds"]) / extra,
        "cpu_us_per_extra_sample": 1e6 * (long["cpu_seconds"] - short["cpu_seconds"]) / extra,
    }


def _alternating(trees: dict[str, Path], laps: int, repeats: int) -> dict[str, dict]:
    """The default circle and ``laps`` laps of each checkout of ``trees``, the checkouts in
    turn (in reverse order every other round, so a slow spell of the machine hits all), then
    the medians of each."""
    runs: dict[str, dict[str, list[dict]]] = {name: {"short": [], "long": []} for name in trees}
    names = list(trees)
    for r in range(repeats):
        for name in names if r % 2 == 0 else names[::-1]:
            runs[name]["short"].append(run_command([], 1, trees[name]))
            runs[name]["long"].append(run_command(["--laps", str(laps)], 1, trees[name]))

    def median(parts: list[dict]) -> dict:
        out = dict(parts[0])
        for key in ("seconds", "cpu_seconds"):
            out[key] = float(np.median([p[key] for p in parts]))
        out["runs"] = [p["seconds"] for p in parts]
        return out

    out = {}
    for name, got in runs.items():
        short, long = median(got["short"]), median(got["long"])
        out[name] = short | {"long": long, **_per_extra_sample(short, long)}
    return out


def command_costs(repeats: int, quick: bool, baseline: Path | None = None) -> dict:
    """The whole command as a user meets it: the default circle (2 laps, 4000 samples), a
    long run (50 laps, 10^5 samples; 10 laps with ``--quick``) and, from the two, the cost of
    each extra sample end to end; the standalone page of the paper's arm and of ur5. With a
    ``baseline`` checkout, its command is timed in alternation with this one's."""
    laps = 10 if quick else 50
    trees = {"this": ROOT} | ({"baseline": baseline} if baseline else {})
    timed_trees = _alternating(trees, laps, repeats)
    for name, got in timed_trees.items():
        label = "run_circle.py" if name == "this" else f"baseline {baseline}: run_circle.py"
        long = got["long"]
        print(
            f"{label} --no-viewer (default circle): {got['seconds']:.2f} s wall, "
            f"{got['cpu_seconds']:.2f} s CPU; --laps {laps} ({long['samples']} samples): "
            f"{long['seconds']:.2f} s wall, {got['us_per_extra_sample']:.1f} us per extra "
            f"sample end to end ({long['cpu_seconds']:.2f} s CPU, "
            f"{got['cpu_us_per_extra_sample']:.1f} us of CPU per extra sample)"
        )
    short = timed_trees["this"]
    ur5 = run_command(["--robot", "ur5"], 1)
    print(
        f"standalone page: paper's arm {short['page_bytes'] / 1e6:.2f} MB, "
        f"ur5 {ur5['page_bytes'] / 1e6:.2f} MB"
    )
    return short | {"ur5": ur5, "baseline": timed_trees.get("baseline")}


FRESH_SNIPPET = """
import json, sys, time
sys.path.insert(0, "scripts")
from bench import DEFAULT_ACTUATORS, Circle, build_arm, load_actuators, load_robot, pipeline
from bench import track, trajectory_of
arm = build_arm(load_robot(), load_actuators(DEFAULT_ACTUATORS))
circle = Circle(laps=1)
lap = track(arm, circle)
pipeline.analyse_trajectory(arm, circle, lap)  # imports and first-call costs, small
traj = trajectory_of(arm, lap, circle, int(sys.argv[1]))
t = time.perf_counter(); pipeline.analyse_trajectory(arm, circle, traj)
print(json.dumps({"seconds": time.perf_counter() - t}))
"""


def fresh_process_rates(sizes: list[int]) -> dict:
    """Samples per second of one whole analysis, the first of its size in a fresh process
    (every array of the result is fresh memory, as in a command's single run), median of 3."""
    rates = {}
    for n in sizes:
        runs = []
        for _ in range(3):
            res = subprocess.run(
                [sys.executable, "-c", FRESH_SNIPPET, str(n)],
                check=True,
                capture_output=True,
                text=True,
                cwd=ROOT,
            )
            runs.append(json.loads(res.stdout.strip().splitlines()[-1])["seconds"])
        rates[str(n)] = n / float(np.median(runs))
        print(f"whole analysis, first call in a fresh process, N={n}: {fmt_rate(rates[str(n)])}/s")
    return rates


MAP_SNIPPET = """
import sys, time, json
from hydromanip.model.actuators import load_actuators
from hydromanip.model.arm import build_arm
from hydromanip.model.robot import DEFAULT_ACTUATORS, load_robot
from hydromanip.studies.workspace_map import workspace_map
from hydromanip.physics.drives import drive_of
arm = build_arm(load_robot(), load_actuators(DEFAULT_ACTUATORS))
grid, n = sys.argv[1], int(float(sys.argv[2]))
workspace_map(arm, grid, 4096)
t = time.perf_counter(); m = workspace_map(arm, grid, n); dt = time.perf_counter() - t
# the peak resident memory of this process image (ru_maxrss would include the parent's)
status = open("/proc/self/status").read().split("VmHWM:")[1]
rss = int(status.split()[0]) / 1024
print(json.dumps({"seconds": dt, "configurations": m.info["configurations"], "max_rss_MB": rss}))
"""


def map_timing(grid: str, n: float, repeats: int) -> dict:
    runs = []
    for _ in range(repeats):
        res = subprocess.run(
            [sys.executable, "-c", MAP_SNIPPET, grid, str(n)],
            check=True,
            capture_output=True,
            text=True,
            cwd=ROOT,
        )
        runs.append(json.loads(res.stdout.strip().splitlines()[-1]))
    out = runs[0] | {"seconds": float(np.median([r["seconds"] for r in runs]))}
    out["max_rss_MB"] = max(r["max_rss_MB"] for r in runs)
    out["per_second"] = out["configurations"] / out["seconds"]
    return out


def fmt_rate(x: float | None) -> str:
    if x is None:
        return "-"
    for unit, scale in (("M", 1e6), ("k", 1e3)):
        if x >= scale:
            return f"{x / scale:.3g}{unit}"
    return f"{x:.3g}"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--sizes", default="1e3,1e4,1e5,1e6", help="N values (comma separated)")
    p.add_argument("--repeats", type=int, default=5, help="timed runs per figure (median)")
    p.add_argument("--json", type=Path, help="write the results to this JSON file")
    p.add_argument("--loop-max", type=float, default=2e4, help="samples of baseline (a)")
    p.add_argument("--rtb-max", type=float, default=400, help="samples of baseline (b)")
    p.add_argument(
        "--track-max",
        type=float,
        default=4e3,
        help="samples of track() timed: whole laps of the default circle at its rate",
    )
    p.add_argument("--analysis-max", type=float, default=2e5, help="samples of the correlation")
    p.add_argument("--no-map", action="store_true", help="skip hydromanip map timings")
    p.add_argument("--no-cli", action="store_true", help="skip the run_circle.py timing")
    p.add_argument("--quick", action="store_true", help="sizes 1e3,1e4; 2 repeats; small maps")
    p.add_argument(
        "--fresh",
        action="store_true",
        help="also time one whole analysis per size in a fresh process (fresh memory)",
    )
    p.add_argument(
        "--baseline",
        type=Path,
        help="a checkout of another commit (git worktree add DIR COMMIT) whose run_circle.py "
        "is timed in alternation with this one's",
    )
    p.add_argument(
        "--memory",
        help="only the peak memory of a joint log and a circle run of these samples "
        "(comma separated, e.g. 1e5,1e6,1e7; the 10^7-row log is 1.8 GB in a temporary folder)",
    )
    args = p.parse_args(argv)
    if args.memory:
        report = {
            "machine": machine(),
            "memory": memory_costs([int(float(s)) for s in args.memory.split(",")]),
        }
        if args.json:
            args.json.write_text(json.dumps(report, indent=2))
        return 0
    if args.quick:
        args.sizes, args.repeats = "1e3,1e4", 2
    sizes = [int(float(s)) for s in args.sizes.split(",")]
    info = machine()
    print(
        f"machine: {info['cpu']}, {info['cores']} cores, {info['system']}, load average "
        f"{' '.join(map(str, info['load_average_at_start']))} (other work slows every row)"
    )
    print("versions: " + ", ".join(f"{k} {v}" for k, v in info["versions"].items()))
    settings = " ".join(f"{k}={v}" for k, v in info["memory_settings"].items())
    print(f"memory settings: {settings or 'the defaults (glibc, numpy)'}")
    arm = build_arm(load_robot(), load_actuators(DEFAULT_ACTUATORS))
    base_circle = Circle()

    # trajectory generation: track() of the default circle at its own rate, over the whole
    # laps nearest track-max samples (4000: the default run itself)
    laps = max(1, round(args.track_max / base_circle.samples_per_lap))
    circle_t = Circle(laps=laps)
    t_track, lap = timed(lambda: track(arm, circle_t), args.repeats)
    n_track = len(lap.t)
    track_rate = n_track / t_track
    print(
        f"trajectory (track, exact IK): {n_track} samples ({laps} laps at {circle_t.rate:g} Hz) "
        f"in {t_track:.3f} s, {1e6 * t_track / n_track:.2f} us/sample"
    )

    reference = dataclasses.replace(arm, backend="pinocchio")
    results = {}
    for n in sizes:
        traj = trajectory_of(arm, lap, circle_t, n)
        t, whole_result = fast_stages(arm, circle_t, traj, args.repeats, int(args.analysis_max))
        rate = {
            k: n / t[k]
            for k in ("kinematics", "dynamics", "hydraulics", "measures", "analysis", "whole")
        }
        rate["trajectory"] = track_rate
        entry = {"N": n, "seconds": t, "samples_per_s": rate}
        entry["fast_paths"] = fast_against_plain(whole_result, args.repeats)
        del whole_result
        nl = min(n, int(args.loop_max))
        sub = trajectory_of(arm, lap, circle_t, nl)
        t_loop, ref = timed(
            lambda sub=sub: pipeline.analyse_trajectory(reference, circle_t, sub), 1
        )
        fast_sub = pipeline.analyse_trajectory(arm, circle_t, sub)
        entry["loop"] = {
            "samples": nl,
            "samples_per_s": nl / t_loop,
            "minimal_loop_samples_per_s": 1 / minimal_loop(arm, sub, min(nl, 5000)),
            "max_relative_difference": max_difference(fast_sub, ref),
        }
        rtb = rtb_loop(arm, sub, min(nl, int(args.rtb_max)))
        entry["rtb"] = None if rtb is None else rtb | {"samples_per_s": 1 / rtb["whole"]}
        results[n] = entry
        print(
            f"N = {n}: whole {fmt_rate(rate['whole'])}/s, loop {fmt_rate(nl / t_loop)}/s, "
            f"max rel diff {entry['loop']['max_relative_difference']:.1e}",
            flush=True,
        )

    # the table: samples/s
    def row(label, cell):
        return f"{label:34s}" + "".join(f"{cell(results[n]):>12s}" for n in sizes)

    def whole(r):
        return r["samples_per_s"]["whole"]

    head = f"{'stage':34s}" + "".join(f"{'N=' + f'{n:.0e}'.replace('+0', ''):>12s}" for n in sizes)
    lines = [head, "-" * len(head)]
    labels = {
        "whole": "whole analysis (fast)",
        "trajectory": f"trajectory (track, {n_track} at {circle_t.rate:g} Hz)",
        "analysis": "analysis (correlation)",
    }
    for stage in (*STAGES, "whole"):
        lines.append(
            row(labels.get(stage, stage), lambda r, s=stage: fmt_rate(r["samples_per_s"][s]))
        )
    have_rtb = all(results[n]["rtb"] for n in sizes)
    lines += [
        row("(a) per-sample loop, whole", lambda r: fmt_rate(r["loop"]["samples_per_s"])),
        row(
            "    minimal loop (frame J + rnea)",
            lambda r: fmt_rate(r["loop"]["minimal_loop_samples_per_s"]),
        ),
        row(
            "(b) roboticstoolbox-python",
            lambda r: fmt_rate(r["rtb"]["samples_per_s"]) if have_rtb else "n/a",
        ),
        row("ratio fast / (a)", lambda r: f"{whole(r) / r['loop']['samples_per_s']:.1f}x"),
        row(
            "ratio fast / minimal loop",
            lambda r: f"{whole(r) / r['loop']['minimal_loop_samples_per_s']:.1f}x",
        ),
    ]
    if have_rtb:
        lines.append(
            row("ratio fast / (b)", lambda r: f"{whole(r) / r['rtb']['samples_per_s']:.0f}x")
        )
    lines.append(
        row(
            "max rel. difference fast vs (a)",
            lambda r: f"{r['loop']['max_relative_difference']:.1e}",
        )
    )
    lines.append("fast path / plain version (seconds; hydromanip.physics._fast)")
    for label in FAST_PATHS:
        lines.append(
            row(
                f"  {label}",
                lambda r, k=label: (
                    f"{r['fast_paths'][k]['plain'] / r['fast_paths'][k]['fast']:.1f}x"
                ),
            )
        )
    table = "\n".join(lines)
    print()
    print(f"samples per second (median of {args.repeats} runs after a warm-up)")
    print(table)
    report = {
        "machine": info,
        "repeats": args.repeats,
        "track": {"samples": n_track, "seconds": t_track, "us_per_sample": 1e6 * t_track / n_track},
        "sizes": {str(n): r for n, r in results.items()},
        "table": table,
    }
    if 10**4 in results and 10**6 in results:
        lin = results[10**4]["samples_per_s"]["whole"] / results[10**6]["samples_per_s"]["whole"]
        report["linearity_1e6_over_1e4"] = lin
        print(f"per-sample time at 1e6 / at 1e4: {lin:.2f}")
    if not args.no_map:
        maps = {}
        for grid, n in (("joint", 1e6), ("xz", 1e6), ("joint", 1e7)):
            if args.quick:
                n = n / 100
            maps[f"{grid} {n:.0e}"] = map_timing(grid, n, 1 if n > 2e6 else min(3, args.repeats))
            r = maps[f"{grid} {n:.0e}"]
            print(
                f"map {grid} grid, {r['configurations']} configurations: {r['seconds']:.2f} s "
                f"({fmt_rate(r['per_second'])}/s), peak memory {r['max_rss_MB']:.0f} MB"
            )
        with tempfile.TemporaryDirectory() as tmp:
            cmd = [
                sys.executable,
                "-c",
                "import sys; from hydromanip.cli import main; sys.exit(main(sys.argv[1:]))",
                "map",
                "--quiet",
                "--out",
                tmp,
            ]
            if args.quick:
                cmd += ["--n", "10000"]
            maps["command"] = shell_timing(cmd, min(3, args.repeats))
        n_cmd = "10^4" if args.quick else "10^6"
        print(f"hydromanip map ({n_cmd}, files included): {maps['command']['seconds']:.2f} s wall")
        report["map"] = maps
    if not args.no_cli:
        report["run_circle"] = command_costs(min(3, args.repeats), args.quick, args.baseline)
    if args.fresh:
        report["fresh_process"] = fresh_process_rates(sizes)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2) + "\n")
        print(f"written {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
