"""Write the synthetic example joint log ``examples/hydraulic_arm_3dof_log.csv`` and the figure
``docs/images/measured_pressures.png`` that the command of README "Your own paths and logs"
draws from it.

The log is NOT a measurement: it is one lap of the model's own run along the default circle,
sampled at 100 Hz, with seeded Gaussian noise added (0.05 mrad on the joint angles, 0.05 MPa
on the chamber pressures) and a 0.1 MPa offset on the rod side of actuator 2, as a sensor
might have.

    python scripts/make_example_log.py [--seed N]
"""

from __future__ import annotations

import argparse
import csv
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
LOG = ROOT / "examples" / "hydraulic_arm_3dof_log.csv"
FIGURE = ROOT / "docs" / "images" / "measured_pressures.png"
#: Log rate [Hz], noise of q [rad] and of the pressures [Pa], the offset of pB of joint2 [Pa].
RATE, Q_NOISE, P_NOISE, OFFSET = 100.0, 5e-5, 5e4, 1e5


def write_log(path: Path, seed: int) -> None:
    """The synthetic log (see the module docstring) into ``path``."""
    import hydromanip as hm
    from hydromanip.physics.trajectory import Circle

    arm = hm.build_arm(hm.load_robot(), hm.load_actuators(hm.DEFAULT_ACTUATORS))
    result = hm.analyse_circle(arm, Circle(laps=1, rate=RATE))
    rng = np.random.default_rng(seed)
    joints = [a.joint for a in arm.actuators]
    t, n = result.traj.t, len(result.traj.t)
    cols = {"t": t}
    for i, j in enumerate(joints):
        cols[j] = result.traj.q[:, i] + rng.normal(0.0, Q_NOISE, n)
    for i, j in enumerate(joints):
        cols[f"pA_{j}"] = result.hyd.pA[:, i] + rng.normal(0.0, P_NOISE, n)
        offset = OFFSET if j == "joint2" else 0.0
        cols[f"pB_{j}"] = result.hyd.pB[:, i] + offset + rng.normal(0.0, P_NOISE, n)
    with open(path, "w", newline="", encoding="utf-8") as fh:
        fh.write(
            "# SYNTHETIC joint log, not a measurement: written by scripts/make_example_log.py "
            f"(seed {seed}) from the model's run of the default circle, one lap at {RATE:g} Hz, "
            "with seeded noise and a 0.1 MPa offset on pB_joint2; t [s], q [rad], p [Pa]\n"
        )
        w = csv.writer(fh)
        w.writerow(cols)
        for k in range(n):
            w.writerow([f"{cols[c][k]:.9g}" for c in cols])


def main() -> int:
    """Write the log, run ``hydromanip run --joint-trajectory`` on it and keep its figure."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=14, help="noise seed (default 14)")
    args = parser.parse_args()
    write_log(LOG, args.seed)
    from hydromanip.cli import main as cli

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "log"
        code = cli(
            ["run", "--joint-trajectory", str(LOG), "--no-viewer", "--quiet", "--out", str(out)]
        )
        if code:
            return code
        shutil.copyfile(out / "figures" / "measured_pressures.png", FIGURE)
    print(f"wrote {LOG.relative_to(ROOT)} and {FIGURE.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
