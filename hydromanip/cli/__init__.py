"""The command line: ``hydromanip run|view|urdf|map|optimize`` (``scripts/run_circle.py`` is
``run``)."""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from hydromanip.errors import HydromanipError, one_line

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


def _load_arm(args: argparse.Namespace):
    """(arm, actuators config) from --robot, --xacro-arg, --ee, --actuators and --payload; the
    actuators file defaults to NAME.toml beside the robot file (robot.default_actuators)."""
    from hydromanip.model.actuators import ActuatorConfig, load_actuators
    from hydromanip.model.arm import build_arm
    from hydromanip.model.robot import default_actuators, load_robot

    robot = load_robot(args.robot, getattr(args, "ee", None), _xacro_args(args.xacro_arg))
    path = args.actuators or default_actuators(args.robot)
    config = load_actuators(path) if path else ActuatorConfig()
    return build_arm(robot, config, payload=getattr(args, "payload", 0.0)), config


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


def _add_arm_options(p: argparse.ArgumentParser) -> None:
    """The robot, its actuators file and end effector (run, map, optimize)."""
    _add_robot_options(p)
    p.add_argument(
        "--actuators",
        metavar="TOML",
        help="actuators, circuit and default circle file (default: NAME.toml beside a robot "
        "file NAME.urdf or NAME.urdf.xacro, e.g. hydromanip/data/hydraulic_arm_3dof.toml for the "
        "paper's "
        "arm; with none, every joint gets a nominal rotary actuator)",
    )
    p.add_argument("--ee", metavar="FRAME", help="end-effector frame (default: the chain's tip)")


def _add_circle_options(p: argparse.ArgumentParser, center: bool = True) -> None:
    """The circle: centre (unless it is searched), radius, plane, period, laps and rate."""
    if center:
        p.add_argument(
            "--center",
            nargs=3,
            type=float,
            metavar=("X", "Y", "Z"),
            help="circle centre [m] (default: the actuators file's [task] center, 0.80 0 0 for the "
            "paper's arm; without one, a reachable centre found in the arm's workspace)",
        )
    p.add_argument(
        "--radius",
        type=float,
        help="circle radius [m] (default: the actuators file's [task] radius, 0.08 for the "
        "paper's arm; without one, 8%% of the arm's reach)",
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


def _add_task_options(p: argparse.ArgumentParser) -> None:
    """Task space, payload and the P_p variant of the power maps (run, optimize)."""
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


def _add_run_options(p: argparse.ArgumentParser) -> None:
    _add_arm_options(p)
    _add_circle_options(p)
    _add_task_options(p)
    p.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, help=f"output directory (default {DEFAULT_OUT})"
    )
    p.add_argument(
        "--no-viewer",
        action="store_true",
        help="do not start the Meshcat viewer (files, ellipsoids.html included, are still "
        "written; Meshcat is never loaded)",
    )
    _add_viewer_options(p)
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p.add_argument(
        "--strict",
        action="store_true",
        help="make a violated joint limit, stroke or pressure bound an error (exit 2, nothing "
        "written) instead of a warning",
    )


def _add_viewer_options(p: argparse.ArgumentParser) -> None:
    """Options of the 3D view (docs/viewer.md), shared by ``run`` and ``view``."""
    p.add_argument(
        "--viewer-port",
        type=int,
        metavar="PORT",
        help="web port of the live Meshcat view (default: the first free port from 7000)",
    )
    p.add_argument(
        "--zmq-url",
        metavar="URL",
        help="send the scene to a running Meshcat server (e.g. tcp://127.0.0.1:6000) instead "
        "of starting one",
    )
    p.add_argument(
        "--trail",
        type=int,
        default=0,
        metavar="N",
        help="also draw N fainter ellipsoids of each kind at evenly spaced points of the last "
        "lap (default 0)",
    )
    p.add_argument(
        "--ellipsoid-scale",
        type=float,
        nargs=3,
        metavar=("MVE", "MFE", "MPE"),
        help="drawn length [m] per unit semi-axis of each ellipsoid: per m/s, per N, per m/s/W "
        "(default: automatic, stated in the legend)",
    )
    p.add_argument(
        "--wait",
        action="store_true",
        help="keep the live server up until Ctrl-C or SIGTERM even when not attached to a "
        "terminal (by default it only stays up in a terminal)",
    )


