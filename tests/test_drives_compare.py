"""``[circuit] kind`` and the electric motors in the actuators TOML (one-line errors for bad
values), ``with_drive``, and ``hydromanip compare``: its table, compare.json and figure, the
numbers it prints against the summaries of single runs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hydromanip.cli import main
from hydromanip.errors import ConfigError, UnknownKeyError
from hydromanip.model.actuators import CIRCUIT_KINDS, Circuit, load_actuators, parse_actuators
from hydromanip.model.arm import build_arm
from hydromanip.model.robot import DEFAULT_ACTUATORS, load_robot
from hydromanip.physics.drives import (
    DRIVE_KINDS,
    LOSS_KINDS,
    ConstantPressure,
    DisplacementControl,
    Electric,
    FixedPump,
    LoadSensing,
    drive_of,
    with_drive,
)
from hydromanip.physics.trajectory import Circle
from hydromanip.studies.compare import compare_drives, energy_rows, format_comparison
from hydromanip.studies.correlation import degenerate_note
from hydromanip.studies.pipeline import analyse_circle
from hydromanip.studies.summary import summarise

MOTOR = """
[[actuators]]
joint = "joint1"
kind = "electric"
gear_ratio = 100.0
torque_constant = 0.1
resistance = 0.05
gear_efficiency = 0.9
"""


@pytest.fixture(scope="module")
def arm():
    return build_arm(load_robot(), load_actuators(DEFAULT_ACTUATORS))


def test_compare_runs_every_drive_by_default():
    from hydromanip.cli.compare import DEFAULT_DRIVES

    assert DEFAULT_DRIVES.split(",") == list(CIRCUIT_KINDS)


def test_circuit_kind_selects_the_drive_model(arm):
    classes = (ConstantPressure, FixedPump, LoadSensing, DisplacementControl, Electric)
    assert DRIVE_KINDS == CIRCUIT_KINDS
    for kind, cls in zip(DRIVE_KINDS, classes, strict=True):
        text = f'[circuit]\nkind = "{kind}"\n'
        assert parse_actuators(text).circuit.kind == kind
        assert isinstance(drive_of(with_drive(arm, kind)), cls)
    assert isinstance(drive_of(arm), ConstantPressure)  # the default


def test_circuit_drive_keys_are_parsed_and_electric_entries_become_motors():
    text = (
        '[circuit]\nkind = "load_sensing"\nmargin = 1e6\nstandby_pressure = 3e6\n'
        "pump_efficiency = 0.9\nrecuperation = true\nregeneration = true\n" + MOTOR
    )
    config = parse_actuators(text)
    c = config.circuit
    assert (c.margin, c.standby_pressure, c.pump_efficiency) == (1e6, 3e6, 0.9)
    assert c.recuperation and c.regeneration
    assert config.actuators == ()
    (m,) = c.motors
    assert (m.joint, m.gear_ratio, m.torque_constant, m.resistance, m.gear_efficiency) == (
        "joint1",
        100.0,
        0.1,
        0.05,
        0.9,
    )


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('kind = "load_sensin"', "kind 'load_sensin' is not one of: constant_pressure"),
        ("kind = 3", "kind 3 is not one of"),
        ("margn = 1e6", "unknown key 'margn' (did you mean 'margin'?)"),
        ("margin = -1.0", "margin must be >= 0 Pa, got -1.0"),
        ('margin = "1e6"', "margin must be a number"),
        ("pump_efficiency = 0.0", "pump_efficiency must be > 0, got 0.0"),
        ("pump_efficiency = 1.2", "pump_efficiency must be in (0, 1], got 1.2"),
        ("recuperation = 1", "recuperation must be true or false, got 1"),
        (
            'kind = "load_sensing"\nstandby_pressure = 8e6',
            "standby_pressure (8000000.0 Pa) must be above tank_pressure",
        ),
    ],
)
def test_bad_circuit_drive_values_are_one_line_errors(text, message):
    with pytest.raises(ConfigError) as exc:
        parse_actuators(f"[circuit]\n{text}\n", "arm.toml")
    assert message in str(exc.value) and "\n" not in str(exc.value)
    assert str(exc.value).startswith("arm.toml [circuit]: ")


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("gear_ratio = 100.0", "gear_ratio = 0.0", "gear_ratio must be > 0, got 0.0"),
        ("torque_constant = 0.1", "torque_constant = -0.1", "torque_constant must be > 0"),
        ("resistance = 0.05", "resistance = -0.05", "resistance must be >= 0 ohm, got -0.05"),
        ("gear_efficiency = 0.9", "gear_efficiency = 1.5", "gear_efficiency must be in (0, 1]"),
        ("gear_efficiency = 0.9", "", "missing key 'gear_efficiency'"),
        ("gear_ratio = 100.0", "gear_ratio = true", "gear_ratio must be a number, got True"),
        ("resistance = 0.05", "displacement = 1e-5", "unknown key 'displacement'"),
    ],
)
def test_bad_motor_values_are_one_line_errors(old, new, message):
    with pytest.raises(ConfigError) as exc:
        parse_actuators(MOTOR.replace(old, new), "arm.toml")
    assert message in str(exc.value) and "\n" not in str(exc.value)
    assert str(exc.value).startswith("arm.toml [[actuators]] #1: ")


def test_standby_pressure_is_checked_only_for_load_sensing(arm):
    """A low supply pressure with the default standby is a valid constant-pressure circuit; put
    on load sensing it is an error."""
    circuit = parse_actuators("[circuit]\nsupply_pressure = 1e6\n").circuit
    assert circuit.standby_pressure > circuit.supply_pressure
    with pytest.raises(ConfigError, match=r"standby_pressure .* must be above tank_pressure"):
        with_drive(arm, "load_sensing", circuit)


def test_a_joint_may_have_one_hydraulic_actuator_and_one_motor_but_not_two_motors():
    text = DEFAULT_ACTUATORS.read_text() + MOTOR
    config = parse_actuators(text)
    assert len(config.actuators) == 3 and len(config.circuit.motors) == 1
    with pytest.raises(ConfigError, match="joint 'joint1' has more than one electric motor"):
        parse_actuators(MOTOR + MOTOR)


def test_with_drive_validates_overrides_as_the_toml_does(arm):
    driven = with_drive(arm, "load_sensing", {"margin": 2e6})
    assert driven.circuit.kind == "load_sensing" and driven.circuit.margin == 2e6
    assert arm.circuit.kind == "constant_pressure"  # the arm itself is unchanged
    with pytest.raises(UnknownKeyError, match="unknown key 'marg'"):
        with_drive(arm, "load_sensing", {"marg": 2e6})
    with pytest.raises(ConfigError, match="kind 'hydrostatic' is not one of"):
        with_drive(arm, "hydrostatic")
    own = Circuit(kind="electric", margin=5e5)
    assert with_drive(arm, "load_sensing", own).circuit == Circuit(kind="load_sensing", margin=5e5)


def test_electric_drive_has_no_chamber_power_pressure(arm):
    with pytest.raises(ConfigError, match="no chamber pressure") as exc:
        analyse_circle(with_drive(arm, "electric"), Circle(laps=1, rate=50.0), "chamber")
    assert exc.value.params == ("power_pressure",)


CIRCLE = Circle(laps=1, rate=100.0)


@pytest.fixture(scope="module")
def comparison(arm):
    return compare_drives(arm, CIRCLE, [(k, None) for k in DRIVE_KINDS])


def test_compare_gives_each_drive_the_numbers_of_its_own_run(arm, comparison):
    """Each drive's row equals a separate run on the arm with that drive's circuit."""
    rows = {row["drive"]: row for row in energy_rows(comparison)}
    for run in comparison.runs:
        row = rows[run.kind]
        alone = summarise(analyse_circle(with_drive(arm, run.kind), CIRCLE), {})
        e = alone["energy_per_lap_J"]
        assert row["supply"] == e["supply"] and row["mechanical"] == e["mechanical"]
        assert row["electric"] == e["electric"]
        assert row["losses"] == {k: e["losses"][k] for k in LOSS_KINDS}
        assert run.summary["analysis"] == alone["analysis"]


def test_compare_table_prints_every_energy_and_correlation(comparison):
    text = format_comparison(comparison)
    for row in energy_rows(comparison):
        line = next(ln for ln in text.splitlines() if ln.startswith(row["drive"]))
        for key in ("electric", "supply", "mechanical"):
            assert f"{row[key]:.4g}" in line.split()
        for value in row["losses"].values():
            assert value == 0 or f"{value:.4g}" in line.split()
    for run in comparison.runs:
        for corr in run.summary["analysis"]["correlations"]:
            rho = corr["spearman"]
            assert corr["degenerate"] or f"{rho:+.3f}" in text


def test_compare_names_a_degenerate_measure_with_its_share_of_samples(arm):
    """Issue 25: a measure at one value at >= 95 % of the samples is "degenerate" with that
    share, in the words of the run's own table; the share is counted here from the column.
    On a vertical circle (joint 1 still) the electric drive's MPE measures are degenerate."""
    vertical = Circle(normal=(0.0, 1.0, 0.0), laps=1, rate=50.0)
    comparison = compare_drives(arm, vertical, [("electric", None), ("constant_pressure", None)])
    text = format_comparison(comparison)
    kinds = [run.kind for run in comparison.runs]
    seen = 0
    for run in comparison.runs:
        cols = run.result.columns()
        for corr in run.summary["analysis"]["correlations"]:
            if not corr["degenerate"]:
                continue
            x = np.asarray(cols[corr["measure"]], dtype=float)
            v = corr["degenerate_value"]  # None: NaN or an infinity (JSON holds neither)
            if v is None:
                at = max(np.isnan(x).sum(), (x == np.inf).sum(), (x == -np.inf).sum())
            else:  # round-off about the value counts as the value (1e-13 of the largest)
                finite = x[np.isfinite(x)]
                at = np.count_nonzero(np.abs(x - v) <= 1e-13 * np.max(np.abs(finite)))
            share = at / x.size
            assert share >= 0.95
            line = next(ln for ln in text.splitlines() if ln.split()[:1] == [corr["measure"]])
            cells = [c.strip() for c in line.split("  ") if c.strip()][1:]
            assert len(cells) == len(kinds), line
            cell = cells[kinds.index(run.kind)]
            assert cell == degenerate_note(corr), line
            assert cell.startswith("degenerate: "), line
            assert cell.endswith(f" at {100 * share:.1f} % of samples"), line
            seen += 1
    assert seen, "no drive of the comparison has a degenerate measure to show"
    assert "flat" not in text


