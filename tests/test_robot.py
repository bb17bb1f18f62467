"""The paper's arm as URDF: Pinocchio and yourdfpy read the same model, and it holds the paper's
data (Table 3 masses, rod inertias, docs/physics.md §2's joint limits); the ``urdf`` subcommand
and the missing-frame error."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from hydromanip.cli import main, run_circle_main
from hydromanip.errors import FrameNotFoundError
from hydromanip.model.robot import load_robot

#: Paper Table 3: link -> (length [m], mass [kg]).
TABLE3 = {"link1": (0.133, 7.3), "link2": (0.549, 22.5), "link3": (0.342, 15.7)}
ROD_RADIUS = 0.03  # [m], docs/physics.md §2: links are uniform solid rods of this radius
#: The joint limits of docs/physics.md §2 [deg].
LIMITS_DEG = {"joint1": (-27.5, 27.5), "joint2": (-75.0, 15.0), "joint3": (10.0, 140.0)}

# Both parsers read the same decimal strings from the URDF into doubles, and Pinocchio only
# composes a few exact-identity placements: agreement is to round-off of values ~1, so 1e-12.
SAME = 1e-12


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def yurdf(robot, tmp_path_factory):
    path = tmp_path_factory.mktemp("urdf") / "arm.urdf"
    path.write_text(robot.urdf)
    return yourdfpy.URDF.load(str(path), load_meshes=False, build_scene_graph=False)


def _pin_joint_type_axis(jmodel) -> tuple[str, np.ndarray]:
    """URDF type and axis of a Pinocchio 1-DOF joint model."""
    name = jmodel.shortname()
    unit = {"X": [1.0, 0, 0], "Y": [0, 1.0, 0], "Z": [0, 0, 1.0]}
    if name in ("JointModelRX", "JointModelRY", "JointModelRZ"):
        return "revolute", np.array(unit[name[-1]])
    if name in ("JointModelPX", "JointModelPY", "JointModelPZ"):
        return "prismatic", np.array(unit[name[-1]])
    if name == "JointModelRevoluteUnaligned":
        return "revolute", np.asarray(jmodel.axis)
    if name == "JointModelPrismaticUnaligned":
        return "prismatic", np.asarray(jmodel.axis)
    raise AssertionError(f"unexpected joint model {name}")


def _pin_joints(model: pin.Model) -> dict[str, dict]:
    """Every URDF joint as Pinocchio sees it: type, axis, parent/child link, origin, limits."""
    frames = model.frames
    out = {}
    for fid, f in enumerate(frames):
        if f.type not in (pin.FrameType.JOINT, pin.FrameType.FIXED_JOINT) or fid == 0:
            continue
        parent = frames[f.parentFrame]
        child = [c.name for c in frames if c.type == pin.FrameType.BODY and c.parentFrame == fid]
        row = {"parent": parent.name, "child": child[0]}
        if f.type == pin.FrameType.FIXED_JOINT:
            row |= {"type": "fixed", "origin": parent.placement.inverse() * f.placement}
        else:
            jid = model.getJointId(f.name)
            jtype, axis = _pin_joint_type_axis(model.joints[jid])
            iv = model.joints[jid].idx_v
            iq = model.joints[jid].idx_q
            row |= {
                "type": jtype,
                "axis": axis,
                "origin": parent.placement.inverse() * model.jointPlacements[jid],
                "limit": (
                    model.lowerPositionLimit[iq],
                    model.upperPositionLimit[iq],
                    model.effortLimit[iv],
                    model.velocityLimit[iv],
                ),
            }
        out[f.name] = row
    return out


def test_pinocchio_and_yourdfpy_agree_on_joints(robot, yurdf):
    pin_joints = _pin_joints(robot.model)
    y_joints = {j.name: j for j in yurdf.robot.joints}
    assert set(pin_joints) == set(y_joints)
    for name, p in pin_joints.items():
        y = y_joints[name]
        assert p["type"] == y.type, name
        assert (p["parent"], p["child"]) == (y.parent, y.child), name
        np.testing.assert_allclose(p["origin"].homogeneous, y.origin, rtol=0, atol=SAME)
        if y.type == "fixed":
            continue
        np.testing.assert_allclose(p["axis"], y.axis, rtol=0, atol=SAME)
        limit = (y.limit.lower, y.limit.upper, y.limit.effort, y.limit.velocity)
        np.testing.assert_allclose(p["limit"], limit, rtol=SAME, atol=0)


def test_moving_joints_in_model_order(robot):
    assert robot.joint_names == ("joint1", "joint2", "joint3")
    assert robot.ee_frame == "ee"


def test_pinocchio_and_yourdfpy_agree_on_link_inertias(robot, yurdf):
    """Per joint, the yourdfpy links fixed to it (inertias moved into the joint frame and
    summed) equal Pinocchio's body inertia model.inertias[joint] (mass, COM, rotational)."""
    model = robot.model
    expected = [pin.Inertia.Zero() for _ in range(model.njoints)]
    for link in yurdf.robot.links:
        if link.inertial is None:
            continue
        body = model.frames[model.getFrameId(link.name, pin.FrameType.BODY)]
        origin = pin.SE3(link.inertial.origin)
        at_com = pin.Inertia(link.inertial.mass, np.zeros(3), link.inertial.inertia)
        expected[body.parentJoint] += (body.placement * origin).act(at_com)
    for jid in range(1, model.njoints):
        got, want = model.inertias[jid], expected[jid]
        assert got.mass == pytest.approx(want.mass, rel=SAME), model.names[jid]
        np.testing.assert_allclose(got.lever, want.lever, rtol=0, atol=SAME)
        np.testing.assert_allclose(got.inertia, want.inertia, rtol=0, atol=SAME)
    y_total = sum(link.inertial.mass for link in yurdf.robot.links if link.inertial is not None)
    # 7.3 + 22.5 + 15.7 in doubles: a few ulps of 45.5
    assert pin.computeTotalMass(model) == pytest.approx(45.5, abs=1e-12)
    assert y_total == pytest.approx(45.5, abs=1e-12)  # same sum, same round-off


