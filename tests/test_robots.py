"""Other arms end to end, through exactly the code path of the paper's arm."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hydromanip.cli import main
from hydromanip.io.timeseries import read_timeseries
from hydromanip.viz.scene import SceneData

# (robot, extra options): a 6-DOF arm with a redundant position task, a 7-DOF arm with a
# gripper (finger joints off the end effector's chain are locked), a 6D task with a length
# scale, and a planar 2-DOF arm tracked in its plane.
CASES = [
    ("ur5", []),
    ("ur5", ["--task-axes", "xyzrxryrz", "--length-scale", "0.5"]),
    ("panda", []),
    ("asr_twodof", ["--task-axes", "xy"]),
]


def _no_constants(name):
    raise AssertionError(f"summary.json holds {name}")


@pytest.mark.parametrize(("robot", "extra"), CASES, ids=["ur5", "ur5-6d", "panda", "asr_twodof"])
def test_example_robot_runs_end_to_end(tmp_path, robot, extra):
    # 1 lap at 100 Hz keeps the test short; the code path is the default run's.
    argv = ["--robot", robot, *extra, "--laps", "1", "--rate", "100", "--out", str(tmp_path)]
    assert main(["run", *argv, "--no-viewer", "--quiet"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text(), parse_constant=_no_constants)
    assert summary["config"]["placement"]["candidates_tried"] >= 1
    assert isinstance(summary["feasibility"]["feasible"], bool)
    assert summary["max_tracking_error_m"] < 1e-6  # RK4 at 10 ms, well inside the workspace
    cols = read_timeseries(tmp_path / "timeseries.csv")
    for prefix in ("mve", "mfe", "mpe", "mpe_nl"):
        for measure in ("yoshikawa", "condition", "isotropy", "eccentricity"):
            assert np.isfinite(cols[f"{prefix}_{measure}"]).all()
    e = summary["energy_per_lap_J"]
    # A closed path with a periodic joint motion: net mechanical work ~ 0 against |work|.
    assert abs(e["mechanical"]) < 1e-4 * e["mechanical_absolute"]
    assert (tmp_path / "figures" / "measures.png").is_file()
    # The viewer's scene is written too (the standalone page needs no server).
    page = (tmp_path / "ellipsoids.html").read_text()
    assert "hydromanip_ready" in page
    scene = SceneData.load(tmp_path)
    assert scene.q.shape[0] == len(cols["t"]) and np.isfinite(scene.J).all()
