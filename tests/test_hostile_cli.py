"""Issue 16, the command line's part: outputs that are not regular files, absurd numbers and
the work budget, negative numbers in any notation, signals, hostile scene files, and results
checked before they reach --out. Every case starts from a file or a command a user could
produce; each ends with exit 2 (or 143/129 for a signal) and one line, nothing written."""

from __future__ import annotations

import math
import os
import random
import resource
import signal
import socket
import stat
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from hydromanip.cli import build_parser, main
from hydromanip.errors import OutputError
from hydromanip.io.output import check_values, result_set, write_text
from hydromanip.physics.trajectory import Circle
from hydromanip.studies.budget import (
    BASE_BYTES,
    RESULT_BYTES_PER_SAMPLE_JOINT,
    STREAM_BYTES_PER_SAMPLE_JOINT,
    Budget,
    BudgetError,
    map_budget,
    run_budget,
)

REPO = Path(__file__).resolve().parent.parent
QUICK = ["--laps", "1", "--rate", "50", "--no-viewer", "--quiet"]


def _one_line_error(capsys, code: int, *words: str) -> str:
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("hydromanip: error: "), err
    assert "Traceback" not in err
    for word in words:
        assert word in err, err
    return err


# ---------------------------------------------------------------------------------------------
# Outputs only replace regular files


def _targets(tmp_path: Path) -> dict[str, Path]:
    """Non-regular files a user may name: a FIFO, a socket, links to them and a dangling link;
    a character device (/dev/null's numbers) when running as root."""
    made = {}
    os.mkfifo(tmp_path / "fifo")
    made["FIFO"] = tmp_path / "fifo"
    sock = socket.socket(socket.AF_UNIX)
    sock.bind(str(tmp_path / "sock"))
    sock.close()
    made["socket"] = tmp_path / "sock"
    if os.geteuid() == 0:
        os.mknod(tmp_path / "null", stat.S_IFCHR | 0o666, os.makedev(1, 3))
        made["character device"] = tmp_path / "null"
    (tmp_path / "to_fifo").symlink_to("fifo")
    made["symbolic link to a FIFO"] = tmp_path / "to_fifo"
    (tmp_path / "dangling").symlink_to("nowhere")
    made["symbolic link that points nowhere"] = tmp_path / "dangling"
    (tmp_path / "regular").write_text("kept\n")
    (tmp_path / "to_regular").symlink_to("regular")
    made["symbolic link to a regular file"] = tmp_path / "to_regular"
    made["directory"] = tmp_path / "folder"
    made["directory"].mkdir()
    return made


def _snapshot(path: Path):
    st = os.lstat(path)
    return st.st_mode, st.st_ino, os.readlink(path) if stat.S_ISLNK(st.st_mode) else None


def test_urdf_output_onto_a_device_fifo_socket_or_link_is_refused_untouched(tmp_path, capsys):
    targets = _targets(tmp_path)
    assert len(targets) >= 6
    for kind, target in targets.items():
        before = _snapshot(target)
        code = main(["urdf", "-o", str(target)])
        _one_line_error(capsys, code, f"is a {kind}")
        assert _snapshot(target) == before  # not replaced by a regular file
    assert (tmp_path / "regular").read_text() == "kept\n"
    # and nothing else was left beside them (no temporary file)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [*(t.name for t in targets.values()), "regular"]
    )


def test_a_result_set_onto_a_fifo_or_link_in_out_is_refused_before_anything_changes(tmp_path):
    out = tmp_path / "out"
    with result_set(out, "run") as stage:
        (stage / "a.txt").write_text("old a\n")
        (stage / "b.txt").write_text("old b\n")
    os.unlink(out / "b.txt")
    os.mkfifo(out / "b.txt")
    (tmp_path / "elsewhere").mkdir()
    (out / "figures").symlink_to(tmp_path / "elsewhere")
    for names in (["a.txt", "b.txt"], ["a.txt", "figures/x.png"]):
        refused = pytest.raises(OutputError, match=r"not a regular file|not a directory")
        with refused as info, result_set(out, "run") as stage:
            for name in names:
                (stage / name).parent.mkdir(exist_ok=True)
                (stage / name).write_text("new\n")
        assert "\n" not in str(info.value)
        assert (out / "a.txt").read_text() == "old a\n"  # nothing was moved in
        assert stat.S_ISFIFO(os.lstat(out / "b.txt").st_mode)
        assert list((tmp_path / "elsewhere").iterdir()) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["elsewhere", "out"]  # no staging


