"""The README's "Other drives" material: the comparison figure of the paper's arm on its default
circle (docs/images/compare.png) and, printed as Markdown, the energy per lap of each drive and
that energy against the payload.

    python scripts/drive_docs.py [--payloads 0 10 25 50 100] [--no-figure]
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from hydromanip.model.actuators import load_actuators  # noqa: E402
from hydromanip.model.arm import build_arm  # noqa: E402
from hydromanip.model.robot import DEFAULT_ACTUATORS, load_robot  # noqa: E402
from hydromanip.physics.drives import DRIVE_KINDS, LOSS_KINDS  # noqa: E402
from hydromanip.physics.trajectory import Circle  # noqa: E402
from hydromanip.studies.compare import compare_drives, energy_rows  # noqa: E402


def _comparison(payload: float):
    config = load_actuators(DEFAULT_ACTUATORS)
    arm = build_arm(load_robot(), config, payload=payload)
    circle = Circle(center=config.task_center, radius=config.task_radius)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # feasibility is in the table
        return compare_drives(arm, circle, [(k, None) for k in DRIVE_KINDS])


def energy_table(comparison) -> str:
    """Markdown: energy per lap [J] by drive, net mechanical work and each loss."""
    head = ["drive", "supply [J]", "net mechanical [J]", *(f"{k} [J]" for k in LOSS_KINDS)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in energy_rows(comparison):
        cells = [f"{r[k]:.4g}" for k in ("supply", "mechanical", *LOSS_KINDS)]
        lines.append(f"| {r['drive']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def payload_table(payloads: list[float]) -> str:
    """Markdown: supply energy per lap [J] of each drive against the payload [kg]."""
    head = ["payload [kg]", *DRIVE_KINDS, "feasible (all drives)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for m in payloads:
        rows = energy_rows(_comparison(m))
        ok = (
            "yes"
            if all(r["feasible"] for r in rows)
            else "no: " + ", ".join(r["drive"] for r in rows if not r["feasible"])
        )
        lines.append(f"| {m:g} | " + " | ".join(f"{r['supply']:.4g}" for r in rows) + f" | {ok} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--payloads", type=float, nargs="+", default=[0.0, 10.0, 25.0, 50.0, 100.0])
    parser.add_argument("--no-figure", action="store_true", help="print the tables only")
    args = parser.parse_args(argv)
    comparison = _comparison(0.0)
    if not args.no_figure:
        from hydromanip.viz.compare_plots import write_compare_figure

        path = write_compare_figure(comparison, REPO / "docs" / "images" / "compare.png")
        print(f"figure written to {path.relative_to(REPO)}\n")
    print(energy_table(comparison))
    print()
    print(payload_table(args.payloads))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
