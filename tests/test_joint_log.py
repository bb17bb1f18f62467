"""Joint logs (io/joint_log.py, physics/joint_motion.py): a log of a circle run's own motion
gives that run's power back; measured pressures beside the model; bad logs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hydromanip.cli import main
from hydromanip.io.joint_log import read_joint_log
from hydromanip.model.actuators import load_actuators
from hydromanip.model.arm import build_arm
from hydromanip.model.robot import DEFAULT_ACTUATORS, load_robot
from hydromanip.physics.joint_motion import JointLog, differentiate, sg_window
from hydromanip.studies.measured import pressure_comparison
from hydromanip.studies.pipeline import analyse_circle, analyse_joint_log
from hydromanip.studies.summary import summarise

JOINTS = ("joint1", "joint2", "joint3")


@pytest.fixture(scope="module")
def arm():
    return build_arm(load_robot(), load_actuators(DEFAULT_ACTUATORS))


@pytest.fixture(scope="module")
def circle_run(arm):
    return analyse_circle(arm)  # the default circle: 2 laps at 500 Hz


def write_log(path, cols: dict[str, np.ndarray], scale: float = 1.0):
    """A CSV of ``cols`` (full precision: repr), the joint columns times ``scale``."""
    names = list(cols)
    lines = [",".join(names)]
    for k in range(len(cols["t"])):
        lines.append(
            ",".join(repr(float(cols[c][k] * (scale if c != "t" else 1.0))) for c in names)
        )
    path.write_text("\n".join(lines) + "\n")
    return path


def log_of(run, rates: bool, pressures: dict | None = None) -> dict:
    """The columns of a joint log of ``run``'s own t and q (and d_, dd_ if ``rates``)."""
    tr = run.traj
    cols = {"t": tr.t} | {j: tr.q[:, i] for i, j in enumerate(JOINTS)}
    if rates:
        cols |= {f"d_{j}": tr.dq[:, i] for i, j in enumerate(JOINTS)}
        cols |= {f"dd_{j}": tr.ddq[:, i] for i, j in enumerate(JOINTS)}
    return cols | (pressures or {})


def test_log_with_rates_reproduces_the_circle_runs_pump_power(arm, circle_run, tmp_path):
    """The same q, dq, ddq (through a CSV written at full precision) give the same powers at
    every sample (1e-9 of the maximum asked; round-off ~1e-15)."""
    log = read_joint_log(write_log(tmp_path / "l.csv", log_of(circle_run, True)), arm)
    result = analyse_joint_log(arm, log)
    P, P0 = result.columns()["P_pump"], circle_run.columns()["P_pump"]
    np.testing.assert_allclose(P, P0, rtol=0, atol=1e-9 * P0.max())
    np.testing.assert_allclose(result.traj.x_ref, circle_run.kin.x, rtol=0, atol=1e-15)


def test_log_energy_is_the_circles_to_the_trapezoidal_rule(arm, circle_run):
    """The log covers [0, T - dt] of the circle's two laps; its trapezoidal total misses the
    last interval: E_log + dt (P_0 + P_N-1) / 2 = E_circle (the circle's sum over whole laps),
    to round-off with the rate columns; from q alone, |E_log - E_circle| <= dt max P, the order
    of that one interval."""
    tr, dt = circle_run.traj, 1 / 500
    P0 = circle_run.columns()["P_pump"]
    e_circle = summarise(circle_run, {})["energy_total_J"]["pump"]
    given = analyse_joint_log(arm, JointLog(t=tr.t, q=tr.q, dq=tr.dq, ddq=tr.ddq))
    s = summarise(given, {})
    assert "energy_per_lap_J" not in s and e_circle == pytest.approx(2 * 5328.8185, rel=1e-6)
    closing = dt * (P0[0] + P0[-1]) / 2
    assert s["energy_total_J"]["pump"] + closing == pytest.approx(e_circle, rel=1e-12)
    alone = summarise(analyse_joint_log(arm, JointLog(t=tr.t, q=tr.q)), {})
    assert abs(alone["energy_total_J"]["pump"] - e_circle) <= dt * P0.max()


def test_log_of_q_alone_at_500_hz_reproduces_the_pump_power(arm, circle_run):
    """Savitzky-Golay (degree 3, 51 samples at 500 Hz): pump power = p_s A_in |D dq| within
    1e-3 of its maximum at every sample, the edges (polynomial fits) included."""
    tr = circle_run.traj
    result = analyse_joint_log(arm, JointLog(t=tr.t, q=tr.q))
    P, P0 = result.columns()["P_pump"], circle_run.columns()["P_pump"]
    assert sg_window(500.0) == 51 and result.path.window == 51
    np.testing.assert_allclose(P, P0, rtol=0, atol=1e-3 * P0.max())


