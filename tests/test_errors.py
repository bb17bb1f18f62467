"""Issue 5: every bad input and every fault ends in exit status 2 (130 for Ctrl-C) with one line
on stderr naming the problem and the fix, no traceback, no partial output, and the earlier
results in the output directory intact; as a library, a HydromanipError subclass with details.

Most cases run the command line in-process (``run_circle_main``) with the figures stubbed out
(they take seconds and are tested in test_plots.py); a few run it as a real process to check
what reaches the terminal, including what C code writes to file descriptor 2.
"""

from __future__ import annotations

import ast
import errno
import json
import math
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import hydromanip.io.output as output
from hydromanip import errors
from hydromanip.cli import main, run_circle_main
from hydromanip.errors import (
    ConfigError,
    FrameNotFoundError,
    HydromanipError,
    OutputError,
    RobotError,
    TOMLSyntaxError,
    TrajectoryError,
    UnknownKeyError,
    URDFError,
    XacroError,
    XacroTimeoutError,
)
from hydromanip.io.timeseries import read_timeseries
from hydromanip.model.actuators import load_actuators, parse_actuators
from hydromanip.model.arm import build_arm
from hydromanip.model.robot import DEFAULT_ACTUATORS, DEFAULT_ROBOT, Robot, frame_id, load_robot
from hydromanip.model.validate import validate_urdf

REPO = Path(__file__).resolve().parent.parent
TOML = DEFAULT_ACTUATORS.read_text()
PROG = "run_circle.py: error: "
#: A quick run: one lap at 50 Hz (200 samples).
QUICK = ["--laps", "1", "--rate", "50"]


# ---------------------------------------------------------------------------------------------
# Helpers


@pytest.fixture(autouse=True)
def _no_figures(monkeypatch):
    """The figures take seconds; they are tested in test_plots.py. A stub writes one file."""

    def fake(columns, out_dir, analysis=None, executor=None, meanwhile=None):
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "power.png").write_bytes(b"\x89PNG\r\n\x1a\nnew")
        if meanwhile is not None:
            meanwhile()
        return [out_dir / "power.png"]

    monkeypatch.setattr("hydromanip.viz.plots.write_figures", fake)


@pytest.fixture(scope="module")
def urdf_text() -> str:
    """The paper's arm, expanded."""
    return load_robot().urdf