def test_write_text_replaces_a_regular_file(tmp_path):
    target = tmp_path / "x.urdf"
    target.write_text("old")
    write_text(target, "new")
    assert target.read_text() == "new"


def test_out_naming_a_fifo_is_refused_with_its_kind(tmp_path, capsys):
    os.mkfifo(tmp_path / "out")
    code = main(["run", *QUICK, "--out", str(tmp_path / "out")])
    _one_line_error(capsys, code, "is a FIFO (named pipe), not a directory")


# ---------------------------------------------------------------------------------------------
# Numbers at the edge, the budget


@pytest.mark.parametrize(
    "argv, option",
    [
        (["run", "--period", "1e308"], "--period"),
        (["run", "--radius", "1e308"], "--radius"),
        (["run", "--payload", "1e308"], "--payload"),
        (["run", "--rate", "1e9"], "--rate"),
        (["run", "--laps", "100000000"], "--laps"),
        (["run", "--center", "0.8", "0", "-1e308"], "--center"),
        (["run", "--trail", "1000000000"], "--trail"),
        (["run", "--length-scale", "1e300"], "--length-scale"),
        (["view", "--trail", str(10**400)], "--trail"),
        (["map", "--n", str(10**30)], "--n"),
        (["map", "--y", "1e300"], "--y"),
        (["optimize", "--grid", "100000000"], "--grid"),
        (["optimize", "--search-rate", "1e300"], "--search-rate"),
        (["optimize", "--box", "0", "1", "0", "0", "0", "1e300"], "--box"),
        (["run", "--max-memory", "-1"], "--max-memory"),
    ],
)
def test_absurd_numbers_are_refused_before_any_work(argv, option, tmp_path, capsys):
    start = time.perf_counter()
    where = [str(tmp_path / "o")] if argv[0] == "view" else ["--out", str(tmp_path / "o")]
    code = main([*argv, *where])
    _one_line_error(capsys, code, "must be a", f"(options: {option})")
    assert time.perf_counter() - start < 2.0  # refused at the edge, before the robot loads
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "argv, options",
    [
        (["run", "--rate", "10000000"], "--rate, --period, --laps, --max-memory"),
        (["run", "--trail", "1000000"], "--rate, --period, --laps, --trail, --max-memory"),
        (["map", "--n", "1000000000000"], "--n, --max-memory"),
        (["optimize", "--grid", "1000000"], "--grid"),
    ],
)
def test_work_beyond_the_memory_limit_is_refused_with_estimate_and_limit(
    argv, options, tmp_path, capsys
):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    extra = ["--no-viewer"] if argv[0] == "run" else []
    code = main([*argv, *extra, "--out", str(tmp_path / "o")])
    err = _one_line_error(capsys, code, "would need about", "above the limit of", options)
    assert " of memory and " in err
    # the work was not started: this process grew by far less than one chunk of it
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 200 * 1024
    assert not (tmp_path / "o").exists()


def test_max_memory_option_sets_the_limit(tmp_path, capsys):
    code = main(["run", *QUICK, "--max-memory", "100", "--out", str(tmp_path / "o")])
    _one_line_error(capsys, code, "above the limit of 100 MiB", "--max-memory")


def test_budget_is_linear_in_the_work_and_refuses_above_the_limit():
    small, large = run_budget(1000.0, 3), run_budget(3000.0, 3)
    assert large.bytes - small.bytes == pytest.approx(2000 * 3 * RESULT_BYTES_PER_SAMPLE_JOINT)
    assert small.bytes - BASE_BYTES == pytest.approx(1000 * 3 * RESULT_BYTES_PER_SAMPLE_JOINT)
    # in chunks: one chunk as a whole result, then the streamed cost of every sample
    day = run_budget(1e7, 3, chunk=65536.0)
    assert day.bytes - BASE_BYTES == pytest.approx(
        65536 * 3 * RESULT_BYTES_PER_SAMPLE_JOINT + 1e7 * 3 * STREAM_BYTES_PER_SAMPLE_JOINT
    )
    assert run_budget(1e300, 3).bytes > 1e300  # a float: no overflow, no wrap-around
    assert small.check(small.bytes / 2**20) is small  # the limit itself is allowed
    with pytest.raises(BudgetError) as info:
        map_budget(1e12).check(1024)
    exc = info.value
    assert isinstance(exc.budget, Budget) and exc.limit == 1024 * 2**20
    assert exc.params == ("n", "max_memory")
    assert "1,000,000,000,000 configurations" in str(exc) and "1 GiB" in str(exc)