def test_savitzky_golay_derivatives_of_a_cubic_are_exact():
    """Degree 3: the fit reproduces a cubic, so its derivatives are exact everywhere, edges
    included (round-off relative to the ~1e3 values: 1e-9)."""
    t = np.arange(200) / 100.0
    q = (2 * t**3 - t**2 + 0.5 * t)[:, None]
    dq, ddq, w = differentiate(q, 100.0)
    assert w == 11
    np.testing.assert_allclose(dq[:, 0], 6 * t**2 - 2 * t + 0.5, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ddq[:, 0], 12 * t - 2, rtol=0, atol=1e-9)


def test_irregular_log_is_resampled_at_its_median_rate(arm, circle_run):
    """Every second sample of the circle run, every third of those one sample (2 ms) late:
    intervals of 2, 4 and 6 ms, median 4 ms. Resampled by a cubic spline onto a uniform
    250 Hz grid, q equals the circle run's q at those times to the spline's accuracy
    (~h^4 max|q| / 384 with h <= 6 ms, |q| < 10 rad/s^4: < 4e-11 rad; 1e-8 allowed)."""
    tr = circle_run.traj
    idx = np.arange(0, len(tr.t), 2)
    idx[1::3] += 1
    log = JointLog(t=tr.t[idx], q=tr.q[idx], dq=tr.dq[idx], ddq=tr.ddq[idx])
    result = analyse_joint_log(arm, log)
    timing = result.path
    assert timing.resampled and timing.rate == pytest.approx(250.0, rel=1e-12)
    grid = np.round(result.traj.t * 500).astype(int)
    np.testing.assert_allclose(result.traj.t * 500, grid, rtol=0, atol=1e-9)
    np.testing.assert_allclose(result.traj.q, tr.q[grid], rtol=0, atol=1e-8)


def test_rate_option_resamples_a_uniform_log(arm, circle_run):
    tr = circle_run.traj
    result = analyse_joint_log(arm, JointLog(t=tr.t, q=tr.q, dq=tr.dq, ddq=tr.ddq), rate=100.0)
    assert result.path.resampled and result.path.log_rate == pytest.approx(500.0)
    np.testing.assert_allclose(result.traj.q, tr.q[::5][: len(result.traj.t)], rtol=0, atol=1e-8)


def test_degrees_give_the_same_motion_as_radians(arm, circle_run, tmp_path):
    cols = log_of(circle_run, True)
    rad = read_joint_log(write_log(tmp_path / "r.csv", cols), arm)
    deg = read_joint_log(write_log(tmp_path / "d.csv", cols, 180 / np.pi), arm, units="deg")
    for a, b in ((rad.q, deg.q), (rad.dq, deg.dq), (rad.ddq, deg.ddq)):
        np.testing.assert_allclose(b, a, rtol=1e-14, atol=1e-15)


def test_measured_pressures_equal_to_the_model_give_zero_and_an_offset_that_offset(arm, circle_run):
    """The model's own pressures give zero differences and the model's inlet hydraulic energy;
    an offset c on both chambers of actuator 2 gives RMS = max = mean = -c (model minus
    measurement) and the hydraulic energy plus c times the inlet volume, c sum Q dt."""
    tr, hyd, c = circle_run.traj, circle_run.hyd, 2.5e5
    own = {f"p{s}_{j}": getattr(hyd, f"p{s}")[:, i] for s in "AB" for i, j in enumerate(JOINTS)}
    log = JointLog(
        t=tr.t,
        q=tr.q,
        dq=tr.dq,
        ddq=tr.ddq,
        pA={j: own[f"pA_{j}"] for j in JOINTS},
        pB={j: own[f"pB_{j}"] for j in JOINTS},
    )
    rows = pressure_comparison(analyse_joint_log(arm, log))
    assert [r["joint"] for r in rows] == list(JOINTS)
    for r in rows:
        for key in ("rms_diff_Pa", "max_abs_diff_Pa", "mean_diff_Pa"):
            assert r[f"pA_{key}"] == 0.0 and r[f"pB_{key}"] == 0.0
        assert r["hydraulic_energy_measured_J"] == r["hydraulic_energy_model_J"]
    shifted = JointLog(
        t=tr.t,
        q=tr.q,
        dq=tr.dq,
        ddq=tr.ddq,
        pA={"joint2": own["pA_joint2"] + c},
        pB={"joint2": own["pB_joint2"] + c},
    )
    result = analyse_joint_log(arm, shifted)
    (r,) = pressure_comparison(result)
    for side in ("pA", "pB"):
        assert r[f"{side}_rms_diff_Pa"] == pytest.approx(c, rel=1e-9)
        assert r[f"{side}_max_abs_diff_Pa"] == pytest.approx(c, rel=1e-9)
        assert r[f"{side}_mean_diff_Pa"] == pytest.approx(-c, rel=1e-9)
    volume = np.trapezoid(result.hyd.Q[:, 1], dx=1 / 500)
    assert r["hydraulic_energy_measured_J"] == pytest.approx(
        r["hydraulic_energy_model_J"] + c * volume, rel=1e-12
    )


