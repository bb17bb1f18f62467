"""The command line: ``hydromanip run|urdf`` (``scripts/run_circle.py`` is ``run``)."""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from .errors import HydromanipError

DEFAULT_OUT = Path("results/circle")


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error message and exit status 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def _xacro_args(pairs: list[str]) -> dict[str, str]:
    out = {}
    for pair in pairs or []:
        if "=" not in pair:
            raise HydromanipError(f"--xacro-arg {pair!r}: expected NAME=VALUE")
        name, value = pair.split("=", 1)
        out[name] = value
    return out


def _add_robot_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--robot",
        metavar="XACRO|URDF|NAME",
        help="robot description: a .xacro or .urdf file, or an example-robot-data name "
        "such as ur5 (default: the paper's 3-DOF hydraulic arm)",
    )
    p.add_argument(
        "--xacro-arg",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="argument for a xacro file (repeatable)",
    )


def _add_run_options(p: argparse.ArgumentParser) -> None:
    _add_robot_options(p)
    p.add_argument(
        "--actuators",
        metavar="TOML",
        help="actuators and circuit file (default: robot/hydraulic_arm_3dof.toml for the "
        "paper's arm; none for other robots, which get nominal rotary actuators)",
    )
    p.add_argument("--ee", metavar="FRAME", help="end-effector frame (default: the chain's tip)")
    p.add_argument(
        "--center",
        nargs=3,
        type=float,
        metavar=("X", "Y", "Z"),
        help="circle centre [m] (default: 0.80 0 0 for the paper's arm; for other robots a "
        "reachable, feasible centre found in the workspace)",
    )
    p.add_argument(
        "--radius",
        type=float,
        help="circle radius [m] (default: 0.08 for the paper's arm; otherwise 8%% of the arm's "
        "reach)",
    )
    p.add_argument(
        "--normal",
        nargs=3,
        type=float,
        metavar=("NX", "NY", "NZ"),
        default=(0.0, 0.0, 1.0),
        help="normal of the circle's plane (default 0 0 1: a horizontal circle)",
    )
    p.add_argument("--period", type=float, default=4.0, help="time per lap [s] (default 4)")
    p.add_argument("--laps", type=int, default=2, help="number of laps (default 2)")
    p.add_argument(
        "--rate",
        type=float,
        default=500.0,
        help="sampling rate [Hz] (default 500, the paper's 2 ms)",
    )
    p.add_argument(
        "--task-axes",
        default="xyz",
        metavar="AXES",
        help="task-space axes from x y z rx ry rz (default xyz; e.g. xz for a planar arm in the "
        "x-z plane, xyzrxryrz for full 6D with the orientation held)",
    )
    p.add_argument(
        "--length-scale",
        type=float,
        default=1.0,
        help="length [m] that scales angular task rows so 6D measures mix commensurate units "
        "(default 1)",
    )
    p.add_argument(
        "--payload", type=float, default=0.0, help="point mass at the end effector [kg] (default 0)"
    )
    p.add_argument(
        "--power-pressure",
        choices=("supply", "chamber"),
        default="supply",
        help="P_p of the power maps K_L and K: the supply pressure p_s [Pa] "
        "(default; then K_L dq is the pump power) or the inlet chamber pressure",
    )
    p.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, help=f"output directory (default {DEFAULT_OUT})"
    )
    p.add_argument(
        "--no-viewer",
        action="store_true",
        help="do not start the Meshcat viewer (files are still written)",
    )
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")


def run(args: argparse.Namespace) -> int:
    """Analyse the circle and write the results; see DESIGN.md "Interfaces"."""
    from .actuators import ActuatorConfig, load_actuators
    from .arm import build_arm
    from .output import write_json, write_timeseries
    from .pipeline import analyse_circle
    from .placement import place_circle
    from .plots import write_figures
    from .robot import DEFAULT_ACTUATORS, load_robot
    from .summary import format_summary, summarise
    from .trajectory import Circle, Task

    robot = load_robot(args.robot, args.ee, _xacro_args(args.xacro_arg))
    actuators = args.actuators or (DEFAULT_ACTUATORS if args.robot is None else None)
    config = load_actuators(actuators) if actuators else ActuatorConfig()
    arm = build_arm(robot, config, payload=args.payload)
    task = Task(args.task_axes, args.length_scale)
    circle = Circle(
        center=tuple(args.center) if args.center else Circle.center,
        radius=args.radius if args.radius is not None else Circle.radius,
        normal=tuple(args.normal),
        period=args.period,
        laps=args.laps,
        rate=args.rate,
    )
    placement = None
    if args.center is None and args.robot is not None:
        placement = place_circle(arm, circle, task, radius=args.radius)
        circle = placement.circle
        if not args.quiet:
            c = ", ".join(f"{v:.3f}" for v in circle.center)
            print(f"circle placed at ({c}) m, radius {circle.radius:.3f} m")
    result = analyse_circle(arm, circle, args.power_pressure, task)
    run_config = {
        "robot": robot.source,
        "actuators": config.source,
        "ee": robot.ee_frame,
        "center_m": list(circle.center),
        "radius_m": circle.radius,
        "normal": list(circle.normal),
        "period_s": circle.period,
        "laps": circle.laps,
        "rate_Hz": circle.rate,
        "payload_kg": args.payload,
        "power_pressure": args.power_pressure,
        "task_axes": task.axes,
        "length_scale_m": task.length_scale,
        "placement": placement.as_dict() if placement else None,
    }
    summary = summarise(result, run_config)
    out: Path = args.out
    write_timeseries(out / "timeseries.csv", result.columns())
    write_json(out / "summary.json", summary)
    write_figures(result.columns(), out / "figures", table2=summary["analysis"]["table2"])
    if not args.quiet:
        print(format_summary(summary))
        print(f"results written to {out}/")
    return 0


def urdf(args: argparse.Namespace) -> int:
    """Write the expanded URDF of the robot."""
    from .output import write_text
    from .robot import load_robot

    robot = load_robot(args.robot, None, _xacro_args(args.xacro_arg))
    if args.output is None:
        sys.stdout.write(robot.urdf)
    else:
        write_text(args.output, robot.urdf)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``hydromanip`` parser with its subcommands."""
    parser = _Parser(prog="hydromanip", description=__doc__)
    from . import __version__

    parser.add_argument("--version", action="version", version=f"hydromanip {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("run", help="analyse a circular path (as scripts/run_circle.py)")
    _add_run_options(p)
    p.set_defaults(func=run)
    p = sub.add_parser("urdf", help="write the expanded URDF of a robot")
    _add_robot_options(p)
    p.add_argument("-o", "--output", type=Path, help="file to write (default: stdout)")
    p.set_defaults(func=urdf)
    return parser


def _dispatch(parser: argparse.ArgumentParser, argv: list[str] | None) -> int:
    args = parser.parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            warnings.formatwarning = lambda msg, cat, *a, **k: f"hydromanip: warning: {msg}\n"
            return args.func(args)
    except HydromanipError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{parser.prog}: interrupted; earlier results are unchanged", file=sys.stderr)
        return 130


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``hydromanip`` console script."""
    return _dispatch(build_parser(), argv)


def run_circle_main(argv: list[str] | None = None) -> int:
    """Entry point of ``scripts/run_circle.py``: the ``run`` options without a subcommand."""
    parser = _Parser(prog="run_circle.py", description=run.__doc__)
    _add_run_options(parser)
    parser.set_defaults(func=run)
    return _dispatch(parser, argv)