def test_the_run_estimate_bounds_the_measured_peak_memory(tmp_path):
    """The estimate is an upper bound: a run of 24000 samples measured (the peak resident set
    of its process, and twice the largest of its children's for the two figure processes)
    stays below run_budget of it."""
    argv = ["run", "--rate", "3000", "--no-viewer", "--quiet", "--out", str(tmp_path)]
    code = (
        "import resource, sys\n"
        "from hydromanip.cli import main\n"
        f"rc = main({argv!r})\n"
        # VmHWM, not ru_maxrss: Linux carries ru_maxrss over exec from the forked parent
        "status = open('/proc/self/status').read().split('VmHWM:')[1]\n"
        "own = int(status.split()[0])\n"
        "kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss\n"
        "print(rc, own * 1024, kids * 1024)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    rc, own, kids = map(int, proc.stdout.split())
    assert rc == 0, proc.stderr
    # two figure processes, each at most the largest child's peak
    assert own + 2 * kids <= run_budget(2 * 4 * 3000.0, 3).bytes


# ---------------------------------------------------------------------------------------------
# Negative numbers, overflow-safe normals


@pytest.mark.parametrize("token", ["-1e-9", "-1E+2", "-.5e-3", "-2.", "-0"])
def test_negative_numbers_in_any_notation_are_values(token):
    args = build_parser().parse_args(["run", "--center", "0.8", "0", token])
    assert args.center == [0.8, 0.0, float(token)]
    args = build_parser().parse_args(["run", "--normal", token, "0", "1", "--radius", "0.1"])
    assert args.normal[0] == float(token) and args.radius == 0.1


def test_a_negative_number_for_an_int_option_is_a_one_line_error(capsys):
    with pytest.raises(SystemExit) as info:
        main(["run", "--laps", "-1e3"])
    err = capsys.readouterr().err
    assert info.value.code == 2 and err.count("\n") == 1
    assert "argument --laps: invalid int value: '-1e3'" in err


def test_negative_infinity_reaches_the_range_check(capsys):
    code = main(["run", "--center", "0.8", "0", "-inf"])
    _one_line_error(capsys, code, "center must be a finite number", "--center")


@pytest.mark.parametrize("scale", [1e308, 1e-320, 1.0])
def test_the_circle_basis_of_a_huge_or_tiny_normal_is_the_unit_normal(scale):
    circle = Circle(normal=(scale, scale, 0.0))
    e1, e2 = circle.basis()
    n = np.cross(e1, e2)
    eps = 4 * np.finfo(float).eps
    np.testing.assert_allclose(n, [math.sqrt(0.5), math.sqrt(0.5), 0.0], atol=eps)
    assert abs(e1 @ e2) < eps and abs(np.linalg.norm(e1) - 1) < eps
    x, _, _ = circle.reference(circle.times()[:16])
    dist = np.linalg.norm(x - np.asarray(circle.center), axis=1)
    np.testing.assert_allclose(dist, circle.radius, rtol=eps * 4)  # a circle, not a segment
    assert np.ptp((x - circle.center) @ n) < eps  # in the plane


def test_tilted_normal_of_a_huge_normal_is_unit():
    from hydromanip.studies.optimize import tilted_normal

    np.testing.assert_allclose(
        tilted_normal((1e308, 0.0, 1e308), 0.0, 0.0), [math.sqrt(0.5), 0.0, math.sqrt(0.5)]
    )


# ---------------------------------------------------------------------------------------------
# Nothing reaches --out unless the whole result is valid


def test_check_values_refuses_nan_anywhere_and_inf_outside_the_measures():
    t = np.arange(4.0)
    check_values({"t": t, "mve_condition": [1, np.inf, 2, 3]}, infinite=("mve_",))
    with pytest.raises(OutputError, match="column F1 holds NaN or inf at 1 of 4 samples"):
        check_values({"t": t, "F1": [0, np.inf, 0, 0]}, infinite=("mve_",))
    with pytest.raises(OutputError, match=r"mve_condition \(and 1 more columns\)"):
        check_values(
            {"mve_condition": [np.nan, 1, 2, 3], "x": [1, np.nan, 2, 3]}, infinite=("mve_",)
        )
    # NaN at every sample: a quantity the drive does not have (the electric drive's pressures)
    check_values({"t": t, "pA1": [np.nan] * 4}, infinite=("mve_",))


@pytest.fixture(scope="module")
def earlier_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("earlier") / "out"
    assert main(["run", *QUICK, "--out", str(out)]) == 0
    return out


def _contents(out: Path) -> dict[str, bytes]:
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in out.rglob("*") if p.is_file()}