def test_compare_correlations_are_spearman_of_each_measure_with_supply_power(comparison):
    from scipy.stats import spearmanr

    for run in comparison.runs:
        cols = run.result.columns()
        for corr in run.summary["analysis"]["correlations"]:
            x, y = cols[corr["measure"]], cols["P_supply"]
            ok = np.isfinite(x)
            if corr["spearman"] is None:
                continue
            assert corr["spearman"] == pytest.approx(spearmanr(x[ok], y[ok])[0], abs=1e-12)


def test_compare_command_writes_json_and_figure_and_prints_the_table(tmp_path, capsys):
    out = tmp_path / "cmp"
    code = main(["compare", "--laps", "1", "--rate", "100", "--out", str(out)])
    printed = capsys.readouterr().out
    assert code == 0
    data = json.loads((out / "compare.json").read_text())
    assert [d["drive"] for d in data["drives"]] == list(DRIVE_KINDS)
    assert (out / "compare.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for d in data["drives"]:
        e = d["energy_per_lap_J"]
        assert f"{e['electric']:.4g}" in printed
        assert sum(e["losses"].values()) == pytest.approx(e["electric"] - e["mechanical"], rel=1e-9)
    by = {d["drive"]: d for d in data["drives"]}
    kinds = ("constant_pressure", "load_sensing", "displacement_control")
    cp, ls, dc = (by[k]["energy_per_lap_J"]["supply"] for k in kinds)
    assert cp >= ls >= dc >= abs(by["constant_pressure"]["energy_per_lap_J"]["mechanical"])
    assert all(m["sized"] for m in by["electric"]["motors"])
    # the table is ranked by the electrical energy, lowest first
    order = [ln.split()[0] for ln in printed.splitlines()[2 : 2 + len(DRIVE_KINDS)]]
    energies = [by[k]["energy_per_lap_J"]["electric"] for k in order]
    assert sorted(order) == sorted(DRIVE_KINDS) and energies == sorted(energies)


def test_compare_drive_toml_takes_that_files_circuit(tmp_path, capsys):
    toml = tmp_path / "ls.toml"
    toml.write_text("[circuit]\nmargin = 7.2e6\n")  # p_LS at the relief: the pump power of CP
    out = tmp_path / "cmp"
    args = ["compare", "--laps", "1", "--rate", "50", "--out", str(out), "--quiet"]
    code = main(
        [
            *args,
            "--drives",
            "constant_pressure,load_sensing",
            "--drive-toml",
            f"load_sensing={toml}",
        ]
    )
    assert code == 0 and capsys.readouterr().out == ""
    cp, ls = json.loads((out / "compare.json").read_text())["drives"]
    assert ls["energy_per_lap_J"]["supply"] == cp["energy_per_lap_J"]["supply"]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--drives", "electric,hydrostatic"], "drive 'hydrostatic' is not one of"),
        (["--drives", "electric,electric"], "give one or more different drives"),
        (["--drive-toml", "nope"], "expected KIND=FILE"),
        (["--drives", "electric", "--drive-toml", "load_sensing=x.toml"], "expected KIND=FILE"),
    ],
)
def test_compare_bad_drive_options_exit_2_with_one_line(tmp_path, capsys, extra, message):
    out = tmp_path / "cmp"
    code = main(["compare", "--laps", "1", "--rate", "50", "--out", str(out), *extra])
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1
    assert "(options: --drive" in err
    assert not out.exists()