def test_masses_and_inertias_are_table3_uniform_rods(yurdf):
    links = {link.name: link for link in yurdf.robot.links}
    r = ROD_RADIUS
    for name, (length, mass) in TABLE3.items():
        inertial = links[name].inertial
        axial = mass * r**2 / 2
        transverse = mass * (3 * r**2 + length**2) / 12
        # xacro prints the products it computes with repr precision: round-off only
        assert inertial.mass == pytest.approx(mass, rel=SAME)
        np.testing.assert_allclose(inertial.origin[:3, 3], [length / 2, 0, 0], rtol=0, atol=SAME)
        np.testing.assert_allclose(inertial.origin[:3, :3], np.eye(3), rtol=0, atol=SAME)
        np.testing.assert_allclose(
            inertial.inertia, np.diag([axial, transverse, transverse]), rtol=SAME, atol=SAME
        )
    massive = {name for name, link in links.items() if link.inertial and link.inertial.mass > 0}
    assert massive == set(TABLE3)  # pins, base and ee carry no mass


def test_joint_limits_are_design_md_limits(robot):
    model = robot.model
    for name, (lo, hi) in LIMITS_DEG.items():
        iq = model.joints[model.getJointId(name)].idx_q
        # degrees -> radians in xacro with pi/180: round-off of values ~1 rad
        assert np.degrees(model.lowerPositionLimit[iq]) == pytest.approx(lo, abs=1e-9)
        assert np.degrees(model.upperPositionLimit[iq]) == pytest.approx(hi, abs=1e-9)


def test_urdf_subcommand_writes_the_expanded_urdf(robot, tmp_path, capsys):
    path = tmp_path / "sub" / "arm.urdf"
    assert main(["urdf", "-o", str(path)]) == 0
    assert path.read_text() == robot.urdf
    capsys.readouterr()
    assert main(["urdf"]) == 0
    assert capsys.readouterr().out == robot.urdf


def test_missing_ee_frame_error_lists_existing_frames(robot):
    with pytest.raises(FrameNotFoundError) as info:
        load_robot(ee="tool0")
    message = str(info.value)
    assert "tool0" in message
    names = [f.name for f in robot.model.frames][1:]  # all but Pinocchio's "universe"
    assert info.value.choices == tuple(names)
    for name in names:
        assert name in message
    assert "\n" not in message


def test_missing_ee_frame_on_command_line_exits_2_with_frame_list(tmp_path, capsys):
    out = tmp_path / "out"
    code = run_circle_main(["--ee", "tool0", "--no-viewer", "--quiet", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "tool0" in err and "link3" in err and "cyl2_rod_pin" in err
    assert not out.exists()