def snapshot(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` (hidden ones included) -> its bytes."""
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*") if p.is_file()}


@pytest.fixture
def earlier(tmp_path) -> Path:
    """An output directory holding earlier results (a stand-in set)."""
    out = tmp_path / "results"
    (out / "figures").mkdir(parents=True)
    (out / "timeseries.csv").write_text("t,q1\n0,0.1\n")
    (out / "summary.json").write_text('{"earlier": true}\n')
    (out / "figures" / "power.png").write_bytes(b"\x89PNG\r\n\x1a\nold")
    files = ["figures/power.png", "summary.json", "timeseries.csv"]
    (out / output.MANIFEST).write_text(json.dumps({"command": "run", "files": files}))
    return out


def cli(capsys, argv: list[str], out: Path) -> tuple[int, list[str]]:
    """Run the command line in-process; return the exit status and the stderr lines."""
    code = run_circle_main([*argv, "--no-viewer", "--quiet", "--out", str(out)])
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    return code, captured.err.splitlines()


def assert_failed(code: int, err: list[str], *fragments: str, status: int = 2) -> str:
    """Exit ``status``, exactly one stderr line, naming every fragment; returns the message."""
    assert code == status, err
    assert len(err) == 1, err
    line = err[0]
    for fragment in fragments:
        assert fragment in line, (fragment, line)
    return line


def assert_untouched(out: Path, before: dict[str, bytes]) -> None:
    """``out`` holds exactly the earlier files, and no staging or temporary file is left."""
    assert snapshot(out) == before
    leftovers = [p.name for p in out.parent.iterdir() if p.name.endswith(".partial")]
    assert not leftovers


def element(root: ET.Element, tag: str, name: str) -> ET.Element:
    found = [el for el in root.findall(tag) if el.get("name") == name]
    assert len(found) == 1, (tag, name)
    return found[0]


# ---------------------------------------------------------------------------------------------
# Robot: files, URDF structure and numbers (checked before Pinocchio sees the text)


def _child(root, joint, link):
    element(root, "joint", joint).find("child").set("link", link)


def _parent(root, joint, link):
    element(root, "joint", joint).find("parent").set("link", link)


def _add_fixed_joint(root, name, parent, child):
    joint = ET.SubElement(root, "joint", name=name, type="fixed")
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)


def _set(root, tag, name, path, **attrs):
    el = element(root, tag, name).find(path)
    for key, value in attrs.items():
        el.set(key, value)


def _remove(root, tag, name, path):
    *up, last = path.split("/")
    parent = element(root, tag, name)
    for step in up:
        parent = parent.find(step)
    parent.remove(parent.find(last))


#: id -> (mutation of the <robot> element, message fragments, URDFError.element, .name)
URDF_CASES = {
    "joint names a missing link": (
        lambda r: _child(r, "joint2", "link_2"),
        ["joint 'joint2'", "child link 'link_2' does not exist", "did you mean 'link2'"],
        "joint",
        "joint2",
    ),
    "two roots": (
        lambda r: ET.SubElement(r, "link", name="stray"),
        ["2 root links (base_link, stray)", "connect every link to one tree"],
        "robot",
        "",
    ),
    "child with two parents": (
        lambda r: _add_fixed_joint(r, "extra_joint", "link1", "link3"),
        ["link 'link3'", "child of two joints ('joint3' and 'extra_joint')"],
        "link",
        "link3",
    ),
    "cycle": (
        lambda r: _parent(r, "joint1", "ee"),
        ["cycle (", "link1 -> link2 -> link3 -> ee -> link1", "remove one joint"],
        "link",
        "link1",
    ),
    "unknown joint type": (
        lambda r: element(r, "joint", "joint2").set("type", "revolut"),
        ["joint 'joint2'", "unknown type 'revolut'", "did you mean 'revolute'", "continuous"],
        "joint",
        "joint2",
    ),
    "revolute without limits": (
        lambda r: _remove(r, "joint", "joint2", "limit"),
        ["joint 'joint2'", "a revolute joint needs a <limit>", "use type continuous"],
        "joint",
        "joint2",
    ),
    "NaN mass": (
        lambda r: _set(r, "link", "link2", "inertial/mass", value="nan"),
        ["link 'link2'", "<mass value='nan'> is not finite", "NaN and inf are not valid"],
        "link",
        "link2",
    ),
    "NaN inertia": (
        lambda r: _set(r, "link", "link3", "inertial/inertia", ixy="NaN"),
        ["link 'link3'", "ixy='NaN'", "not finite"],
        "link",
        "link3",
    ),
    "inf in an origin": (
        lambda r: _set(r, "joint", "joint3", "origin", xyz="0.549 inf 0"),
        ["joint 'joint3'", "<origin xyz='0.549 inf 0'> is not finite"],
        "joint",
        "joint3",
    ),
    "inf in a limit": (
        lambda r: _set(r, "joint", "joint1", "limit", upper="inf"),
        ["joint 'joint1'", "upper='inf'", "not finite"],
        "joint",
        "joint1",
    ),
    "number that is no number": (
        lambda r: _set(r, "link", "link1", "inertial/mass", value="7,3"),
        ["link 'link1'", "'7,3' is not a number"],
        "link",
        "link1",
    ),
    "negative mass": (
        lambda r: _set(r, "link", "link2", "inertial/mass", value="-22.5"),
        ["link 'link2'", "mass -22.5 kg <= 0 on a moving link", "give the link's mass in kg"],
        "link",
        "link2",
    ),
    "zero mass": (
        lambda r: _set(r, "link", "link3", "inertial/mass", value="0"),
        ["link 'link3'", "mass 0 kg <= 0 on a moving link"],
        "link",
        "link3",
    ),
    "inertia not positive definite": (
        lambda r: _set(r, "link", "link2", "inertial/inertia", ixx="-0.01"),
        ["link 'link2'", "inertia is not positive definite", "principal moments -0.01"],
        "link",
        "link2",
    ),
    "inertia violates the triangle inequality": (
        lambda r: _set(r, "link", "link2", "inertial/inertia", ixx="1.5"),
        ["link 'link2'", "violate the triangle inequality I1 + I2 >= I3"],
        "link",
        "link2",
    ),
    "zero-length axis": (
        lambda r: _set(r, "joint", "joint2", "axis", xyz="0 0 0"),
        ["joint 'joint2'", "has zero length", 'give a non-zero axis, e.g. xyz="0 0 1"'],
        "joint",
        "joint2",
    ),
    "lower limit above upper": (
        lambda r: _set(r, "joint", "joint3", "limit", lower="2.4", upper="0.2"),
        ["joint 'joint3'", "lower limit 2.4 > upper limit 0.2", "swap them"],
        "joint",
        "joint3",
    ),
    "visual without geometry (urdfdom drops it)": (
        lambda r: _remove(r, "link", "base_link", "visual/geometry"),
        ["link 'base_link'", "<visual> needs one <geometry>"],
        "link",
        "base_link",
    ),
    "link defined twice": (
        lambda r: ET.SubElement(r, "link", name="link2"),
        ["link 'link2'", "two <link> elements have this name", "rename one"],
        "link",
        "link2",
    ),
}


def _mutated(urdf_text: str, mutate) -> str:
    root = ET.fromstring(urdf_text)
    mutate(root)
    return ET.tostring(root, encoding="unicode")


@pytest.mark.parametrize("case", list(URDF_CASES))
def test_malformed_urdf_exits_2_naming_the_element(case, urdf_text, tmp_path, earlier, capsys):
    mutate, fragments, kind, name = URDF_CASES[case]
    path = tmp_path / "arm.urdf"
    path.write_text(_mutated(urdf_text, mutate))
    before = snapshot(earlier)
    code, err = cli(capsys, ["--robot", str(path), "--actuators", str(DEFAULT_ACTUATORS)], earlier)
    line = assert_failed(code, err, PROG, str(path), *fragments)
    assert "; " in line  # the problem, then what to do
    assert_untouched(earlier, before)
    with pytest.raises(URDFError) as info:
        load_robot(path)
    assert (info.value.path, info.value.element, info.value.name) == (str(path), kind, name)
    assert isinstance(info.value, RobotError | HydromanipError)


def test_the_paper_arm_passes_the_checks(urdf_text):
    root = validate_urdf(urdf_text, "arm")
    assert root.get("name") == "hydraulic_arm_3dof"


def test_massless_frames_and_point_masses_are_accepted(urdf_text):
    """An all-zero inertia is a massless frame (mass 0) or a point mass (mass > 0), as in many
    published URDFs (e.g. example-robot-data's ur5 ee_link)."""

    def mutate(root):
        for name, mass in (("ee", "0"), ("cyl3_rod_pin", "0.2")):
            inertial = ET.SubElement(element(root, "link", name), "inertial")
            ET.SubElement(inertial, "mass", value=mass)
            zeros = {k: "0" for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
            ET.SubElement(inertial, "inertia", **zeros)

    robot_text = _mutated(urdf_text, mutate)
    validate_urdf(robot_text, "arm")


@pytest.mark.parametrize(
    ("case", "content", "fragments"),
    [
        ("missing", None, ["does not exist", "check the path (options: --robot)"]),
        ("empty", "", ["is empty", "give a URDF or xacro file"]),
        ("blank", "  \n\n", ["is empty"]),
        ("not XML", "this is not a robot\n", ["is not well-formed XML", "line 1, column 1"]),
        ("not a robot", "<launch><node/></launch>", ["root element is <launch>, not <robot>"]),
        ("binary", b"\xff\xfe\x00\x01garbage", ["is not UTF-8 text", "save"]),
        (
            "xacro named .urdf",
            '<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro">'
            '<xacro:property name="l" value="1"/><link name="a"/></robot>',
            ["xacro element <xacro:property>", "name the file *.xacro"],
        ),
    ],
)
def test_unusable_robot_file_exits_2(case, content, fragments, tmp_path, earlier, capsys):
    path = tmp_path / "arm.urdf"
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content)
    before = snapshot(earlier)
    code, err = cli(capsys, ["--robot", str(path)], earlier)
    assert_failed(code, err, PROG, str(path), *fragments)
    assert_untouched(earlier, before)
    with pytest.raises(RobotError):
        load_robot(path)


def test_truncated_urdf_is_rejected_with_its_line(urdf_text, tmp_path):
    """yourdfpy "recovers" from such a file; hydromanip names where it breaks."""
    path = tmp_path / "arm.urdf"
    path.write_text(urdf_text[: len(urdf_text) // 2])
    with pytest.raises(URDFError, match=r"not well-formed XML \(.* at line \d+, column \d+\)"):
        load_robot(path)


def test_missing_ee_frame_lists_the_frames_that_exist(tmp_path, earlier, capsys):
    before = snapshot(earlier)
    code, err = cli(capsys, ["--ee", "tool9"], earlier)
    line = assert_failed(code, err, PROG, "end-effector frame 'tool9' does not exist")
    robot = load_robot()
    for name in [f.name for f in robot.model.frames][1:]:
        assert name in line
    assert_untouched(earlier, before)


def test_frame_lookups_never_hand_pinocchio_a_missing_id():
    """``getFrameId`` returns ``nframes`` for a missing name, and ``computeFrameJacobian`` with
    that id corrupts memory: every lookup is checked first."""
    robot = load_robot()
    model = robot.model
    assert model.getFrameId("tool9") == model.nframes  # the trap
    with pytest.raises(FrameNotFoundError) as info:
        frame_id(model, "tool9")
    assert "ee" in info.value.choices and "universe" not in info.value.choices
    with pytest.raises(FrameNotFoundError):
        frame_id(model, "ee_joint", kind=pin.FrameType.BODY)  # a joint frame, not a body
    with pytest.raises(FrameNotFoundError, match="end-effector frame 'tool9'"):
        Robot(model, robot.urdf, robot.source, "tool9")
    assert frame_id(model, "ee") == robot.ee_id < model.nframes


def test_pinocchio_parser_message_is_captured_not_printed(urdf_text, monkeypatch, capfd):
    """With the checks bypassed, urdfdom prints its cause on the C-level stderr and drops the
    element; hydromanip captures that text into the error instead."""
    import hydromanip.model.robot as robot_module
    from hydromanip.model.robot import robot_from_urdf

    monkeypatch.setattr(robot_module, "validate_urdf", lambda *a, **k: None)
    text = _mutated(urdf_text, lambda r: _remove(r, "link", "base_link", "visual/geometry"))
    with pytest.raises(URDFError) as info:
        robot_from_urdf(text, "arm.urdf")
    assert "Could not parse visual element for Link [base_link]" in str(info.value)
    captured = capfd.readouterr()
    assert "Error" not in captured.err and "link.cpp" not in captured.err
    with pytest.raises(URDFError, match=r"Pinocchio cannot build a model from arm\.urdf: .*linkX"):
        robot_from_urdf(_mutated(urdf_text, lambda r: _child(r, "joint1", "linkX")), "arm.urdf")
    assert capfd.readouterr().err == ""


def test_real_process_prints_one_line_even_when_c_code_complains(urdf_text, tmp_path):
    """A real process: nothing but hydromanip's line reaches the terminal (fd 2)."""
    path = tmp_path / "arm.urdf"
    path.write_text(_mutated(urdf_text, lambda r: _remove(r, "link", "link1", "visual/geometry")))
    code = (
        "import sys, hydromanip.model.robot as r; r.validate_urdf = lambda *a, **k: None; "
        "from hydromanip.cli import run_circle_main; sys.exit(run_circle_main(sys.argv[1:]))"
    )
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-c", code, "--robot", str(path), "--no-viewer", "--out", str(out)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1, proc.stderr
    assert proc.stderr.startswith("run_circle.py: error: Pinocchio's URDF parser rejected part")
    assert "Link [link1]" in proc.stderr
    assert proc.stdout == ""
    assert not out.exists()


# ---------------------------------------------------------------------------------------------
# Robot: xacro (expanded in a child process with a time limit)


def _xacro(tmp_path: Path, old: str | None, new: str, name: str = "arm.urdf.xacro") -> Path:
    """The paper's xacro with ``old`` replaced by ``new`` (or just ``new`` if ``old`` is None)."""
    text = DEFAULT_ROBOT.read_text()
    assert old is None or old in text
    path = tmp_path / name
    path.write_text(new if old is None else text.replace(old, new, 1))
    return path


XACRO_CASES = {
    "undefined property": (
        ('<origin xyz="${l1} 0 0" rpy="0 0 0"/>', '<origin xyz="${l_one} 0 0" rpy="0 0 0"/>'),
        ["name 'l_one' is not defined", "when evaluating expression 'l_one'"],
    ),
    "missing include": (
        ('<link name="ee"/>', '<link name="ee"/><xacro:include filename="parts/gripper.xacro"/>'),
        ["No such file or directory", "parts/gripper.xacro"],
    ),
    "macro without a parameter": (
        ('mass="${m3}" color="0.85 0.55 0.1 1"/>', 'mass="${m3}"/>'),
        ["Undefined parameters [color]", "in macro 'rod_link'"],
    ),
    "unknown macro": (
        ('<xacro:rod_link name="link3"', '<xacro:rod_lnk name="link3"'),
        ["unknown macro name: xacro:rod_lnk"],
    ),
    "self-include (runaway recursion)": (
        (None, '<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro">'
               '<xacro:include filename="arm.urdf.xacro"/><link name="a"/></robot>'),
        ["recurses without end", "a file that includes itself"],
    ),
    "macro calling itself": (
        ('<link name="ee"/>', '<xacro:macro name="loop" params="n"><xacro:loop n="${n}"/>'
         '</xacro:macro><xacro:loop n="1"/><link name="ee"/>'),
        ["recurses without end", "in macro 'loop'"],
    ),
    "malformed xacro": (
        ('<link name="ee"/>', '<link name="ee">'),
        ["mismatched tag"],
    ),
}  # fmt: skip


@pytest.mark.parametrize("case", list(XACRO_CASES))
def test_xacro_error_exits_2_with_xacros_message(case, tmp_path, earlier, capsys):
    (old, new), fragments = XACRO_CASES[case]
    path = _xacro(tmp_path, old, new)
    before = snapshot(earlier)
    code, err = cli(capsys, ["--robot", str(path), "--actuators", str(DEFAULT_ACTUATORS)], earlier)
    assert_failed(code, err, PROG, f"xacro cannot expand {path}", *fragments, "fix the xacro")
    assert_untouched(earlier, before)
    with pytest.raises(XacroError) as info:
        load_robot(path)
    assert info.value.path == str(path)


def test_xacro_expression_that_never_finishes_is_killed(tmp_path, earlier, capsys, monkeypatch):
    monkeypatch.setenv("HYDROMANIP_XACRO_TIMEOUT", "1")
    path = _xacro(tmp_path, '<xacro:property name="m1" value="7.3"/>',
                  '<xacro:property name="m1" value="${9**9**9}"/>')  # fmt: skip
    before = snapshot(earlier)
    code, err = cli(capsys, ["--robot", str(path)], earlier)
    assert_failed(code, err, PROG, f"did not finish expanding {path} within 1 s",
                  "HYDROMANIP_XACRO_TIMEOUT")  # fmt: skip
    assert_untouched(earlier, before)
    with pytest.raises(XacroTimeoutError) as info:
        load_robot(path, xacro_timeout=0.5)
    assert info.value.timeout == 0.5


def test_bad_xacro_timeout_setting_is_an_error(monkeypatch):
    monkeypatch.setenv("HYDROMANIP_XACRO_TIMEOUT", "soon")
    with pytest.raises(XacroError, match="HYDROMANIP_XACRO_TIMEOUT='soon'"):
        load_robot()


# ---------------------------------------------------------------------------------------------
# Actuators TOML


def _toml(tmp_path: Path, old: str, new: str) -> Path:
    assert old in TOML, old
    path = tmp_path / "actuators.toml"
    path.write_text(TOML.replace(old, new, 1))
    return path


TOML_CASES = {
    "unknown key": (("stroke = 0.15875", "strok = 0.15875"),
                    ["unknown key 'strok'", "did you mean 'stroke'", "valid keys:"]),
    "joint that does not exist": (('joint = "joint2"', 'joint = "joint9"'),
                                  ["joint 'joint9' does not exist", "joint1, joint2, joint3"]),
    "frame that does not exist": (('frame = "cyl2_base_pin"', 'frame = "cyl9_base_pin"'),
                                  ["frame 'cyl9_base_pin' does not exist", "cyl2_base_pin"]),
    "negative cap area": (("cap_area = 3.167e-3 ", "cap_area = -3.167e-3 "),
                          ["cap_area must be > 0, got -0.003167"]),
    "zero annulus area": (("annulus_area = 2.6603e-3 ", "annulus_area = 0.0 "),
                          ["annulus_area must be > 0, got 0.0"]),
    "rod-side area not below cap area": (("annulus_area = 2.6603e-3 ", "annulus_area = 4e-3 "),
                                         ["annulus_area (0.004 m^2) must be smaller than "
                                          "cap_area (0.003167 m^2)"]),
    "zero stroke": (("stroke = 0.15875", "stroke = 0"), ["stroke must be > 0, got 0.0"]),
    "negative stroke": (("stroke = 0.1016", "stroke = -0.1"), ["stroke must be > 0, got -0.1"]),
    "port area not below piston area": (("port_diameter = 0.0127", "port_diameter = 0.06"),
                                        ["port area (0.002827 m^2",
                                         "reduce [circuit] port_diameter"]),
    "supply not above tank pressure": (("tank_pressure = 0.0", "tank_pressure = 8e6"),
                                       ["supply_pressure (7200000.0 Pa) must exceed "
                                        "tank_pressure (8000000.0 Pa)"]),
    "NaN": (("density = 847.16", "density = nan"), ["density = nan is not finite"]),
    "inf": (("stroke = 0.1016", "stroke = inf"), ["stroke = inf is not finite"]),
    "a name that is not a string": (('joint = "joint2"', "joint = 2"),
                                    ['joint must be a name in quotes, like joint = "..."']),
}  # fmt: skip


@pytest.mark.parametrize("case", list(TOML_CASES))
def test_bad_actuators_file_exits_2(case, tmp_path, earlier, capsys):
    (old, new), fragments = TOML_CASES[case]
    path = _toml(tmp_path, old, new)
    before = snapshot(earlier)
    code, err = cli(capsys, ["--actuators", str(path)], earlier)
    assert_failed(code, err, PROG, str(path), *fragments)
    assert_untouched(earlier, before)
    with pytest.raises((ConfigError, FrameNotFoundError)):
        build_arm(load_robot(), load_actuators(path))


def test_toml_syntax_error_gives_the_line(tmp_path, earlier, capsys):
    path = _toml(tmp_path, "stroke = 0.15875", "stroke = = 0.15875")
    line_no = 1 + TOML.splitlines().index("stroke = 0.15875")
    before = snapshot(earlier)
    code, err = cli(capsys, ["--actuators", str(path)], earlier)
    assert_failed(code, err, PROG, f"{path}: TOML syntax error", f"line {line_no}")
    assert_untouched(earlier, before)
    with pytest.raises(TOMLSyntaxError) as info:
        load_actuators(path)
    assert info.value.line == line_no and info.value.column > 0


def test_unknown_key_error_carries_the_suggestion():
    with pytest.raises(UnknownKeyError) as info:
        parse_actuators(TOML.replace("density", "densty"), "a.toml")
    assert info.value.key == "densty" and info.value.suggestion == "density"
    assert "supply_pressure" in info.value.valid


def test_missing_actuators_file_exits_2(tmp_path, earlier, capsys):
    code, err = cli(capsys, ["--actuators", str(tmp_path / "none.toml")], earlier)
    assert_failed(
        code, err, PROG, "none.toml does not exist", "check the path (options: --actuators)"
    )


# ---------------------------------------------------------------------------------------------
# Trajectory and options


@pytest.mark.parametrize(
    ("argv", "fragments"),
    [
        (["--radius", "0"], ["radius must be a finite number > 0 [m], got 0.0"]),
        (["--radius", "-0.1"], ["radius must be a finite number > 0 [m], got -0.1"]),
        (["--rate", "0"], ["rate must be a finite number > 0 [Hz], got 0.0"]),
        (["--rate", "-500"], ["rate must be a finite number > 0 [Hz], got -500.0"]),
        (["--laps", "0"], ["laps must be a whole number >= 1, got 0"]),
        (["--laps", "-2"], ["laps must be a whole number >= 1, got -2"]),
        (["--period", "0"], ["period must be a finite number > 0 [s], got 0.0"]),
        (["--radius", "nan"], ["radius must be a finite number > 0 [m], got nan"]),
        (["--radius", "inf"], ["radius must be a finite number > 0 [m], got inf"]),
        (["--rate", "inf"], ["rate must be a finite number > 0 [Hz], got inf"]),
        (["--period", "nan"], ["period must be a finite number > 0 [s], got nan"]),
        (["--center", "0.8", "nan", "0"], ["center: [0.8, nan, 0.0] is not finite"]),
        (["--center", "inf", "0", "0"], ["center: [inf, 0.0, 0.0] is not finite"]),
        (["--normal", "0", "0", "inf"], ["normal: [0.0, 0.0, inf] is not finite"]),
        (["--normal", "0", "0", "0"], ["normal must not be the zero vector"]),
        (["--payload", "nan"], ["payload must be a finite mass >= 0 kg, got nan"]),
        (["--payload", "-1"], ["payload must be a finite mass >= 0 kg, got -1.0"]),
        (["--length-scale", "nan"], ["length", "nan"]),
        (["--laps", "nan"], ["argument --laps: invalid int value: 'nan'"]),
    ],
)
def test_bad_path_or_option_exits_2(argv, fragments, earlier, capsys):
    before = snapshot(earlier)
    try:
        code, err = cli(capsys, argv, earlier)
    except SystemExit as exc:  # argparse
        code, err = exc.code, capsys.readouterr().err.splitlines()
    assert_failed(code, err, "run_circle.py: error: ", *fragments)
    assert_untouched(earlier, before)


def test_circle_outside_the_workspace_says_how_far(earlier, capsys):
    before = snapshot(earlier)
    code, err = cli(capsys, ["--center", "2.0", "0", "0", *QUICK], earlier)
    line = assert_failed(code, err, PROG, "outside the workspace", "(options: --center, --radius)")
    distance = float(re.search(r"is (\d+\.\d+) m outside", line)[1])
    assert distance == pytest.approx(2.08 - (0.133 + 0.549 + 0.342), abs=0.01)
    assert_untouched(earlier, before)
    with pytest.raises(TrajectoryError):
        from hydromanip.physics.trajectory import Circle
        from hydromanip.studies.pipeline import analyse_circle

        analyse_circle(build_arm(load_robot(), load_actuators(DEFAULT_ACTUATORS)),
                       Circle(center=(2.0, 0, 0), laps=1, rate=50))  # fmt: skip


@pytest.mark.parametrize(
    "argv",
    [["--laps", "1.5"], ["--radius"], ["--center", "1", "2"], ["--frobnicate"], ["--rate", "x"]],
)
def test_argparse_errors_are_one_line(argv, capsys):
    with pytest.raises(SystemExit) as info:
        run_circle_main(argv)
    err = capsys.readouterr().err
    assert info.value.code == 2
    assert err.count("\n") == 1 and err.startswith("run_circle.py: error: ")
    assert "usage:" not in err
    with pytest.raises(SystemExit) as info:
        main(["run", *argv])
    err = capsys.readouterr().err
    assert info.value.code == 2 and err.count("\n") == 1
    assert re.match(r"hydromanip( run)?: error: ", err)


def _warnings_and_rest(err: list[str]) -> tuple[list[str], list[str]]:
    warned = [line for line in err if line.startswith("hydromanip: warning: ")]
    return warned, [line for line in err if line not in warned]


def _wide_q3_arm(urdf_text: str, tmp_path: Path) -> Path:
    """The paper's arm with joint 3 free to reach q3 = 0 (the arm stretched: singular)."""

    def mutate(root):
        limit = element(root, "joint", "joint3").find("limit")
        limit.set("lower", repr(-math.radians(140)))
        limit.set("upper", repr(math.radians(140)))

    path = tmp_path / "wide.urdf"
    path.write_text(_mutated(urdf_text, mutate))
    return path


def test_path_through_a_singular_pose_completes_flagged_with_a_warning(urdf_text, tmp_path, capsys):
    """The circle starts where the arm is stretched (q3 = 0: the elbow singularity): the run
    completes, the measures there are isotropy 0 and condition inf, they are counted in the
    summary, and a warning gives the time of the first singular sample.

    The start pose is the middle of the joint ranges, (0, -30, 0) deg, whose end-effector
    position is the circle's first point (the circle is internally tangent to the workspace's
    outer boundary there)."""
    path = _wide_q3_arm(urdf_text, tmp_path)
    robot = load_robot(path)
    model, data = robot.model, robot.model.createData()
    q_mid = (model.lowerPositionLimit + model.upperPositionLimit) / 2
    assert np.allclose(np.degrees(q_mid), [0, -30, 0])
    pin.framesForwardKinematics(model, data, q_mid)
    p0 = data.oMf[robot.ee_id].translation
    radius = 0.05
    normal = (0.5, 0.0, -math.sqrt(3) / 2)  # the plane through the radial direction and y
    from hydromanip.physics.trajectory import Circle

    e1, _ = Circle(radius=radius, normal=normal).basis()
    center = p0 - radius * e1
    out = tmp_path / "out"
    argv = ["--robot", str(path), "--actuators", str(DEFAULT_ACTUATORS), *QUICK,
            "--center", *map(repr, center.tolist()), "--radius", repr(radius),
            "--normal", *map(repr, normal)]  # fmt: skip
    code, err = cli(capsys, argv, out)
    assert code == 0, err
    warned, rest = _warnings_and_rest(err)
    assert rest == []
    singular = [line for line in warned if "singular pose" in line]
    assert len(singular) == 1, warned
    cols = read_timeseries(out / "timeseries.csv")
    flagged = cols["mve_isotropy"] == 0
    assert flagged.any()
    first = cols["t"][np.argmax(flagged)]
    assert f"first at t = {first:.3f} s" in singular[0]
    assert np.all(np.isinf(cols["mve_condition"][flagged]))
    assert np.all(np.isinf(cols["mfe_yoshikawa"][flagged]))
    assert not np.isnan(np.column_stack(list(cols.values()))).any()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["singular_samples"]["mve"] == int(flagged.sum())


def _singular_run(path):
    """A stand-in of a run along ``path`` whose Jacobian is singular at its third sample."""
    from types import SimpleNamespace

    # as a Run keeps it (hydromanip.studies.stream): per prefix, (count, time of the first)
    return SimpleNamespace(path=path, samples=5, singular={"mve": (1, 0.2), "mpe": (0, None)})


def test_the_singular_pose_warning_names_what_the_run_followed():
    from hydromanip.physics.joint_motion import LogTiming
    from hydromanip.physics.paths import Circle, WaypointPath
    from hydromanip.studies.checks import singular_message

    waypoints = WaypointPath(
        np.array([0.0, 1.0, 2.0]), np.array([[0.8, 0, 0], [0.8, 0.1, 0], [0.8, 0.1, 0.1]])
    )
    log = LogTiming(rate=10.0, log_rate=10.0, resampled=False, window=0, period=0.4)
    said = {kind: singular_message(_singular_run(path)) for kind, path in
            (("circle", Circle()), ("waypoints", waypoints), ("log", log))}  # fmt: skip
    assert said["circle"].startswith("the path passes through a singular pose (the Jacobian J at 1")
    assert said["circle"].endswith("; move or shrink the circle for finite measures")
    assert said["waypoints"].endswith("; move the path's waypoints for finite measures")
    assert said["log"].startswith("the joint log passes through a singular pose")
    assert said["log"].endswith("counted in summary.json 'singular_samples'")


def _narrow_joint1_arm(urdf_text: str, tmp_path: Path) -> Path:
    """The paper's arm with joint 1 limited to +-5.72 deg: the default circle needs 5.74."""

    def mutate(root):
        limit = element(root, "joint", "joint1").find("limit")
        limit.set("lower", repr(-math.radians(5.72)))
        limit.set("upper", repr(math.radians(5.72)))

    path = tmp_path / "narrow.urdf"
    path.write_text(_mutated(urdf_text, mutate))
    return path


def _short_stroke(tmp_path: Path) -> Path:
    return _toml(tmp_path, "stroke = 0.1016", "stroke = 0.02")


def _low_supply(tmp_path: Path) -> Path:
    return _toml(tmp_path, "supply_pressure = 7.2e6", "supply_pressure = 2.0e5")


INFEASIBLE = {
    "joint limit": (
        lambda text, tmp: ["--robot", str(_narrow_joint1_arm(text, tmp)), "--actuators",
                           str(DEFAULT_ACTUATORS), "--center", "0.8", "0", "0", "--radius", "0.08"],
        "joint limit (joint1 by",
        "joint_limits",
    ),
    "stroke": (
        lambda text, tmp: ["--actuators", str(_short_stroke(tmp))],
        "cylinder stroke (joint3 by",
        "strokes",
    ),
    "pressure": (
        lambda text, tmp: ["--actuators", str(_low_supply(tmp))],
        "chamber pressure bound (",
        "pressures",
    ),
}  # fmt: skip


@pytest.mark.parametrize("case", list(INFEASIBLE))
def test_violated_limit_completes_with_feasible_0_and_a_warning(case, urdf_text, tmp_path, capsys):
    make_argv, fragment, key = INFEASIBLE[case]
    out = tmp_path / "out"
    code, err = cli(capsys, [*make_argv(urdf_text, tmp_path), *QUICK], out)
    assert code == 0, err
    warned, rest = _warnings_and_rest(err)
    assert rest == []
    infeasible = [line for line in warned if "infeasible" in line]
    assert len(infeasible) == 1, warned
    assert fragment in infeasible[0] and "move or shrink the circle" in infeasible[0]
    assert infeasible[0].endswith("strict mode makes this an error (options: --strict)")
    cols = read_timeseries(out / "timeseries.csv")
    bad = cols["feasible"] == 0
    assert bad.any()
    assert f"first at t = {cols['t'][np.argmax(bad)]:.3f} s" in infeasible[0]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["feasibility"]["feasible"] is False
    assert summary["feasibility"]["infeasible_samples"] == int(bad.sum())
    assert summary["feasibility"][key]["violating_samples"] > 0


@pytest.mark.parametrize("case", list(INFEASIBLE))
def test_violated_limit_with_strict_exits_2(case, urdf_text, tmp_path, earlier, capsys):
    make_argv, fragment, _ = INFEASIBLE[case]
    before = snapshot(earlier)
    code, err = cli(capsys, [*make_argv(urdf_text, tmp_path), *QUICK, "--strict"], earlier)
    said = "; nothing was written (strict mode makes a violated limit an error); move or shrink "
    said += "the circle, or change the actuators (options: --strict)"
    line = assert_failed(code, err, PROG, "the path is infeasible at", fragment, said)
    assert "feasible = 0" not in line and "timeseries" not in line  # nothing to read there
    assert_untouched(earlier, before)


def _waypoints_of_the_default_circle(tmp_path: Path) -> Path:
    """The default circle as 41 waypoints of a --path file (t, x, y, z)."""
    from hydromanip.physics.trajectory import Circle

    circle = Circle(laps=1)
    t = np.linspace(0.0, circle.period, 41)
    x, _, _ = circle.reference(t)
    path = tmp_path / "circle.csv"
    rows = "\n".join(
        ",".join(repr(float(v)) for v in (ti, *xi)) for ti, xi in zip(t, x, strict=True)
    )
    path.write_text("t,x,y,z\n" + rows + "\n")
    return path


def test_an_infeasible_waypoint_path_speaks_of_its_waypoints_not_of_a_circle(tmp_path, capsys):
    argv = ["--path", str(_waypoints_of_the_default_circle(tmp_path)), "--rate", "50"]
    argv += ["--actuators", str(_short_stroke(tmp_path))]
    code, err = cli(capsys, argv, tmp_path / "out")
    assert code == 0, err
    warned, _ = _warnings_and_rest(err)
    (line,) = [w for w in warned if "infeasible" in w]
    assert "the path is infeasible at" in line and "cylinder stroke (joint3 by" in line
    assert "move the path's waypoints, or change the actuators" in line
    assert "the circle" not in line
    code, err = cli(capsys, [*argv, "--strict"], tmp_path / "strict")
    line = assert_failed(code, err, "nothing was written", "move the path's waypoints")
    assert "the circle" not in line and not (tmp_path / "strict").exists()


def test_feasibility_error_carries_the_report(tmp_path):
    from hydromanip.errors import FeasibilityError
    from hydromanip.physics.trajectory import Circle
    from hydromanip.studies.checks import check_result
    from hydromanip.studies.pipeline import analyse_circle

    arm = build_arm(load_robot(), load_actuators(_short_stroke(tmp_path)))
    result = analyse_circle(arm, Circle(laps=1, rate=50))
    with pytest.raises(FeasibilityError) as info:
        check_result(result, strict=True)
    assert info.value.report["strokes"]["feasible"] is False
    with pytest.warns(errors.FeasibilityWarning, match="cylinder stroke"):
        check_result(result)


# ---------------------------------------------------------------------------------------------
# Files and faults: unwritable, disk full, Ctrl-C


@pytest.fixture(scope="module")
def previous_run(tmp_path_factory) -> Path:
    """A complete earlier run (quick), made once; tests copy it."""
    import shutil

    out = tmp_path_factory.mktemp("previous") / "results"
    mp = pytest.MonkeyPatch()

    def old_figures(cols, d, analysis=None, executor=None, meanwhile=None):
        Path(d).mkdir(parents=True, exist_ok=True)
        (Path(d) / "power.png").write_bytes(b"old")
        if meanwhile is not None:
            meanwhile()

    mp.setattr("hydromanip.viz.plots.write_figures", old_figures)
    try:
        assert run_circle_main([*QUICK, "--period", "2", "--no-viewer", "--quiet",
                                "--out", str(out)]) == 0  # fmt: skip
    finally:
        mp.undo()
    keep = tmp_path_factory.mktemp("previous_copy") / "results"
    shutil.copytree(out, keep)
    return keep


@pytest.fixture
def previous(previous_run, tmp_path) -> Path:
    import shutil

    out = tmp_path / "results"
    shutil.copytree(previous_run, out)
    return out


def test_previous_run_is_a_whole_set(previous):
    names = set(snapshot(previous))
    assert {"timeseries.csv", "summary.json", "figures/power.png", output.MANIFEST} <= names
    manifest = json.loads((previous / output.MANIFEST).read_text())
    assert manifest["command"] == "run"
    assert set(manifest["files"]) == names - {output.MANIFEST}


def test_new_run_replaces_the_whole_set(previous, capsys):
    old = snapshot(previous)
    stale = previous / "figures" / "stale.png"  # listed by the previous set, not written now
    stale.write_bytes(b"stale")
    manifest = json.loads((previous / output.MANIFEST).read_text())
    manifest["files"].append("figures/stale.png")
    (previous / output.MANIFEST).write_text(json.dumps(manifest))
    mine = previous / "notes.txt"  # the user's own file: never touched
    mine.write_text("mine")
    code, err = cli(capsys, QUICK, previous)
    assert code == 0, err
    new = snapshot(previous)
    assert new["timeseries.csv"] != old["timeseries.csv"]
    assert new["figures/power.png"] == b"\x89PNG\r\n\x1a\nnew"
    assert not stale.exists() and mine.read_text() == "mine"
    assert (previous / "timeseries.csv").stat().st_mode & 0o044  # readable, not 0600


@pytest.mark.parametrize(
    ("make_out", "fragments"),
    [
        (lambda tmp: tmp / "a_file" / "sub", ["cannot create the output directory", "is a file"]),
        (lambda tmp: tmp / "a_file", ["is a file, not a directory"]),
    ],
)
def test_unwritable_output_directory_exits_2_before_computing(make_out, fragments, tmp_path,
                                                              capsys, monkeypatch):  # fmt: skip
    (tmp_path / "a_file").write_text("x")
    monkeypatch.setattr(
        "hydromanip.model.robot.load_robot", lambda *a, **k: pytest.fail("computed")
    )
    code, err = cli(capsys, QUICK, make_out(tmp_path))
    assert_failed(code, err, PROG, *fragments, "choose a")
    assert (tmp_path / "a_file").read_text() == "x"


def test_output_directory_without_permission_exits_2(previous, capsys, monkeypatch):
    """Root ignores permission bits, so the refusal is simulated."""
    before = snapshot(previous)
    monkeypatch.setattr(output.os, "access", lambda path, mode: False)
    code, err = cli(capsys, QUICK, previous)
    assert_failed(
        code, err, PROG, "permission denied", "choose a writable output directory (options: --out)"
    )
    assert_untouched(previous, before)


def test_output_messages_name_the_path_and_the_command_line_adds_out(tmp_path, capsys):
    """The library speaks of the output directory by its path and names its parameter
    (``params``); the command line turns that into its option, --out."""
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    for call, fragment in (
        (lambda: output.check_writable(a_file), "is a file, not a directory"),
        (lambda: output.check_writable(a_file / "sub"), "cannot create the output directory"),
        (lambda: output.make_dir(a_file / "sub"), "choose a writable output directory"),
    ):
        with pytest.raises(OutputError) as info:
            call()
        assert fragment in str(info.value) and str(a_file) in str(info.value)
        assert "--" not in str(info.value) and info.value.params == ("out",)
    code, err = cli(capsys, QUICK, a_file)
    line = assert_failed(code, err, PROG, f"the output directory {a_file} is a file")
    assert line.endswith("choose a directory for the results (options: --out)")


def test_read_only_parent_stages_inside_the_output_directory(previous, capsys, monkeypatch):
    """--out is writable but its parent is not: the staging directory goes inside --out."""
    real = output.tempfile.mkdtemp

    def mkdtemp(prefix=None, suffix=None, dir=None):
        if Path(dir) == previous.parent:
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(dir))
        return real(prefix=prefix, suffix=suffix, dir=dir)

    monkeypatch.setattr(output.tempfile, "mkdtemp", mkdtemp)
    old = snapshot(previous)
    code, err = cli(capsys, QUICK, previous)
    assert code == 0, err
    new = snapshot(previous)
    assert set(new) == set(old) and new["timeseries.csv"] != old["timeseries.csv"]
    assert not [p for p in previous.iterdir() if p.name.endswith(".partial")]


def _full_disk_after(monkeypatch, name: str, exc: BaseException) -> None:
    """Make writing the file called ``name`` fail half-way through, with ``exc``."""
    real = output.write_text

    def write_text(path, text):
        if Path(path).name != name:
            return real(path, text)
        with output.atomic_path(path) as tmp:
            tmp.write_text(text[: len(text) // 2])
            raise exc

    monkeypatch.setattr(output, "write_text", write_text)


def test_disk_full_while_writing_leaves_previous_results(previous, capsys, monkeypatch):
    before = snapshot(previous)
    _full_disk_after(monkeypatch, "summary.json", OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)))
    code, err = cli(capsys, QUICK, previous)
    assert_failed(code, err, PROG, f"cannot write {previous / 'summary.json'}",
                  "No space left on device", "previous results", "unchanged")  # fmt: skip
    assert_untouched(previous, before)


def test_disk_full_while_moving_in_rolls_back(previous, capsys, monkeypatch):
    """The renames of the staged set fail part-way: those already done are undone."""
    before = snapshot(previous)
    real = os.replace

    def replace(src, dst):
        if Path(dst) == previous / "summary.json" and ".partial" in str(src):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(dst))
        return real(src, dst)

    monkeypatch.setattr(output.os, "replace", replace)
    code, err = cli(capsys, QUICK, previous)
    assert_failed(code, err, PROG, "No space left on device", "unchanged")
    assert_untouched(previous, before)


def test_output_error_carries_errno(tmp_path, monkeypatch):
    _full_disk_after(monkeypatch, "x.json", OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)))
    with pytest.raises(OutputError) as info, output.result_set(tmp_path / "out", "run") as stage:
        output.write_json(stage / "x.json", {"a": 1})
    assert info.value.errno == errno.ENOSPC
    assert info.value.path == str(tmp_path / "out" / "x.json")
    assert list(tmp_path.iterdir()) == []  # nothing left: no out, no staging directory


def test_ctrl_c_while_writing_exits_130_and_keeps_previous_results(previous, capsys,
                                                                   monkeypatch):  # fmt: skip
    before = snapshot(previous)
    _full_disk_after(monkeypatch, "summary.json", KeyboardInterrupt())
    code, err = cli(capsys, QUICK, previous)
    assert_failed(code, err, "run_circle.py: interrupted; earlier results are unchanged",
                  status=130)  # fmt: skip
    assert_untouched(previous, before)


def test_ctrl_c_while_writing_a_first_run_leaves_nothing(tmp_path, capsys, monkeypatch):
    _full_disk_after(monkeypatch, "summary.json", KeyboardInterrupt())
    out = tmp_path / "new" / "results"
    code, err = cli(capsys, QUICK, out)
    assert_failed(code, err, "interrupted", status=130)
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_while_the_summary_is_made_stops_the_timeseries_thread(previous, capsys,
                                                                      monkeypatch):  # fmt: skip
    """The timeseries is written in a thread while the summary is made: Ctrl-C then stops it
    before its next block, and the previous set stays whole."""
    import threading

    before, threads = snapshot(previous), threading.active_count()

    def interrupted(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr("hydromanip.studies.summary.summarise", interrupted)
    code, err = cli(capsys, ["--laps", "20", "--rate", "50"], previous)
    assert_failed(code, err, "run_circle.py: interrupted; earlier results are unchanged",
                  status=130)  # fmt: skip
    assert_untouched(previous, before)
    assert threading.active_count() == threads  # no thread left behind


def test_disk_full_while_the_timeseries_is_written_chunk_by_chunk_leaves_previous_results(
    previous, capsys, monkeypatch
):
    """The timeseries is written chunk by chunk as the analysis streams: its error ends the
    run as any other write error, once, and the previous set stays whole."""
    before = snapshot(previous)

    def full(writer, columns):
        raise OutputError("cannot write timeseries.csv: No space left on device", path="x")

    monkeypatch.setattr("hydromanip.io.timeseries.TimeseriesWriter.write", full)
    code, err = cli(capsys, QUICK, previous)
    assert_failed(code, err, PROG, "No space left on device", "unchanged")
    assert_untouched(previous, before)


def test_ctrl_c_after_the_new_set_is_in_place_says_it_is_complete(previous, capsys, monkeypatch):
    """An interruption after the commit (the viewer starting) must not claim the old set."""
    before = snapshot(previous)

    def interrupted(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr("hydromanip.cli.run.show", interrupted)
    code, err = cli(capsys, QUICK, previous)
    assert_failed(code, err, f"run_circle.py: interrupted; the results in {previous}/ are complete",
                  status=130)  # fmt: skip
    assert snapshot(previous)["timeseries.csv"] != before["timeseries.csv"]


def test_result_stamp_changes_with_a_committed_set_only(tmp_path):
    out = tmp_path / "out"
    assert output.result_stamp(out) is None
    with output.result_set(out, "run") as stage:
        output.write_json(stage / "x.json", {"a": 1})
    first = output.result_stamp(out)
    assert first is not None
    with pytest.raises(KeyboardInterrupt), output.result_set(out, "run") as stage:
        output.write_json(stage / "x.json", {"a": 2})
        raise KeyboardInterrupt  # rolled back: the same set, the same stamp
    assert output.result_stamp(out) == first
    with output.result_set(out, "run") as stage:
        output.write_json(stage / "x.json", {"a": 3})
    assert output.result_stamp(out) != first


def test_urdf_subcommand_output_errors_are_one_line(tmp_path, capsys):
    (tmp_path / "a_file").write_text("x")
    code = main(["urdf", "-o", str(tmp_path / "a_file" / "arm.urdf")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "hydromanip: error: cannot write to" in err


# ---------------------------------------------------------------------------------------------
# docs/errors.md lists every error and every message


DOCS = REPO / "docs" / "errors.md"


def _normal(text: str) -> str:
    return " ".join(text.replace("`", "").replace("\\|", "|").split())


def _message_fragments(full: bool = False) -> dict[str, str]:
    """fragment -> file:line, for every message hydromanip raises: the longest literal part of
    the first argument of each ``raise ...Error(...)`` and of each ``check.fail(...)`` problem
    in validate.py (with ``full``, all its literal parts joined, and the path from the
    package)."""
    out = {}
    for path in sorted((REPO / "hydromanip").rglob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if not isinstance(node, ast.Call) or not node.args:
                continue
            func = node.func
            name = func.id if isinstance(func, ast.Name) else getattr(func, "attr", "")
            if name == "fail" and len(node.args) >= 3:
                arg = node.args[2]
            elif name.endswith("Error") and name[0].isupper():
                arg = node.args[0]
            else:
                continue
            if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                parts = [arg.value]
            elif isinstance(arg, ast.JoinedStr):
                parts = [v.value for v in arg.values if isinstance(v, ast.Constant)]
            else:
                continue
            if full:
                where = path.relative_to(REPO).as_posix()
                out[" ".join(parts)] = f"{where}:{node.lineno}"
                continue
            best = max((_normal(p).strip(" :;,.'\"()") for p in parts), key=len, default="")
            if len(best) >= 8:
                out[best] = f"{path.name}:{node.lineno}"
    return out


def test_docs_list_every_error_class():
    text = DOCS.read_text()
    classes = [
        name
        for name, obj in vars(errors).items()
        if isinstance(obj, type) and issubclass(obj, HydromanipError | errors.HydromanipWarning)
    ]
    assert len(classes) >= 15
    missing = [name for name in classes if f"`{name}`" not in text]
    assert not missing, f"docs/errors.md does not document: {missing}"


def test_docs_list_every_message():
    text = _normal(DOCS.read_text())
    fragments = _message_fragments()
    assert len(fragments) > 80
    missing = {f: where for f, where in fragments.items() if f not in text}
    assert not missing, "docs/errors.md lacks these messages:\n" + "\n".join(
        f"  {where}: {fragment}" for fragment, where in sorted(missing.items(), key=lambda x: x[1])
    )


def test_library_messages_name_no_command_line_option():
    """Library messages speak of values and parameters; the command line adds its options
    (from ``HydromanipError.params``), so no message outside hydromanip/cli names one."""
    named = {
        fragment: where
        for fragment, where in _message_fragments(full=True).items()
        if re.search(r"--[a-z]", fragment) and "/cli/" not in where
    }
    assert not named, named


def test_cli_adds_the_options_of_the_parameters_an_error_names(tmp_path, capsys):
    from hydromanip.physics.trajectory import Circle

    with pytest.raises(ConfigError) as exc:
        Circle(rate=0.5)
    assert exc.value.params == ("rate",) and "--" not in str(exc.value)
    code = run_circle_main(["--rate", "0.5", "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and err.rstrip().endswith("raise the rate (options: --rate)"), err