def _scene(args: argparse.Namespace, out: Path, result=None):
    """The 3D scene of ``result`` (then also saved as scene.npz and ellipsoids.html in
    ``out``), or of the run saved in ``out``; the viewer is not imported here."""
    from hydromanip.viz.scene import HTML_FILE, SceneData, build_scene, write_html

    data = SceneData.from_result(result) if result is not None else SceneData.load(out)
    names = ("MVE", "MFE", "MPE")
    scales = dict(zip(names, args.ellipsoid_scale, strict=True)) if args.ellipsoid_scale else None
    scene = build_scene(data, trail=args.trail, scales=scales)
    if result is not None:
        data.save(out)
        write_html(out / HTML_FILE, scene)
    return scene


def _show(args: argparse.Namespace, out: Path, scene) -> int:
    """The live view of ``scene``, unless --no-viewer (only here is the viewer imported)."""
    if getattr(args, "no_viewer", False):
        return 0
    from hydromanip.viz.scene import HTML_FILE
    from hydromanip.viz.viewer import show

    return show(
        scene,
        port=args.viewer_port,
        zmq_url=args.zmq_url,
        wait=True if args.wait else None,
        html=out / HTML_FILE if (out / HTML_FILE).is_file() else None,
        echo=(lambda line: None) if args.quiet else print,
    )


def _analyse(args: argparse.Namespace):
    """The ``run`` analysis of the options: (result, summary)."""
    from dataclasses import replace

    arm, config = _load_arm(args)
    from hydromanip.physics.trajectory import Circle, Task
    from hydromanip.studies.checks import check_result
    from hydromanip.studies.pipeline import analyse_circle
    from hydromanip.studies.placement import default_radius, place_circle
    from hydromanip.studies.summary import summarise

    robot = arm.robot
    task = Task(args.task_axes, args.length_scale)
    center = tuple(args.center) if args.center else config.task_center
    radius = args.radius if args.radius is not None else config.task_radius
    circle = Circle(
        center=center or Circle.center,
        radius=radius if radius is not None else Circle.radius,
        normal=tuple(args.normal),
        period=args.period,
        laps=args.laps,
        rate=args.rate,
    )
    placement = None
    if center is None:
        placement = place_circle(arm, circle, task, radius=radius)
        circle = placement.circle
        if not args.quiet:
            c = ", ".join(f"{v:.3f}" for v in circle.center)
            print(f"circle placed at ({c}) m, radius {circle.radius:.3f} m")
    elif radius is None:
        circle = replace(circle, radius=default_radius(arm, task))
    result = analyse_circle(arm, circle, args.power_pressure, task)
    check_result(result, strict=args.strict)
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
    return result, summarise(result, run_config)


def run(args: argparse.Namespace) -> int:
    """Analyse a circular end-effector path: cylinder forces, pressures and pump power, and the
    MVE/MFE/MPE measures, written to --out (timeseries.csv, summary.json, figures/,
    ellipsoids.html); see README.md."""
    from hydromanip.cli._process import figure_pool
    from hydromanip.io.output import check_writable, result_set, write_json, write_timeseries
    from hydromanip.viz import plots

    check_writable(args.out)  # fail before the long computation, creating nothing
    out: Path = args.out
    # Started before the analysis: matplotlib loads in the figure processes meanwhile.
    with figure_pool() as pool:
        result, summary = _analyse(args)
        columns, table2 = result.columns(), summary["analysis"]["table2"]
        with result_set(out) as stage:  # all files or none: earlier results survive any failure
            plots.write_figures(columns, stage / "figures", table2=table2, executor=pool)
            write_timeseries(stage / "timeseries.csv", columns)
            write_json(stage / "summary.json", summary)
            scene = _scene(args, stage, result)
    if not args.quiet:
        from hydromanip.studies.summary import format_summary

        print(format_summary(summary))
        print(f"results written to {out}/")
    return _show(args, out, scene)


def view(args: argparse.Namespace) -> int:
    """Show an earlier run's scene live again (from DIR/scene.npz), without recomputing."""
    return _show(args, args.dir, _scene(args, args.dir))


