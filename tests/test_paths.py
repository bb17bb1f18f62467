"""Waypoint paths (physics/paths.py) followed by the one tracker: against the circle they can
sample, a straight line's closed-form inverse kinematics, and their errors."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from hydromanip.errors import ConfigError, InputError, TrajectoryError
from hydromanip.io.joint_log import read_waypoints
from hydromanip.model.actuators import load_actuators
from hydromanip.model.arm import build_arm
from hydromanip.model.robot import DEFAULT_ACTUATORS, load_robot
from hydromanip.physics.paths import Circle, WaypointPath
from hydromanip.physics.trajectory import Task, track
from hydromanip.studies.pipeline import analyse_circle
from hydromanip.studies.summary import summarise

ROOT = Path(__file__).resolve().parent.parent
URDF = ROOT / "examples" / "planar_2link.urdf"
TOML = ROOT / "examples" / "planar_2link.toml"
L1, L2 = 0.5, 0.4  # link lengths of the URDF [m]


@pytest.fixture(scope="module")
def paper_arm():
    return build_arm(load_robot(), load_actuators(DEFAULT_ACTUATORS))


@pytest.fixture(scope="module")
def planar():
    return build_arm(load_robot(URDF), load_actuators(TOML))


@pytest.fixture(scope="module")
def circle_run(paper_arm):
    return analyse_circle(paper_arm)


def _write(path, header, rows):
    path.write_text(header + "\n" + "\n".join(",".join(repr(float(v)) for v in r) for r in rows))
    return path


def _circle_waypoints(circle: Circle, k: int) -> tuple[np.ndarray, np.ndarray]:
    """k + 1 waypoints of one lap of ``circle``, the last equal to the first."""
    t = np.linspace(0.0, circle.period, k + 1)
    x = circle.reference(t)[0]
    x[-1] = x[0]
    return t, x


def test_closed_waypoint_path_of_the_default_circle_gives_its_energy_per_lap(
    paper_arm, circle_run, tmp_path
):
    """80 waypoints of the default circle: a periodic cubic spline through them is within
    ~(2 pi / 80)^4 / 384 ~ 1e-7 of the circle's radius, its speed within ~1e-5: the energy
    per lap agrees to better than the 1e-4 asked."""
    t, x = _circle_waypoints(Circle(), 80)
    path = read_waypoints(_write(tmp_path / "c.csv", "t,x,y,z", np.column_stack([t, x])))
    assert path.periodic and path.samples_per_lap == Circle().samples_per_lap
    s = summarise(analyse_circle(paper_arm, path), {})
    ref = summarise(circle_run, {})
    for key in ("pump", "hydraulic", "valve_loss"):
        want = ref["energy_per_lap_J"][key]
        assert abs(s["energy_per_lap_J"][key] - want) <= 1e-4 * want, key
    assert s["energy_total_J"]["pump"] == pytest.approx(s["energy_per_lap_J"]["pump"], rel=1e-12)


def test_periodic_spline_continues_across_the_end():
    """bc_type periodic: position, velocity and acceleration at t = period equal those at 0."""
    t, x = _circle_waypoints(Circle(), 12)
    path = WaypointPath(t=t, x=x)
    for a, b in zip(path.reference(0.0), path.reference(path.period), strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def _ik_planar(x: np.ndarray) -> np.ndarray:
    """Closed-form IK of the planar 2R arm (joints about +y, elbow q2 > 0):
    x = L1 cos q1 + L2 cos q12, z = -(L1 sin q1 + L2 sin q12)."""
    px, s = x[:, 0], -x[:, 2]
    q2 = np.arccos((px**2 + s**2 - L1**2 - L2**2) / (2 * L1 * L2))
    q1 = np.arctan2(s, px) - np.arctan2(L2 * np.sin(q2), L1 + L2 * np.cos(q2))
    return np.column_stack([q1, q2])


def test_straight_line_on_the_planar_arm_has_closed_form_joint_angles(planar):
    """Three collinear waypoints equally spaced in time: the not-a-knot spline is the line at
    constant speed (x(t) linear to round-off), and the tracked joint angles equal the
    closed-form IK of the reference at every sample to 1e-9 rad (RK4 at 2 ms: ~1e-11)."""
    a, b = np.array([0.6, 0.0, -0.3]), np.array([0.4, 0.0, -0.5])
    t = np.array([0.0, 1.0, 2.0])
    path = WaypointPath(t=t, x=np.array([a, (a + b) / 2, b]))
    assert not path.periodic and path.samples_per_lap == 1001
    traj = track(planar, path, Task("xz"))
    line = a + np.outer(traj.t / 2.0, b - a)
    np.testing.assert_allclose(traj.x_ref, line, rtol=0, atol=1e-13)
    np.testing.assert_allclose(traj.q, _ik_planar(line), rtol=0, atol=1e-9)
    assert traj.t[-1] == 2.0


def test_open_path_reports_totals_and_energy_per_metre(planar):
    a, b = np.array([0.6, 0.0, -0.3]), np.array([0.4, 0.0, -0.5])
    path = WaypointPath(
        t=np.array([0.0, 0.5, 1.5, 2.0]), x=np.array([a, a + 0.2 * (b - a), a + 0.7 * (b - a), b])
    )
    result = analyse_circle(planar, path, task=Task("xz"))
    s = summarise(result, {})
    assert "energy_per_lap_J" not in s
    P = result.columns()["P_pump"]
    dt = 1 / path.rate
    # the trapezoidal rule over the samples, both ends included
    assert s["energy_total_J"]["pump"] == pytest.approx(dt * (P.sum() - (P[0] + P[-1]) / 2), 1e-12)
    length = np.linalg.norm(b - a)  # the line, to the tracking error
    assert s["path_length_m"] == pytest.approx(length, rel=1e-9)
    assert s["energy_per_metre_J_per_m"]["pump"] == pytest.approx(
        s["energy_total_J"]["pump"] / s["path_length_m"], rel=1e-12
    )


def test_waypoint_beyond_reach_says_how_far(planar):
    """A waypoint at 1.0 m from the shoulder: the arm reaches 0.9 m, so 0.1 m too far."""
    x = np.array([[0.6, 0.0, -0.3], [1.0, 0.0, 0.0], [0.6, 0.0, -0.3]])
    with pytest.raises(TrajectoryError, match=r"the path leaves the workspace.* 0\.1000 m outside"):
        track(planar, WaypointPath(t=np.array([0.0, 1.0, 2.0]), x=x), Task("xz"))


def test_path_through_a_singular_pose_is_an_error(paper_arm):
    """A line through the paper arm's vertical axis (x = y = 0, at t = 1 s exactly): there J's
    first column, d x / d q1, vanishes (R = 0, eq. 22)."""
    x = np.array([[0.1, 0.05, -0.5], [0.0, 0.0, -0.5], [-0.1, -0.05, -0.5]])
    with pytest.raises(TrajectoryError, match=r"singular pose of the arm at t = 1\.000 s"):
        track(paper_arm, WaypointPath(t=np.array([0.0, 1.0, 2.0]), x=x))


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("t,x,y,z\n0,0.8,0,0\n1,0.8,0.1,0\n1,0.8,0.2,0\n", "row 4, column t: 1 s repeats"),
        ("t,x,y,z\n0,0.8,0,0\n2,0.8,0.1,0\n1,0.8,0.2,0\n", "row 4, column t: 1 s is below"),
        ("t,x,y,z\n0,0.8,0,0\n1,nan,0.1,0\n2,0.8,0.2,0\n", "row 3, column x: 'nan' is not"),
        ("t,x,y,z\n0,0.8,0,0\n1,0.8,abc,0\n", "row 3, column y: 'abc' is not a finite number"),
        ("t,x,y\n0,0.8,0\n1,0.8,0.1\n", "no column z"),
        ("t,x,y,z,w\n0,0.8,0,0,1\n1,0.8,0.1,0,1\n", "unknown column 'w'"),
        ("t,x,y,z\n0,0.8,0,0\n", "a path needs at least 2 waypoints"),
        ("t,x,y,z,qx,qy,qz\n0,0.8,0,0,0,0,0\n1,0.8,0.1,0,0,0,0\n", "no column qw"),
        ("t,x,y,z,qx,qy,qz,qw\n0,0.8,0,0,0,0,0,2\n1,0.8,0.1,0,0,0,0,1\n", "norm 2, not 1"),
        (
            "t,x,y,z,qx,qy,qz,qw\n0,0.8,0,0,0,0,0,1\n1,0.8,0.1,0,0,0,0,1\n2,0.8,0,0,0,0,1,0\n",
            "must end in its first orientation",
        ),
    ],
)
def test_bad_waypoint_file_names_the_row_and_column(text, fragment, tmp_path):
    path = tmp_path / "w.csv"
    path.write_text(text)
    with pytest.raises(InputError) as exc:
        read_waypoints(path)
    assert fragment in str(exc.value) and "\n" not in str(exc.value)
    assert exc.value.params == ("path",)


def test_run_with_a_path_writes_every_output(tmp_path, capsys):
    """``hydromanip run --path``: x_ref in timeseries.csv is the spline at the samples (the
    waypoints themselves at their times), the summary per lap for the closed path."""
    from hydromanip.cli import main
    from hydromanip.io.timeseries import read_timeseries

    t, x = _circle_waypoints(Circle(), 40)
    csv = _write(tmp_path / "c.csv", "t,x,y,z", np.column_stack([t, x]))
    out = tmp_path / "o"
    code = main(
        ["run", "--path", str(csv), "--rate", "100", "--no-viewer", "--quiet", "--out", str(out)]
    )
    assert code == 0, capsys.readouterr().err
    for name in ("timeseries.csv", "summary.json", "ellipsoids.html", "figures/ee_path.png"):
        assert (out / name).is_file(), name
    ts = read_timeseries(out / "timeseries.csv")
    k = np.round(t[:-1] * 100).astype(int)  # the waypoints' samples (every 10 ms)
    np.testing.assert_allclose(
        np.column_stack([ts[c][k] for c in ("x_ref", "y_ref", "z_ref")]), x[:-1], rtol=0, atol=1e-12
    )
    s = json.loads((out / "summary.json").read_text())
    assert s["config"]["closed"] is True and "energy_per_lap_J" in s and "energy_total_J" in s


def test_waypoint_out_of_reach_on_the_command_line_is_one_line(tmp_path, capsys):
    from hydromanip.cli import main

    csv = _write(
        tmp_path / "far.csv", "t,x,y,z", [[0, 0.8, 0, 0], [1, 2.0, 0, 0], [2, 0.8, 0.1, 0]]
    )
    code = main(["run", "--path", str(csv), "--no-viewer", "--quiet", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert "the path leaves the workspace" in err and err.rstrip().endswith("(options: --path)")


def _about_z(angles: np.ndarray) -> np.ndarray:
    """Unit quaternions (qx, qy, qz, qw) of rotations by ``angles`` [rad] about z."""
    return np.column_stack(
        [np.zeros_like(angles), np.zeros_like(angles), np.sin(angles / 2), np.cos(angles / 2)]
    )


@pytest.mark.parametrize("closed", [False, True], ids=["open", "closed"])
def test_orientation_waypoints_at_a_constant_rate_give_that_rotation(closed):
    # waypoints at equal steps of time and angle about one axis: the C2 rotation spline of
    # such data is the uniform rotation itself (its rotation vectors are linear in time), so
    # R(t) = Rz(w t), omega = (0, 0, w) and alpha = 0 to round-off (~1e-15 per operation on
    # numbers of order 1: 1e-12 leaves room for the spline's solve over the padded laps)
    k, w = 9, 0.8
    t = np.linspace(0.0, 2 * np.pi / w if closed else 2.0, k)
    x = np.column_stack([0.8 + 0.05 * np.cos(w * t), 0.05 * np.sin(w * t), np.zeros(k)])
    if not closed:
        x[:, 0] += 0.01 * t  # an open path
    path = WaypointPath(t=t, x=x, quat=_about_z(w * t))
    assert path.periodic is closed
    s = np.linspace(0.0, t[-1], 101)
    R, omega, alpha = path.orientation(s)
    c, sn = np.cos(w * s), np.sin(w * s)
    expected = np.zeros((len(s), 3, 3))
    expected[:, 0, 0], expected[:, 0, 1], expected[:, 1, 0], expected[:, 1, 1] = c, -sn, sn, c
    expected[:, 2, 2] = 1.0
    np.testing.assert_allclose(R, expected, atol=1e-12)
    np.testing.assert_allclose(omega, np.tile([0.0, 0.0, w], (len(s), 1)), atol=1e-12)
    np.testing.assert_allclose(alpha, 0.0, atol=1e-12)


def test_closed_orientation_path_continues_across_the_end():
    # a closed path's rotation spline is periodic: R, omega and alpha just before the end of
    # a lap equal those at its start (to the spline's round-off and the 1e-9 s offset times
    # the rates, ~1e-9)
    k = 7
    t = np.linspace(0.0, 3.0, k)
    rng = np.random.default_rng(7)
    angles = np.append(rng.uniform(-0.5, 0.5, k - 1), 0.0)
    angles[0] = 0.0
    x = np.column_stack([0.8 + 0.05 * np.cos(t), 0.05 * np.sin(2 * t), np.zeros(k)])
    x[-1] = x[0]
    path = WaypointPath(t=t, x=x, quat=_about_z(angles))
    before, after = path.orientation([3.0 - 1e-9]), path.orientation([0.0])
    for a, b in zip(before, after, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-7)


def test_orientation_waypoints_need_orientation_rows(paper_arm):
    t = np.array([0.0, 1.0, 2.0])
    x = np.array([[0.8, 0.0, 0.0], [0.8, 0.05, 0.0], [0.8, 0.1, 0.0]])
    path = WaypointPath(t=t, x=x, quat=_about_z(np.array([0.0, 0.1, 0.2])))
    with pytest.raises(ConfigError, match="has no orientation axes"):
        track(paper_arm, path)


def test_a_six_axis_task_follows_the_orientation_waypoints():
    # ur5 (6 joints) on a closed path with a swinging tool: the forward kinematics of the
    # tracked q matches the rotation spline's R_ref and the path's x_ref at every sample to
    # the tracker's error (RK4 at 2 ms: ~1e-11; 1e-8 rad and m leave room for any LAPACK)
    pytest.importorskip("example_robot_data")
    import pinocchio as pin

    from hydromanip.model.actuators import ActuatorConfig

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the nominal actuators' warning: power is not checked
        arm = build_arm(load_robot("ur5"), ActuatorConfig())
    q_home = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.3])
    pin.framesForwardKinematics(arm.model, arm.data, q_home)
    pose = arm.data.oMf[arm.robot.ee_id]
    k, T = 9, 4.0
    t = np.linspace(0.0, T, k)
    phase = 2 * np.pi * t / T
    x = pose.translation + 0.04 * np.column_stack([np.sin(phase), 1 - np.cos(phase), 0 * t])
    x[-1] = x[0]
    swing = 0.25 * np.sin(phase)
    swing[-1] = swing[0]
    from scipy.spatial.transform import Rotation

    R_way = Rotation.from_rotvec(np.column_stack([0 * t, 0 * t, swing])) * Rotation.from_matrix(
        pose.rotation
    )
    path = WaypointPath(t=t, x=x, quat=R_way.as_quat(), rate=250.0)
    traj = track(arm, path, Task("xyzrxryrz"), q0=q_home)
    R_ref = path.orientation(traj.t)[0]
    worst_angle = worst_distance = 0.0
    for q, R, x_ref in zip(traj.q, R_ref, traj.x_ref, strict=True):
        pin.framesForwardKinematics(arm.model, arm.data, q)
        oMf = arm.data.oMf[arm.robot.ee_id]
        worst_angle = max(worst_angle, np.linalg.norm(pin.log3(R @ oMf.rotation.T)))
        worst_distance = max(worst_distance, np.linalg.norm(oMf.translation - x_ref))
    assert worst_angle < 1e-8 and worst_distance < 1e-8