def test_compare_takes_a_joint_log_and_reports_each_drive_as_its_own_run(tmp_path, capsys):
    """A joint log (no IK) under two drives: totals over the run, not per lap, each equal to
    what ``hydromanip run`` reports for the same log and drive (the same pipeline: to
    round-off of the summation)."""
    log = tmp_path / "log.csv"
    t = np.arange(200) / 100.0
    q = np.column_stack([0.1 * np.sin(t), -0.5 + 0.1 * np.sin(t), 1.4 + 0.1 * np.cos(t)])
    np.savetxt(log, np.column_stack([t, q]), delimiter=",", header="t,joint1,joint2,joint3",
               comments="")  # fmt: skip
    out = tmp_path / "cmp"
    argv = ["--joint-trajectory", str(log), "--quiet"]
    assert (
        main(["compare", "--drives", "constant_pressure,electric", *argv, "--out", str(out)]) == 0
    )
    data = json.loads((out / "compare.json").read_text())
    assert all("energy_total_J" in d and "energy_per_lap_J" not in d for d in data["drives"])
    assert main(["run", *argv, "--no-viewer", "--out", str(tmp_path / "run")]) == 0
    run = json.loads((tmp_path / "run" / "summary.json").read_text())["energy_total_J"]
    assert data["drives"][0]["energy_total_J"]["supply"] == pytest.approx(run["supply"], rel=1e-12)