def test_example_log_runs_every_output(tmp_path, capsys):
    """The README's command on the synthetic example log: every file of a run, the measured
    pressure figure and the summary's log section."""
    out = tmp_path / "log"
    code = main(
        [
            "run",
            "--joint-trajectory",
            "examples/hydraulic_arm_3dof_log.csv",
            "--no-viewer",
            "--quiet",
            "--out",
            str(out),
        ]
    )
    assert code == 0, capsys.readouterr().err
    for name in (
        "timeseries.csv",
        "summary.json",
        "ellipsoids.html",
        "scene.npz",
        "figures/measured_pressures.png",
        "figures/power.png",
    ):
        assert (out / name).is_file(), name
    s = json.loads((out / "summary.json").read_text())
    assert "energy_per_lap_J" not in s and s["energy_total_J"]["pump"] > 0
    assert s["joint_log"]["differentiation"].startswith("Savitzky-Golay, degree 3, window 11")
    rows = {r["joint"]: r for r in s["measured_pressures"]}
    # the script's 0.1 MPa offset on pB_joint2 under 0.05 MPa noise: the mean shows it
    assert rows["joint2"]["pB_mean_diff_Pa"] == pytest.approx(-1e5, abs=2e4)


GOOD = "t,joint1,joint2,joint3\n" + "".join(f"{k / 10},0,-0.4,1.2\n" for k in range(60))


@pytest.mark.parametrize(
    ("text", "fragments"),
    [
        (GOOD.replace("\n0.3,", "\n0.2,", 1), ["row 5, column t: 0.2 s repeats"]),
        (GOOD.replace("\n0.3,", "\n0.1,", 1), ["row 5, column t: 0.1 s is below"]),
        (GOOD.replace("0.5,0,-0.4", "0.5,nan,-0.4"), ["row 7, column joint1: 'nan' is not"]),
        (GOOD.replace("0.5,0,-0.4", "0.5,x,-0.4"), ["row 7, column joint1: 'x' is not a finite"]),
        (
            GOOD.replace("joint3", "elbow"),
            ["column 'elbow' names no joint", "joint1, joint2, joint3"],
        ),
        (GOOD.replace(",joint3", ",pA_joint3"), ["no column for joint 'joint3'", "joint1, joint2"]),
        ("t,joint1,joint2,joint3\n0,0,-0.4,1.2\n0.1,0,-0.4,1.2\n", ["2 rows", "needs at least 7"]),
        (
            GOOD.replace("joint3\n", "joint3,d_joint1\n").replace("1.2\n", "1.2,0\n"),
            ["column d_joint2 is missing"],
        ),
    ],
)
def test_bad_joint_log_is_one_line_naming_row_and_column(text, fragments, tmp_path, capsys):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    code = main(
        [
            "run",
            "--joint-trajectory",
            str(path),
            "--no-viewer",
            "--quiet",
            "--out",
            str(tmp_path / "o"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith("hydromanip: error: ") and err.rstrip().endswith(
        "(options: --joint-trajectory)"
    ), err
    for f in fragments:
        assert f in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "option",
    [
        ["--radius", "0.1"],
        ["--center", "0.8", "0", "0"],
        ["--laps", "1"],
        ["--period", "2"],
        ["--normal", "0", "0", "1"],
    ],
)
def test_circle_options_and_a_log_exclude_each_other(option, tmp_path, capsys):
    path = tmp_path / "log.csv"
    path.write_text(GOOD)
    code = main(
        [
            "run",
            "--joint-trajectory",
            str(path),
            *option,
            "--no-viewer",
            "--quiet",
            "--out",
            str(tmp_path / "o"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert f"--joint-trajectory replaces the circle: drop {option[0]}" in err


def test_path_and_joint_trajectory_exclude_each_other(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run", "--path", "a.csv", "--joint-trajectory", "b.csv"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.count("\n") == 1 and "not allowed with" in err


@pytest.mark.parametrize("rate", [[], ["--rate", "400"]])
def test_a_one_row_log_is_one_line_and_exit_2(tmp_path, capsys, rate):
    """Before the work budget looks at the log's rate: one row has no step to take it from."""
    log = tmp_path / "one.csv"
    log.write_text("t,joint1,joint2,joint3\n0,0.1,0.2,0.3\n")
    argv = ["run", "--no-viewer", "--quiet", "--joint-trajectory", str(log), *rate]
    code = main([*argv, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "at least 2 rows, got 1" in err[0], err
    assert not (tmp_path / "o").exists()