def test_a_link_in_out_refuses_the_run_and_leaves_the_earlier_results(
    earlier_run, tmp_path, capsys
):
    """--out's figures folder made a link to another directory after a run: the next run is
    refused at its commit, before anything in --out or behind the link changes."""
    elsewhere = tmp_path / "elsewhere"
    figures = earlier_run / "figures"
    figures.rename(elsewhere)
    figures.symlink_to(elsewhere)
    before, behind = _contents(earlier_run), _contents(elsewhere)
    capsys.readouterr()
    try:
        code = main(["run", *QUICK, "--out", str(earlier_run)])
        _one_line_error(capsys, code, "figures is a symbolic link to a directory", "--out")
        assert _contents(earlier_run) == before and _contents(elsewhere) == behind
        assert [p.name for p in earlier_run.parent.iterdir()] == ["out"]  # no staging left
    finally:
        figures.unlink()
        elsewhere.rename(figures)


def test_check_values_finds_a_nan_in_the_summary():
    with pytest.raises(OutputError, match=r"the summary's energy\.pump\[1\] is NaN"):
        check_values({"t": [0.0]}, {"energy": {"pump": [1.0, float("nan")]}, "x": None})
    check_values({"t": [0.0]}, {"energy": {"pump": [1.0, float("inf")]}, "x": None})


# ---------------------------------------------------------------------------------------------
# A corrupt or hostile scene.npz


def _forged_npz(path: Path, shape: tuple, dtype: str = "<f8") -> None:
    """A one-member npz whose .npy header declares ``shape`` and holds 16 bytes of data."""
    header = np.lib.format.header_data_from_array_1_0(np.zeros(1))
    header["shape"], header["descr"] = shape, dtype
    with zipfile.ZipFile(path, "w") as z, z.open("t.npy", "w") as member:
        np.lib.format.write_array_header_1_0(member, header)
        member.write(b"\0" * 16)