def urdf(args: argparse.Namespace) -> int:
    """Write the expanded URDF of the robot."""
    from hydromanip.io.output import write_text
    from hydromanip.model.robot import load_robot

    robot = load_robot(args.robot, None, _xacro_args(args.xacro_arg))
    if args.output is None:
        sys.stdout.write(robot.urdf)
    else:
        write_text(args.output, robot.urdf)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``hydromanip`` parser with its subcommands."""
    parser = _Parser(prog="hydromanip", description=__doc__)
    from hydromanip import __version__

    parser.add_argument("--version", action="version", version=f"hydromanip {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("run", help="analyse a circular path (as scripts/run_circle.py)")
    _add_run_options(p)
    p.set_defaults(func=run)
    p = sub.add_parser(
        "view", help="show an earlier run's results live in Meshcat again, without recomputing"
    )
    p.add_argument(
        "dir",
        type=Path,
        nargs="?",
        default=DEFAULT_OUT,
        help=f"a run's --out (default {DEFAULT_OUT})",
    )
    _add_viewer_options(p)
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=view)
    p = sub.add_parser("urdf", help="write the expanded URDF of a robot")
    _add_robot_options(p)
    p.add_argument("-o", "--output", type=Path, help="file to write (default: stdout)")
    p.set_defaults(func=urdf)
    p = sub.add_parser(
        "map", help="measures and pump power per unit end-effector speed over the workspace"
    )
    _add_map_options(p)
    p.set_defaults(func=workspace_map)
    p = sub.add_parser(
        "optimize", help="where to put the circle: the placement of least pump energy per lap"
    )
    _add_optimize_options(p)
    p.set_defaults(func=optimize)
    return parser


def _add_map_options(p: argparse.ArgumentParser) -> None:
    _add_arm_options(p)
    p.add_argument(
        "--grid",
        choices=("joint", "xz"),
        default="joint",
        help="a regular grid over the joint limits, or the Cartesian slice y = --y (default joint)",
    )
    p.add_argument("--n", type=int, default=10**6, help="configurations (default 1000000)")
    p.add_argument("--y", type=float, default=0.0, help="plane of the xz slice [m] (default 0)")
    p.add_argument(
        "--near-singular",
        type=float,
        default=0.05,
        help="MVE isotropy below which a configuration is marked near singular (default 0.05)",
    )
    p.add_argument(
        "--out", type=Path, default=Path("results/map"), help="output directory (results/map)"
    )
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")


def workspace_map(args: argparse.Namespace) -> int:
    """Map the workspace; see docs/map.md."""
    from hydromanip.studies.workspace_map import map_command

    return map_command(args)


DEFAULT_OPTIMIZE_OUT = Path("results/optimize")


def _add_optimize_options(p: argparse.ArgumentParser) -> None:
    """Options of ``optimize`` (docs/optimize.md): the arm and the task as for ``run`` (but no
    centre: it is searched), then the search box and effort."""
    _add_arm_options(p)
    _add_circle_options(p, center=False)
    _add_task_options(p)
    p.add_argument(
        "--box",
        nargs=6,
        type=float,
        metavar=("XMIN", "XMAX", "YMIN", "YMAX", "ZMIN", "ZMAX"),
        help="centres searched [m]; MIN = MAX holds that axis fixed (default: the box of "
        "end-effector positions of sampled configurations whose cylinders fit their strokes)",
    )
    p.add_argument(
        "--tilt",
        type=float,
        default=0.0,
        metavar="DEG",
        help="also search the tilt of the circle's plane, up to DEG about x and about y "
        "(default 0: the plane keeps --normal)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="a small search (grid 6, popsize 4, maxiter 4, refine 16, index refine 6, search "
        "rate 25 Hz) for a first look or a test; the options below override it",
    )
    p.add_argument(
        "--grid",
        type=int,
        metavar="N",
        help="points per axis of the (x, z) grid at y = 0 (default 10; 0: no grid)",
    )
    p.add_argument(
        "--popsize",
        type=int,
        metavar="N",
        help="differential evolution population per searched parameter (default 5)",
    )
    p.add_argument(
        "--maxiter",
        type=int,
        metavar="N",
        help="differential evolution generations (default 10; 0: no evolution)",
    )
    p.add_argument(
        "--refine",
        type=int,
        metavar="N",
        help="evaluations of the local refinement, COBYQA (default 40; 0: none)",
    )
    p.add_argument(
        "--index-refine",
        type=int,
        metavar="N",
        help="evaluations of the local refinement of each index optimum (default 10; 0: none)",
    )
    p.add_argument(
        "--search-rate",
        type=float,
        metavar="HZ",
        help="sampling rate of the search evaluations, one lap each [Hz] (default 50)",
    )
    p.add_argument(
        "--margin",
        type=float,
        default=1e-3,
        help="smallest margin a searched placement keeps, as a fraction of each joint range, "
        "stroke and p_s - p_t (default 0.001)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the search (default 0)")
    p.add_argument(
        "--workers",
        type=int,
        help="processes evaluating placements, forked (POSIX; the result does not depend on "
        "it; default 2 on a machine with 2 or more cores, else 1)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=DEFAULT_OPTIMIZE_OUT,
        help=f"output directory (default {DEFAULT_OPTIMIZE_OUT})",
    )
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")


def optimize(args: argparse.Namespace) -> int:
    """Search the circle's placement for the least pump energy per lap; see docs/optimize.md."""
    import os
    from dataclasses import replace

    from hydromanip.io.output import check_writable, result_set
    from hydromanip.physics.trajectory import Circle, Task
    from hydromanip.studies.optimize import (
        QUICK,
        Box,
        SearchSettings,
        format_report,
        optimize_placement,
        write_outputs,
    )
    from hydromanip.studies.placement import default_radius
    from hydromanip.viz.optimize_plots import write_optimize_figures

    # Bad numbers fail here, before the robot is loaded.
    effort = ("grid", "popsize", "maxiter", "refine", "index_refine", "search_rate")
    settings = replace(
        QUICK if args.quick else SearchSettings(),
        margin=args.margin,
        tilt_deg=args.tilt,
        seed=args.seed,
        workers=args.workers if args.workers is not None else min(2, os.cpu_count() or 1),
        **{k: getattr(args, k) for k in effort if getattr(args, k) is not None},
    )
    b = args.box
    box = Box((b[0], b[2], b[4]), (b[1], b[3], b[5])) if b else None

    def template(radius: float) -> Circle:
        return Circle(
            radius=radius,
            normal=tuple(args.normal),
            period=args.period,
            laps=args.laps,
            rate=args.rate,
        )

    if args.radius is not None:
        template(args.radius)
    task = Task(args.task_axes, args.length_scale)
    check_writable(args.out)
    arm, config = _load_arm(args)
    robot = arm.robot
    radius = args.radius if args.radius is not None else config.task_radius
    if radius is None:
        radius = default_radius(arm, task)
    # The run_circle.py options that reproduce the arm of a finalist (the circle's are added).
    cli_args = ["--robot", args.robot] if args.robot else []
    for pair in args.xacro_arg:
        cli_args += ["--xacro-arg", pair]
    cli_args += ["--actuators", args.actuators] if args.actuators else []
    cli_args += ["--ee", args.ee] if args.ee else []
    cli_args += ["--task-axes", task.axes, "--length-scale", repr(task.length_scale)]
    cli_args += ["--payload", repr(args.payload), "--power-pressure", args.power_pressure]
    run_config = {
        "robot": robot.source,
        "actuators": config.source,
        "ee": robot.ee_frame,
        "payload_kg": args.payload,
        "power_pressure": args.power_pressure,
        "task_axes": task.axes,
        "length_scale_m": task.length_scale,
        "cli_args": cli_args,
    }
    result = optimize_placement(
        arm,
        template(radius),
        task,
        args.power_pressure,
        settings,
        box,
        run_config,
        progress=not args.quiet,
    )
    with result_set(args.out) as stage:  # all files or none
        summary = write_outputs(result, stage)
        write_optimize_figures(result, stage / "figures")
    if not args.quiet:
        print(format_report(summary))
        print(f"results written to {args.out}/")
    return 0


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Print a warning as one line, "hydromanip: warning: ...", on stderr."""
    print(f"hydromanip: warning: {one_line(message)}", file=sys.stderr)


def _dispatch(parser: argparse.ArgumentParser, argv: list[str] | None) -> int:
    args = parser.parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            warnings.showwarning = _show_warning  # restored when the block ends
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
