"""Another arm through the same code path: the hand-written planar 2-link arm of
docs/own_arm.md (cylinders given by pin points), against its closed forms."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import numpy as np
import pytest

from hydromanip.cli import main
from hydromanip.model.actuators import load_actuators
from hydromanip.model.arm import build_arm
from hydromanip.model.robot import load_robot
from hydromanip.physics.kinematics import evaluate
from hydromanip.physics.measures import ellipsoid_measures

ROOT = Path(__file__).resolve().parent.parent
URDF = ROOT / "examples" / "planar_2link.urdf"
TOML = ROOT / "examples" / "planar_2link.toml"
L1, L2 = 0.5, 0.4  # link lengths of the URDF [m]
XZ = (0, 2)  # task rows x and z


@pytest.fixture(scope="module")
def arm():
    return build_arm(load_robot(URDF), load_actuators(TOML))


@pytest.fixture(scope="module")
def q(arm):
    rng = np.random.default_rng(7)
    return rng.uniform(arm.lower, arm.upper, size=(1000, 2))


def _jacobian(q):
    """Closed-form x-z Jacobian of a planar 2R arm whose joints turn about +y."""
    q1, q12 = q[:, 0], q[:, 0] + q[:, 1]
    return np.stack(
        [
            np.stack([-L1 * np.sin(q1) - L2 * np.sin(q12), -L2 * np.sin(q12)], axis=-1),
            np.stack([-L1 * np.cos(q1) - L2 * np.cos(q12), -L2 * np.cos(q12)], axis=-1),
        ],
        axis=1,
    )


def test_jacobian_equals_closed_form(arm, q):
    # 1e-12 m/rad: both are a few flops from the same sines and cosines.
    np.testing.assert_allclose(evaluate(arm, q, XZ).J, _jacobian(q), rtol=0, atol=1e-12)


def test_mve_measures_equal_closed_form(arm, q):
    m = ellipsoid_measures(evaluate(arm, q, XZ).J)
    det = L1 * L2 * np.abs(np.sin(q[:, 1]))  # |det J| of a planar 2R arm
    frob = L1**2 + 2 * L2**2 + 2 * L1 * L2 * np.cos(q[:, 1])  # sigma_1^2 + sigma_2^2
    root = np.sqrt(frob**2 - 4 * det**2)
    s1, s2 = np.sqrt((frob + root) / 2), np.sqrt((frob - root) / 2)
    # 1e-12: relative round-off of a 2x2 SVD and of the closed form, both O(10 eps) here
    # (the joint limits keep sin q2 >= sin 0.2, so the arm is far from singular).
    np.testing.assert_allclose(m.yoshikawa, np.pi * det, rtol=1e-12)
    np.testing.assert_allclose(m.isotropy, s2 / s1, rtol=1e-12)
    np.testing.assert_allclose(m.condition, s1 / s2, rtol=1e-12)


def _pin_angle(x, z):
    """Angle b of a point d (cos b, 0, -sin b) in the x-z plane (rotation about +y)."""
    return np.arctan2(-z, x)


@pytest.mark.parametrize(
    ("i", "joint_origin", "base", "rod"),
    [
        (0, (0.0, 0.0), (-0.10, -0.20), (0.20, -0.03)),  # shoulder: base_link -> upper_arm
        (1, (0.5, 0.0), (0.15, 0.05), (-0.06, 0.0)),  # elbow: upper_arm -> forearm
    ],
)
def test_cylinder_moment_arms_equal_law_of_cosines(arm, q, i, joint_origin, base, rod):
    # Law of cosines from the TOML's pin points (x, z), the joint at joint_origin in the parent.
    px, pz = base[0] - joint_origin[0], base[1] - joint_origin[1]
    a1, b1 = np.hypot(px, pz), _pin_angle(px, pz)
    a2, b2 = np.hypot(*rod), _pin_angle(*rod)
    angle = b2 + q[:, i] - b1
    L = np.sqrt(a1**2 + a2**2 - 2 * a1 * a2 * np.cos(angle))
    dL = a1 * a2 * np.sin(angle) / L
    kin = evaluate(arm, q)
    # 1e-12 m: sums of a few products of O(1) numbers.
    np.testing.assert_allclose(kin.L[:, i], L, rtol=0, atol=1e-12)
    np.testing.assert_allclose(kin.D[:, i, i], dL, rtol=0, atol=1e-12)
    np.testing.assert_allclose(kin.D[:, i, 1 - i], 0.0, atol=1e-12)


def _documented_command() -> list[str]:
    text = (ROOT / "docs" / "own_arm.md").read_text()
    (cmd,) = re.findall(r"^hydromanip run .*$", text, flags=re.MULTILINE)
    return shlex.split(cmd)[1:]


def test_documented_example_runs_end_to_end(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    argv = [*_documented_command(), "--no-viewer", "--quiet", "--out", str(tmp_path)]
    assert main(argv) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["feasibility"]["feasible"]
    assert summary["config"]["task_axes"] == "xz"
    e = summary["energy_per_lap_J"]
    # Closed lap, conservative gravity: net mechanical work ~ 0 (1e-4 of the absolute work).
    assert abs(e["mechanical"]) < 1e-4 * e["mechanical_absolute"]
    assert e["pump"] > e["hydraulic"] > 0
    header = (tmp_path / "timeseries.csv").read_text().split("\n", 1)[0].split(",")
    assert {"L1", "L2", "F1", "F2", "pA2", "mpe_isotropy"} <= set(header)
    assert "q3" not in header


def test_actuators_file_beside_the_robot_file_is_the_default():
    from hydromanip.model.actuators import load_actuators as load
    from hydromanip.model.robot import DEFAULT_ACTUATORS, DEFAULT_ROBOT, default_actuators

    assert default_actuators(URDF) == TOML
    assert default_actuators(None) == default_actuators(DEFAULT_ROBOT) == DEFAULT_ACTUATORS
    assert default_actuators("ur5") is None
    paper = load(DEFAULT_ACTUATORS)  # docs/physics.md §4.1: the default circle
    assert paper.task_center == (0.8, 0.0, 0.0) and paper.task_radius == 0.08
    assert load(TOML).task_center is None
