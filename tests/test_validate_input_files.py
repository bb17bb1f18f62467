"""A robot or actuators path that is not a regular file of bounded size is refused with one
line, without blocking (a FIFO) or reading without end (/dev/zero)."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from hydromanip.errors import ConfigError, RobotError
from hydromanip.model._inputs import ROBOT_FILE_CAP, TOML_FILE_CAP
from hydromanip.model.actuators import load_actuators
from hydromanip.model.robot import DEFAULT_ACTUATORS, load_robot


def _fifo(tmp_path: Path, name: str) -> Path:
    path = tmp_path / name
    os.mkfifo(path)
    return path


def _sparse(tmp_path: Path, name: str, size: int) -> Path:
    path = tmp_path / name
    with open(path, "wb") as handle:
        handle.truncate(size)  # sparse: no disk space used
    return path


def _socket(tmp_path: Path, name: str) -> Path:
    path = tmp_path / name
    server = socket.socket(socket.AF_UNIX)
    server.bind(str(path))
    server.close()  # the socket file stays
    return path


#: name -> (make the path, what the message says).
ROBOT_CASES = {
    "FIFO .urdf": (lambda t: _fifo(t, "r.urdf"), "is a FIFO (named pipe), not a regular file"),
    "FIFO .xacro": (lambda t: _fifo(t, "r.xacro"), "is a FIFO (named pipe), not a regular file"),
    "/dev/zero": (lambda t: Path("/dev/zero"), "is a character device, not a regular file"),
    "directory": (lambda t: t, "is a directory, not a regular file"),
    "socket": (lambda t: _socket(t, "s.urdf"), "is a socket, not a regular file"),
    "sparse file above the cap": (
        lambda t: _sparse(t, "big.urdf", ROBOT_FILE_CAP + 1),
        "is 64 MiB, above the limit of 64 MiB",
    ),
}
TOML_CASES = {
    "FIFO": (lambda t: _fifo(t, "a.toml"), "is a FIFO (named pipe), not a regular file"),
    "/dev/zero": (lambda t: Path("/dev/zero"), "is a character device, not a regular file"),
    "directory": (lambda t: t, "is a directory, not a regular file"),
    "sparse file above the cap": (
        lambda t: _sparse(t, "big.toml", 3 * TOML_FILE_CAP),
        "is 3 MiB, above the limit of 1 MiB",
    ),
}


def _cli(*argv: str) -> subprocess.CompletedProcess:
    """``hydromanip ARGV`` in a child process, so that a hang fails the test instead of
    blocking it (timeout)."""
    code = "import sys; from hydromanip.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run(
        [sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=120
    )


@pytest.mark.parametrize("case", list(ROBOT_CASES))
def test_robot_path_that_is_not_a_bounded_regular_file_is_refused(case, tmp_path):
    make, fragment = ROBOT_CASES[case]
    path = make(tmp_path)
    with pytest.raises(RobotError, match="robot file") as info:
        load_robot(path)
    assert fragment in str(info.value) and "give a .urdf or .xacro file" in str(info.value)
    proc = _cli("urdf", "--robot", str(path))
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and fragment in proc.stderr


@pytest.mark.parametrize("case", list(TOML_CASES))
def test_actuators_path_that_is_not_a_bounded_regular_file_is_refused(case, tmp_path):
    make, fragment = TOML_CASES[case]
    path = make(tmp_path)
    with pytest.raises(ConfigError, match="actuators file") as info:
        load_actuators(path)
    assert fragment in str(info.value)
    out = tmp_path / "out"
    proc = _cli("run", "--actuators", str(path), "--out", str(out))
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and fragment in proc.stderr
    assert not out.exists()


def test_regular_files_within_the_caps_still_load(tmp_path):
    """The caps leave room: the paper's files load, and so does a copy below the TOML cap."""
    copy = tmp_path / "a.toml"
    text = DEFAULT_ACTUATORS.read_text()
    copy.write_text(text + "#" * (TOML_FILE_CAP - len(text.encode()) - 1) + "\n")
    assert copy.stat().st_size == TOML_FILE_CAP
    loaded, paper = load_actuators(copy), load_actuators(DEFAULT_ACTUATORS)
    assert (loaded.circuit, loaded.actuators) == (paper.circuit, paper.actuators)
    assert load_robot().model.nv == 3
