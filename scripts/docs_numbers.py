"""Regenerate the numbers the docs quote from runs on this machine.

Each quoted block lies between ``<!-- numbers:NAME -->`` and ``<!-- /numbers:NAME -->`` in a
docs file; this script runs the commands behind it and rewrites the block, stating the command,
the commit and the machine, so that no number in it can go stale unnoticed. Run it from the
repository (about 20 minutes on a 2-core machine; ``--blocks`` picks some):

    python scripts/docs_numbers.py

Blocks (``--blocks``, default all):

- ``optimize`` (docs/optimize.md): the full search's placements (evaluated, reachable,
  feasible), its time and the quick search's (~3 minutes); the searches count the pump's
  energy (``--energy supply``), as docs/optimize.md does;
- ``optimize-spearman`` (docs/optimize.md): the table of each measure's Spearman rho with the
  pump energy across the placements searched, its direction and the energy at its optimum, for
  the default search and a longer one (``--long-args``; ~3 minutes more);
- ``optimize-paper`` (docs/optimize.md): the energy where the paper's directions put the task,
  in the same two searches, and the signs found against Table 2;
- ``optimize-rates`` (docs/optimize.md): how the energy per lap converges with the rate, at
  the default placement and at the full search's optimum (seconds, after that search);
- ``erd-circles`` (docs/own_arm.md): ``scripts/erd_circles.py``'s table of the automatic
  circle of each example-robot-data arm the docs name (``--erd-robots``; ~10 minutes);
- ``run-correlations`` (README.md and docs/physics.md): the correlation table the default run
  prints (``hydromanip run --no-viewer``), with its intervals and verdicts;
- ``reproduce`` (docs/reproduce.md): what ``hydromanip reproduce`` prints.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def _machine() -> str:
    """The CPU model and the cores, e.g. "Intel Xeon ..., 2 cores"."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores"


