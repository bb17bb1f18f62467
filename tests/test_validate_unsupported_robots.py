"""Robots whose end-effector chain hydromanip cannot analyse are refused with one line naming
the joint and the reason, before any work (they used to give wrong numbers or an IndexError)."""

from __future__ import annotations

from pathlib import Path

import pytest

from hydromanip.cli import main
from hydromanip.errors import RobotError
from hydromanip.model.actuators import load_actuators
from hydromanip.model.arm import build_arm
from hydromanip.model.robot import DEFAULT_ACTUATORS, DEFAULT_ROBOT, load_robot

INERTIAL = (
    '<inertial><mass value="1"/>'
    '<inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>'
)


def _gantry(tmp_path: Path) -> Path:
    """Three prismatic joints along x, y, z: a Cartesian gantry."""
    links, joints, parent = ['<link name="base"/>'], [], "base"
    for i, axis in enumerate(("1 0 0", "0 1 0", "0 0 1")):
        links.append(f'<link name="s{i}">{INERTIAL}</link>')
        joints.append(
            f'<joint name="p{i}" type="prismatic"><parent link="{parent}"/>'
            f'<child link="s{i}"/><axis xyz="{axis}"/>'
            '<limit lower="-1" upper="1" effort="1000" velocity="1"/></joint>'
        )
        parent = f"s{i}"
    path = tmp_path / "gantry.urdf"
    path.write_text(f'<robot name="gantry">{"".join(links + joints)}</robot>')
    return path


def _mimic_arm(tmp_path: Path) -> Path:
    """The paper's arm with joint3 made to mimic joint2 (q3 = -q2)."""
    limit = '<limit lower="${10 * deg}" upper="${140 * deg}" effort="5000" velocity="2.0"/>'
    text = DEFAULT_ROBOT.read_text()
    assert text.count(limit) == 1
    path = tmp_path / "mimic.urdf.xacro"
    path.write_text(text.replace(limit, limit + '<mimic joint="joint2" multiplier="-1"/>'))
    return path


CASES = {
    "prismatic-only gantry": (_gantry, "every joint moving the end-effector frame 's2' is "
                              "prismatic (p0, p1, p2)"),
    "mimic joint on the chain": (_mimic_arm, "joint 'joint3' mimics joint 'joint2' and moves "
                                 "the end-effector frame 'ee'"),
}  # fmt: skip


@pytest.mark.parametrize("case", list(CASES))
def test_unsupported_chain_is_refused_with_one_line(case, tmp_path, capsys):
    make, fragment = CASES[case]
    path = make(tmp_path)
    robot = load_robot(path)  # loading (and hydromanip urdf) is fine: only the analysis is not
    with pytest.raises(RobotError, match="hydromanip") as info:
        build_arm(robot, load_actuators(DEFAULT_ACTUATORS))
    assert fragment in str(info.value)
    out = tmp_path / "out"
    argv = ["run", "--robot", str(path), "--actuators", str(DEFAULT_ACTUATORS), "--out", str(out)]
    assert main([*argv, "--no-viewer", "--quiet"]) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and fragment in captured.err
    assert not out.exists()
