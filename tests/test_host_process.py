"""The library leaves its host process as it found it.

The README's library example (the code block under "## The library", read from README.md so
that the test follows it) runs in a fresh interpreter between two snapshots of what a host
program could notice: numpy's error handling, buffer size and print options, the disposition
of every catchable signal, the umask, the environment, the garbage collector, the warning
filters, the global random state, the working directory, the threads, the child processes
and the resource limits (those the sandboxed xacro child sets for itself: the example expands
the default arm's xacro). Every entry must be equal afterwards. numpy's huge-page advice and
glibc's malloc thresholds have no public getter, so they cannot be read here; the library does
not call them (hydromanip/cli/_process.py says what the command line does).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

#: Prints the snapshot of the process as JSON (one line), as a host program would see it.
SNAPSHOT = """
def snapshot():
    import gc, hashlib, json, os, resource, signal, sys, threading, warnings
    import numpy as np

    def children():
        pids = []
        for task in os.listdir("/proc/self/task"):
            try:  # a thread that ended since the listing has no children left
                pids += open(f"/proc/self/task/{task}/children").read().split()
            except FileNotFoundError:
                pass
        return sorted(int(pid) for pid in pids)

    umask = os.umask(0o022)  # reading the umask means setting it: put it back at once
    os.umask(umask)
    signals = {}
    for sig in sorted(signal.valid_signals() - {signal.SIGKILL, signal.SIGSTOP}):
        try:
            handler = signal.getsignal(sig)
        except (OSError, ValueError):
            continue
        signals[str(sig)] = repr(handler)
    return {
        "numpy errors": np.geterr(),
        "numpy buffer size": np.getbufsize(),
        "numpy print options": repr(np.get_printoptions()),
        "numpy error callback": repr(np.geterrcall()),
        "signals": signals,
        "umask": umask,
        "environment": dict(os.environ),
        "gc enabled": gc.isenabled(),
        "gc frozen objects": gc.get_freeze_count(),
        "gc thresholds": gc.get_threshold(),
        "warning filters": repr(warnings.filters),
        "numpy global random state": hashlib.sha256(
            repr(np.random.get_state()).encode()).hexdigest(),
        "working directory": os.getcwd(),
        "python threads": sorted(repr(t) for t in threading.enumerate()),
        "os threads": len(os.listdir("/proc/self/task")),
        "child processes": children(),
        # what the xacro child sets for itself (hydromanip/model/_xacro_child.py)
        "resource limits": {
            name: list(resource.getrlimit(getattr(resource, name)))
            for name in ("RLIMIT_AS", "RLIMIT_CPU", "RLIMIT_FSIZE", "RLIMIT_NOFILE",
                         "RLIMIT_NPROC")
        },
    }
"""


def readme_library_example() -> str:
    """The ```python block of README.md's "## The library" section."""
    text = (REPO / "README.md").read_text()
    section = re.search(r"^## The library\n(.*?)(?=^## )", text, re.M | re.S)
    assert section, 'README.md has no "## The library" section'
    block = re.search(r"^```python\n(.*?)^```", section.group(1), re.M | re.S)
    assert block, 'the "## The library" section of README.md has no ```python block'
    return block.group(1)


def run_between_snapshots(code: str, tmp_path: Path) -> tuple[dict, dict]:
    """Run ``code`` in a fresh interpreter (working directory ``tmp_path``) between two
    snapshots; ``before`` is taken after the dependencies are imported: importing numpy sets
    its defaults, and loading numpy's and scipy's OpenBLAS starts each one's thread pool, which
    belongs to that library, not to the call."""
    script = "\n".join(
        [
            SNAPSHOT,
            "import json, numpy, pinocchio, scipy.linalg",
            "before = snapshot()",
            code,
            "print(json.dumps({'before': before, 'after': snapshot()}))",
        ]
    )
    proc = subprocess.run(
        [sys.executable, "-c", script],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    states = json.loads(proc.stdout.strip().splitlines()[-1])
    return states["before"], states["after"]


def assert_unchanged(before: dict, after: dict) -> None:
    changed = {}
    for key, was in before.items():
        now = after[key]
        if isinstance(was, dict) and isinstance(now, dict):  # only the entries that differ
            keys = [k for k in sorted(was.keys() | now.keys()) if was.get(k) != now.get(k)]
            was, now = {k: was.get(k) for k in keys}, {k: now.get(k) for k in keys}
        if was != now:
            changed[key] = (was, now)
    assert not changed, "the call changed its host process:\n" + "\n".join(
        f"  {key}: {was!r} -> {now!r}" for key, (was, now) in changed.items()
    )


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="reads Linux's /proc")
def test_the_readme_library_example_leaves_its_host_process_as_it_found_it(tmp_path):
    example = readme_library_example()
    assert "analyse_circle" in example and "columns()" in example  # the example it was
    before, after = run_between_snapshots(example, tmp_path)
    assert_unchanged(before, after)


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="reads Linux's /proc")
def test_writing_the_figures_leaves_no_process_or_thread_behind(tmp_path):
    code = readme_library_example() + textwrap.dedent(
        f"""
        from hydromanip.viz.plots import FIGURE_NAMES, write_figures
        paths = write_figures(result.columns(), {str(tmp_path / "figures")!r})
        assert [p.name for p in paths] == [n for n in FIGURE_NAMES if n != "correlation.png"]
        """
    )
    before, after = run_between_snapshots(code, tmp_path)
    assert_unchanged(before, after)


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="reads Linux's /proc")
def test_the_command_lines_figure_processes_end_with_their_block(tmp_path):
    code = readme_library_example() + textwrap.dedent(
        f"""
        from hydromanip.cli._process import figure_pool
        from hydromanip.viz.plots import write_figures
        with figure_pool(2) as pool:
            write_figures(result.columns(), {str(tmp_path / "figures")!r}, executor=pool)
        """
    )
    before, after = run_between_snapshots(code, tmp_path)
    assert after["child processes"] == before["child processes"]
    assert after["python threads"] == before["python threads"]


def test_the_xacro_sandbox_refuses_to_run_in_the_callers_process():
    """Its resource limits, audit hook and signal disposition would stay in the caller: run
    anywhere but its own isolated child, it refuses before it changes anything."""
    import resource
    import signal

    import pytest

    from hydromanip.errors import XacroError
    from hydromanip.model._xacro_child import main

    names = [n for n in dir(resource) if n.startswith("RLIMIT_")]
    limits = {n: resource.getrlimit(getattr(resource, n)) for n in names}
    xfsz = signal.getsignal(signal.SIGXFSZ)
    with pytest.raises(XacroError, match="runs only in its own process"):
        main()
    assert {n: resource.getrlimit(getattr(resource, n)) for n in names} == limits
    assert signal.getsignal(signal.SIGXFSZ) == xfsz