def _commit() -> str:
    """The checkout's commit (short), "+" when the work tree differs from it."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=REPO,
            capture_output=True,
            text=True,
        ).stdout.strip()
    except OSError:
        return "unknown"
    return (head or "unknown") + ("+" if dirty else "")


_CLI = "import sys; from hydromanip.cli import main; sys.exit(main())"


def _cli(args: list[str]) -> str:
    """What ``hydromanip ARGS`` prints on stdout (it must exit 0)."""
    done = subprocess.run(
        [sys.executable, "-c", _CLI, *args], check=True, cwd=REPO, capture_output=True, text=True
    )
    return done.stdout


def run_block(extra: list[str]) -> str:
    """The text of the ``run-correlations`` block: the correlation table of ``hydromanip run
    --no-viewer EXTRA``, as the run prints it."""
    from hydromanip.studies.correlation import format_table

    with tempfile.TemporaryDirectory() as tmp:
        _cli(["run", "--no-viewer", *extra, "--out", tmp])
        summary = json.loads((Path(tmp) / "summary.json").read_text())
    cmd = " ".join(["hydromanip run --no-viewer", *extra])
    return (
        f"`{cmd}` prints (made by `python scripts/docs_numbers.py --blocks run-correlations` "
        f"at commit {_commit()}):\n\n```\n{format_table(summary['analysis']).rstrip()}\n```"
    )


def reproduce_block(extra: list[str]) -> str:
    """The text of the ``reproduce`` block: what ``hydromanip reproduce EXTRA`` prints."""
    with tempfile.TemporaryDirectory() as tmp:
        text = _cli(["reproduce", *extra, "--out", tmp])
    lines = [line for line in text.rstrip().splitlines() if not line.startswith("results ")]
    cmd = " ".join(["hydromanip reproduce", *extra])
    return (
        f"`{cmd}` prints (made by `python scripts/docs_numbers.py --blocks reproduce` at commit "
        f"{_commit()}):\n\n```\n" + "\n".join(lines) + "\n```"
    )


@functools.cache
def _optimize(extra: tuple[str, ...]) -> tuple[dict, float]:
    """(the search's summary, wall seconds) of ``hydromanip optimize EXTRA``, run once for all
    the blocks that quote it."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "o"
        argv = [sys.executable, "-c", _CLI, "optimize", *extra, "--quiet"]
        t0 = time.perf_counter()
        subprocess.run([*argv, "--out", str(out)], check=True, cwd=REPO)
        wall = time.perf_counter() - t0
        summary = json.loads((out / "summary.json").read_text())
    return summary, wall


def optimize_block(full: list[str], quick: list[str]) -> str:
    """The text of the ``optimize`` block: the search of ``full`` and that of ``quick``."""
    s, wall = _optimize(tuple(full))
    q, quick_wall = _optimize(tuple(quick))
    search, qs = s["search"], q["search"]
    full_cmd = " ".join(["hydromanip optimize", *full])
    quick_cmd = " ".join(["hydromanip optimize", *quick])
    return (
        f"`{full_cmd}` (paper's arm, circle of radius 0.08 m, horizontal, 4 s per lap, final "
        f"runs at 500 Hz x 2 laps): {search['evaluations']} placements evaluated at "
        f"{search['search_rate_Hz']:g} Hz x {search['search_laps']} lap, "
        f"{search['reachable']} reachable, {search['feasible']} feasible; "
        f"{search['timings_s']['total_s']:.0f} s of search, {wall:.0f} s in all. "
        f"`{quick_cmd}`: {qs['evaluations']} placements at {qs['search_rate_Hz']:g} Hz, "
        f"{quick_wall:.0f} s, optimum {q['energy_optimum']['energy_per_lap_J']:.0f} J. "
        f"(Made by `python scripts/docs_numbers.py` at commit {_commit()} on {_machine()}; the "
        "times depend on the machine and its load, the counts do not.)"
    )


#: The rates of docs/optimize.md's table of the search rate [Hz], against 500 Hz x 2 laps.
RATES = (200.0, 100.0, 50.0, 25.0)


def _energy_boundary(extra: list[str]) -> str:
    """The ``--energy`` of ``hydromanip optimize EXTRA`` (its default: electric)."""
    return extra[extra.index("--energy") + 1] if "--energy" in extra else "electric"


def rates_block(full: list[str]) -> str:
    """The text of the ``optimize-rates`` block: how far the energy per lap of one lap at each
    of :data:`RATES` is from that of 500 Hz x 2 laps, at the default placement and at the
    energy optimum of the search ``full``, and 1 lap against 2 at 500 Hz."""
    from hydromanip import DEFAULT_ACTUATORS, Circle, build_arm, load_actuators, load_robot
    from hydromanip.studies.optimize import energy_per_lap
    from hydromanip.studies.pipeline import analyse_circle

    s, _ = _optimize(tuple(full))
    arm = build_arm(load_robot(), load_actuators(DEFAULT_ACTUATORS))
    boundary = _energy_boundary(full)
    opt = s["energy_optimum"]
    places = [Circle(), Circle(center=tuple(opt["center_m"]), normal=tuple(opt["normal"]))]

    def energy(place: Circle, rate: float, laps: int) -> float:
        circle = dataclasses.replace(place, rate=rate, laps=laps)
        return energy_per_lap(analyse_circle(arm, circle), boundary)

    ref = [energy(c, 500.0, 2) for c in places]
    c = ", ".join(f"{v:.3f}" for v in opt["center_m"])
    lines = [
        f"| rate | default placement (0.80, 0, 0) | energy optimum ({c}) |",
        "| --- | --- | --- |",
    ]
    for rate in (500.0, *RATES):
        gaps = [abs(energy(p, rate, 1) - e) / e for p, e in zip(places, ref, strict=True)]
        what = "500 Hz x 1 lap" if rate == 500.0 else f"{rate:g} Hz"
        lines.append(f"| {what} | {gaps[0]:.1e} | {gaps[1]:.1e} |")
    worst = s["search"]["max_search_vs_full_relative_difference"]
    return (
        f"Energy per lap ({boundary}) of one lap at each rate against 500 Hz x 2 laps, relative; "
        f"the optimum of `{' '.join(['hydromanip optimize', *full])}` (made by `python "
        f"scripts/docs_numbers.py --blocks optimize-rates` at commit {_commit()}):\n\n"
        + "\n".join(lines)
        + f"\n\nIn that search the largest difference between a finalist's search energy and its "
        f"full-settings energy is {_f(worst, '.1e')} (`search.max_search_vs_full_relative_"
        "difference`)."
    )


#: The example-robot-data arms of docs/own_arm.md's table.
ERD_ROBOTS = (
    "ur5 ur10 panda xarm7 z1 so101 kinova bravo7_no_ee a1 go2 double_pendulum "
    "double_pendulum_simple asr_twodof anymal_c"
)


def erd_block(names: list[str]) -> str:
    """The text of the ``erd-circles`` block: the table ``scripts/erd_circles.py NAMES``
    prints."""
    done = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "erd_circles.py"), *names],
        check=True,
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    table = [line for line in done.stdout.splitlines() if line.startswith("|")]
    return (
        f"`python scripts/erd_circles.py {' '.join(names)}` (made by `python "
        f"scripts/docs_numbers.py --blocks erd-circles` at commit {_commit()}):\n\n"
        + "\n".join(table)
    )