@pytest.mark.parametrize(
    "make, words",
    [
        (lambda p, real: p.write_bytes(real[: len(real) // 2]), "cannot read"),
        (lambda p, real: p.write_bytes(b"not a zip file at all"), "cannot read"),
        (lambda p, real: _forged_npz(p, (10**12,)), "more than it holds"),
        (lambda p, real: _forged_npz(p, (2**62, 2**62)), "more than it holds"),
        (lambda p, real: _forged_npz(p, (2,), "|O"), "cannot read"),
        (lambda p, real: np.savez(p, t=np.zeros(3)), "scene format"),
    ],
    ids=["truncated", "not-zip", "forged-size", "forged-overflow", "object", "missing"],
)
def test_a_corrupt_or_hostile_scene_is_one_line(make, words, earlier_run, tmp_path, capsys):
    real = (earlier_run / "scene.npz").read_bytes()
    make(tmp_path / "scene.npz", real)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    code = main(["view", str(tmp_path), "--quiet"])
    _one_line_error(capsys, code, words, "scene.npz")
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 100 * 1024


def test_a_scene_with_a_wrong_shape_or_nan_is_one_line(earlier_run, tmp_path, capsys):
    with np.load(earlier_run / "scene.npz") as z:
        arrays = {k: z[k] for k in z.files}
    for name, value, words in (
        ("K_L", arrays["K_L"][:, :2], "has shape"),
        ("q", np.full_like(arrays["q"], np.nan), "NaN or inf"),
        ("t", np.array(["a", "b"]), "not 1 of numbers"),
    ):
        np.savez(tmp_path / "scene.npz", **(arrays | {name: value}))
        code = main(["view", str(tmp_path), "--quiet"])
        _one_line_error(capsys, code, words)


# ---------------------------------------------------------------------------------------------
# Signals


def _group(pgid: int) -> list[str]:
    found = []
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            fields = p.joinpath("stat").read_text().rsplit(") ", 1)[1].split()
        except (OSError, IndexError):
            continue
        if int(fields[2]) == pgid:
            found.append(p.name)
    return found


_MAIN = "import sys; from hydromanip.cli import main; sys.exit(main())"


def _run_and_signal(argv, delay: float, sig: int, cwd: Path, env=None):
    proc = subprocess.Popen(
        [sys.executable, "-c", _MAIN, *argv],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own group: its children are found by the group id
        env=env,
    )
    time.sleep(delay)
    proc.send_signal(sig)
    _, stderr = proc.communicate(timeout=120)
    deadline = time.monotonic() + 5
    while _group(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.05)  # a child the kernel is still reaping
    return proc.returncode, stderr, _group(proc.pid)


def test_sigterm_at_random_moments_of_a_run_exits_143_and_leaves_nothing(tmp_path):
    rng = random.Random(16)
    codes = []
    for k in range(4):
        out = tmp_path / f"out{k}"
        delay = rng.uniform(0.3, 4.0)
        code, stderr, left = _run_and_signal(
            ["run", "--laps", "1", "--rate", "200", "--no-viewer", "--quiet", "--out", str(out)],
            delay,
            signal.SIGTERM,
            tmp_path,
        )
        codes.append(code)
        assert left == [], (delay, left)
        assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".partial")] == []
        if code == 0:  # it finished first: a complete set
            assert (out / "summary.json").is_file()
            continue
        if code == -signal.SIGTERM:
            # the signal came while Python started or exited, outside the command (its handler
            # not yet or no longer installed): killed as by default, which a shell reports as
            # 143 as well; the results are then absent or complete, and nothing is printed
            assert stderr == "" and (not out.exists() or (out / "summary.json").is_file())
            continue
        assert code == 143, (delay, stderr)
        if (out / "summary.json").is_file():  # it came after the commit, as the pool ended
            want = f"hydromanip: terminated by SIGTERM; the results in {out}/ are complete\n"
        else:
            want = "hydromanip: terminated by SIGTERM; earlier results are unchanged\n"
            assert not out.exists()
        assert stderr == want, (delay, stderr)
    assert 143 in codes  # at least one signal came while it ran


def test_sigterm_during_an_optimize_search_ends_its_workers(tmp_path):
    argv = ["optimize", "--quick", "--workers", "2", "--quiet", "--out", str(tmp_path / "o")]
    code, stderr, left = _run_and_signal(argv, 6.0, signal.SIGTERM, tmp_path)
    assert (code, left) == (143, [])
    assert stderr == "hydromanip: terminated by SIGTERM; earlier results are unchanged\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_sighup_exits_129(tmp_path):
    code, stderr, left = _run_and_signal(
        ["run", "--no-viewer", "--quiet", "--out", str(tmp_path / "o")], 1.5, signal.SIGHUP, REPO
    )
    assert (code, left) == (129, [])
    assert stderr == "hydromanip: terminated by SIGHUP; earlier results are unchanged\n"


def test_sigterm_while_xacro_expands_ends_the_xacro_child(tmp_path):
    slow = tmp_path / "slow.urdf.xacro"
    slow.write_text(
        '<?xml version="1.0"?>\n<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="s">\n'
        '  <link name="base${7**40000000 % 10}"/>\n</robot>\n'
    )
    env = dict(os.environ, HYDROMANIP_XACRO_TIMEOUT="60")
    code, stderr, left = _run_and_signal(
        ["urdf", "--robot", str(slow)], 1.5, signal.SIGTERM, tmp_path, env
    )
    assert (code, left) == (143, [])
    assert stderr.count("\n") == 1 and "terminated by SIGTERM" in stderr


def test_the_library_installs_no_signal_handler():
    import hydromanip.io.output
    import hydromanip.studies.budget  # noqa: F401

    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL
    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP)}
    assert main(["run", "--period", "-1"]) == 2  # the CLI restores what it changed
    assert {s: signal.getsignal(s) for s in before} == before


def test_a_joint_log_resampled_beyond_the_budget_is_refused_before_any_work(tmp_path, capsys):
    """The budget covers logs as it covers circles: 2 s of log at 1e7 Hz is 2e7 samples."""
    log = tmp_path / "log.csv"
    t = np.arange(0.0, 2.0, 0.01)
    q = np.column_stack([0 * t, -0.5 + 0 * t, 1.4 + 0 * t])
    np.savetxt(log, np.column_stack([t, q]), delimiter=",", header="t,joint1,joint2,joint3",
               comments="")  # fmt: skip
    out = tmp_path / "out"
    argv = ["run", "--joint-trajectory", str(log), "--rate", "1e7", "--no-viewer"]
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "path samples" in err and "above the limit" in err
    assert err.endswith("(options: --rate, --max-memory)"), err  # no circle option for a log
    assert not out.exists()