#: How the tables name an ellipsoid and a measure.
_ELLIPSOID = {"mve": "MVE", "mfe": "MFE", "mpe": "MPE", "mpe_nl": "MPE nonlinear"}
_MEASURE = {"yoshikawa": "Yoshikawa"}


def _label(measure: str) -> str:
    """E.g. "MVE Yoshikawa" for ``mve_yoshikawa``."""
    ellipsoid, name = measure.rsplit("_", 1)
    return f"{_ELLIPSOID[ellipsoid]} {_MEASURE.get(name, name)}"


def _f(v: float | None, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def _as_good(row: dict) -> str:
    """The range of energy ratios over the placements as good in the measure ("-": none)."""
    near = row.get("near_best")
    return f"{near['ratio_min']:.3f}-{near['ratio_max']:.3f}" if near else "-"


def spearman_table(full: dict, long: dict) -> str:
    """Markdown: per measure (MPE nonlinear aside), rho over the feasible and over all reachable
    placements of search ``full``, the direction that lowers energy, the energy at the measure's
    optimum over the energy optimum and the range as good; then rho, ratio and range of
    search ``long``; then how far MPE nonlinear is from MPE (summaries of ``optimize``)."""
    sp, lsp = full["spearman"], long["spearman"]
    rows = {r["measure"]: r for r in full["index_optima"]}
    long_rows = {r["measure"]: r for r in long["index_optima"]}
    lines = [
        f"| measure | rho, feasible ({sp['n_feasible']}) | rho, all ({sp['n_all']}) | lower "
        "energy when | energy / optimum | as good | rho, feasible "
        f"({lsp['n_feasible']}), long | energy / optimum, long | as good, long |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for m, r in rows.items():
        if m.startswith("mpe_nl_"):
            continue
        lr = long_rows[m]
        lines.append(
            f"| {_label(m)} | {_f(sp['feasible'][m], '+.3f')} | {_f(sp['all'][m], '+.3f')} | "
            f"{r['direction'] or '-'} | {_f(r['ratio_to_optimum'], '.3f')} | {_as_good(r)} | "
            f"{_f(lsp['feasible'][m], '+.3f')} | {_f(lr['ratio_to_optimum'], '.3f')} | "
            f"{_as_good(lr)} |"
        )
    return "\n".join([*lines, "", _nonlinear(full)])


def _nonlinear(summary: dict) -> str:
    """How far MPE nonlinear's rho (feasible) and energy ratio are from MPE's."""
    sp = summary["spearman"]["feasible"]
    rows = {r["measure"]: r for r in summary["index_optima"]}
    pairs = [
        (m, "mpe_nl_" + m[len("mpe_") :])
        for m in rows
        if m.startswith("mpe_") and not m.startswith("mpe_nl_")
    ]

    def largest(values) -> str:
        gaps = [abs(x - y) for x, y in values if x is not None and y is not None]
        return f"{max(gaps):.2g}" if gaps else "-"

    rho = largest((sp[a], sp[b]) for a, b in pairs)
    ratio = largest((rows[a]["ratio_to_optimum"], rows[b]["ratio_to_optimum"]) for a, b in pairs)
    return (
        f"MPE nonlinear (K instead of K_L), default search: its rho differs from MPE's by at "
        f"most {rho}, its energy / optimum by at most {ratio}."
    )


_SIGN = {1: "+", -1: "-", 0: "0"}


def paper_table(full: dict, long: dict) -> str:
    """Markdown: the energy over the optimum where the paper's text and Table 2's signs put the
    task, in search ``full`` (``long`` in brackets); then the signs found against Table 2."""
    pf, pl = full["paper"], long["paper"]

    def ratios(a: dict, b: dict) -> str:
        return f"{_f(a['ratio_to_optimum'], '.3f')} ({_f(b['ratio_to_optimum'], '.3f')})"

    lines = [
        "| choice | energy / optimum (longer search) |",
        "| --- | --- |",
        '| the text: maximise MPE isotropy ("isotropy up, power down") | '
        f"{ratios(pf['text'], pl['text'])} |",
    ]
    found = []
    for row, lrow in zip(pf["table2"], pl["table2"], strict=True):
        base = row["measure"].rsplit("_", 1)[1]
        name = _MEASURE.get(base, base)
        way = "power up: minimise" if row["paper_sign"] > 0 else "power down: maximise"
        lines.append(f"| Table 2, {name} up = {way} MPE {name} | {ratios(row, lrow)} |")
        verdict = "agrees" if row["found_sign"] == row["paper_sign"] else "**disagrees**"
        found.append(
            f"{name} {_SIGN[row['found_sign']]} (Table 2: {_SIGN[row['paper_sign']]}, {verdict})"
        )
    iso = next(r for r in pf["table2"] if r["measure"] == "mpe_isotropy")["found_sign"]
    text = {-1: "agrees with", 1: "has the opposite of", 0: "cannot be told from"}[iso]
    return "\n".join(
        [
            *lines,
            "",
            "Signs found over the feasible placements of the default search against Table 2 "
            f"(MPE): {', '.join(found)}. The paper's text (isotropy up, power down) {text} "
            "the sign found.",
        ]
    )


def _searches_block(name: str, table, full: list[str], long: list[str]) -> str:
    """The text of block ``name``: ``table`` of the summaries of searches ``full``, ``long``."""
    s, _ = _optimize(tuple(full))
    lg, _ = _optimize(tuple(long))
    commands = " and ".join(f"`{' '.join(['hydromanip optimize', *a])}`" for a in (full, long))
    return (
        f"{commands} (made by `python scripts/docs_numbers.py --blocks {name}` at commit "
        f"{_commit()}):\n\n{table(s, lg)}"
    )


def rewrite(path: Path, name: str, text: str) -> bool:
    """Replace the block ``name`` of ``path`` with ``text``; whether it changed.

    Raises:
        SystemExit: If ``path`` has no such block.
    """
    doc = path.read_text()
    pattern = re.compile(
        rf"(<!-- numbers:{re.escape(name)} -->\n).*?(\n<!-- /numbers:{re.escape(name)} -->)", re.S
    )
    if not pattern.search(doc):
        raise SystemExit(f"{path}: no <!-- numbers:{name} --> block")
    new = pattern.sub(lambda m: m[1] + text + m[2], doc, count=1)
    path.write_text(new)
    return new != doc


BLOCKS = (
    "optimize",
    "optimize-spearman",
    "optimize-paper",
    "optimize-rates",
    "erd-circles",
    "run-correlations",
    "reproduce",
)
#: docs/optimize.md's searches count the paper's pump energy (p_s Q), not the default
#: electrical one: the default search, the quick one and the longer one of the tables.
SEARCHES = {
    "optimize": "--energy supply",
    "quick": "--quick --energy supply",
    "long": "--energy supply --grid 14 --popsize 8 --maxiter 20 --refine 60 --index-refine 30",
}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Regenerate the numbers the docs quote.")
    p.add_argument(
        "--docs", type=Path, default=REPO / "docs", help="folder of the docs (default docs/)"
    )
    p.add_argument(
        "--readme", type=Path, default=REPO / "README.md", help="the README (default README.md)"
    )
    p.add_argument(
        "--blocks", nargs="+", choices=BLOCKS, default=list(BLOCKS), help="blocks to rewrite"
    )
    for name, what in (("optimize", "full"), ("quick", "quick"), ("long", "longer")):
        p.add_argument(
            f"--{name}-args",
            default=SEARCHES[name],
            help=f"options of the {what} search (default {SEARCHES[name]!r})",
        )
    p.add_argument("--erd-robots", default=ERD_ROBOTS, help="the arms of docs/own_arm.md's table")
    p.add_argument("--run-args", default="", help="options of the run (default: none)")
    p.add_argument("--reproduce-args", default="", help="options of reproduce (default: none)")
    args = p.parse_args(argv)
    targets: list[tuple[Path, str, str]] = []
    if "optimize" in args.blocks:
        text = optimize_block(args.optimize_args.split(), args.quick_args.split())
        targets.append((args.docs / "optimize.md", "optimize", text))
    searches = (args.optimize_args.split(), args.long_args.split())
    for name, table in (("optimize-spearman", spearman_table), ("optimize-paper", paper_table)):
        if name in args.blocks:
            text = _searches_block(name, table, *searches)
            targets.append((args.docs / "optimize.md", name, text))
    if "optimize-rates" in args.blocks:
        text = rates_block(args.optimize_args.split())
        targets.append((args.docs / "optimize.md", "optimize-rates", text))
    if "erd-circles" in args.blocks:
        text = erd_block(args.erd_robots.split())
        targets.append((args.docs / "own_arm.md", "erd-circles", text))
    if "run-correlations" in args.blocks:
        text = run_block(args.run_args.split())
        targets += [(f, "run-correlations", text) for f in (args.readme, args.docs / "physics.md")]
    if "reproduce" in args.blocks:
        text = reproduce_block(args.reproduce_args.split())
        targets.append((args.docs / "reproduce.md", "reproduce", text))
    for path, name, text in targets:
        print(f"{path} ({name}): {'rewritten' if rewrite(path, name, text) else 'unchanged'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
