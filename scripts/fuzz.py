"""Fuzz the loaders: mutated bytes of the paper's xacro, its expanded URDF and its actuators TOML.

Each input is one to four mutations (flip a bit, overwrite a byte, delete a span, insert bytes
or a troublesome token, duplicate a chunk) of a real file, fed to the loaders through a
temporary file: ``load_robot`` (xacro and URDF, then ``build_arm`` with the paper's actuators)
and ``load_actuators`` (then ``build_arm`` on the paper's arm). An outcome is a success or a
documented error (a ``HydromanipError`` with a one-line message); anything else (another
exception, a multi-line message, a crash of the process) is a failure: the input is printed
and the exit status is 1.

The inputs run in a worker process, so that a segfault in C code is caught and reported with
the input that caused it.

With ``--hostile N``, N cases of each hostile class (issue 16, docs/errors.md) follow:

- ``scene``: a real ``scene.npz`` truncated, bit-flipped, or with a forged array header
  (a huge or overflowing shape, an object dtype), given to ``SceneData.load``;
- ``numbers``: a command line with one number option set to a huge, tiny, NaN, infinite or
  negative value in scientific notation, run in the worker through ``hydromanip.cli.main``
  (a small circle, ``--max-memory 1024``): exit 0, or exit 2 with one ``error:`` line;
- ``outputs``: a device (as root), FIFO, socket, directory or symbolic link where a file is
  written: refused with an OutputError, the target unchanged, nothing left beside it;
- ``signals``: ``hydromanip run`` in its own process, SIGTERM or SIGHUP at a random moment:
  exit 0 (finished first), 143 or 129 with one line, no staging folder, no process left; or
  the signal's default action, silent, before the handler (nothing written) or after the
  command returned (the new set complete), as docs/errors.md says.

Usage::

    python scripts/fuzz.py --n 200 --seed 0          # short, as in CI (tests/test_fuzz.py)
    python scripts/fuzz.py --n 20000 --seed 7        # longer, on demand
    python scripts/fuzz.py --n 500 --save fuzz-out   # keep failing inputs as files
    python scripts/fuzz.py --n 0 --hostile 200       # the hostile classes at scale
"""

from __future__ import annotations

import argparse
import base64
import collections
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
#: Bytes that parsers tend to trip over, inserted as a whole.
TOKENS = [
    b"nan", b"inf", b"-inf", b"-", b"0", b"1e309", b"-1e-320", b"<", b">", b"/>", b"</link>",
    b"<joint", b'"', b"'", b"=", b"&", b"&amp;", b"${", b"}", b"$(arg x)", b"[", b"]", b"[[",
    b"{", b"#", b"\n", b"\x00", b"\xff", b"\xc3\x28", b" ", b"name=", b"link", b"joint1",
    b"0 0 0", b"type=\"floating\"", b"_", b"1_0", b"<xacro:include filename=\"x\"/>",
]  # fmt: skip
#: Input kinds: file suffix of the temporary file.
SUFFIX = {"xacro": ".urdf.xacro", "urdf": ".urdf", "toml": ".toml"}


def sources() -> dict[str, bytes]:
    """The real files: the xacro, its expansion and the TOML."""
    from hydromanip.model.robot import DEFAULT_ACTUATORS, DEFAULT_ROBOT, load_robot

    return {
        "xacro": DEFAULT_ROBOT.read_bytes(),
        "urdf": load_robot().urdf.encode(),
        "toml": DEFAULT_ACTUATORS.read_bytes(),
    }


def mutate(data: bytes, rng: random.Random) -> tuple[bytes, list[str]]:
    """One to four random mutations of ``data``; returns the bytes and what was done."""
    buf = bytearray(data)
    done = []
    for _ in range(rng.choice((1, 1, 2, 3, 4))):
        if not buf:
            buf += rng.choice(TOKENS)
            done.append("insert into empty")
            continue
        op = rng.choice(("flip", "byte", "delete", "insert", "token", "duplicate"))
        i = rng.randrange(len(buf))
        if op == "flip":
            buf[i] ^= 1 << rng.randrange(8)
        elif op == "byte":
            buf[i] = rng.randrange(256)
        elif op == "delete":
            n = rng.choice((1, 1, 2, 4, 8, 16, 64))
            del buf[i : i + n]
        elif op == "insert":
            buf[i:i] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 8)))
        elif op == "token":
            buf[i:i] = rng.choice(TOKENS)
        else:
            n = rng.choice((4, 16, 64, 256))
            j = rng.randrange(len(buf) + 1)
            buf[j:j] = buf[i : i + n]
        done.append(f"{op}@{i}")
    return bytes(buf), done


def inputs(n: int, seed: int, xacro_share: float):
    """``n`` (index, kind, bytes, mutations) tuples, reproducible from ``seed``."""
    rng = random.Random(seed)
    src = sources()
    for i in range(n):
        roll = rng.random()
        half = (1 + xacro_share) / 2  # the rest is shared by URDF and TOML
        kind = "xacro" if roll < xacro_share else ("urdf" if roll < half else "toml")
        data, done = mutate(src[kind], rng)
        yield i, kind, data, done


# ---------------------------------------------------------------------------------------------
# The worker: reads one JSON request per line, answers one JSON line each.


def _insane(model) -> str:
    """What is wrong with an accepted model ('' if nothing): every number finite, masses >= 0,
    and the forward kinematics at the neutral configuration finite."""
    import numpy as np
    import pinocchio as pin

    for jid, inertia in enumerate(model.inertias):
        values = np.concatenate([[inertia.mass], inertia.lever, inertia.inertia.ravel()])
        if not np.isfinite(values).all() or inertia.mass < 0:
            return f"inertia of joint {model.names[jid]!r}: mass {inertia.mass}"
    for jid, placement in enumerate(model.jointPlacements):
        if not np.isfinite(placement.homogeneous).all():
            return f"placement of joint {model.names[jid]!r}"
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    if not all(np.isfinite(f.homogeneous).all() for f in data.oMf):
        return "forward kinematics at the neutral configuration is not finite"
    return ""


def _try(kind: str, path: Path, robot, config) -> dict:
    import warnings

    from hydromanip.errors import HydromanipError
    from hydromanip.model.actuators import load_actuators
    from hydromanip.model.arm import build_arm
    from hydromanip.model.robot import load_robot

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if kind == "toml":
                build_arm(robot, load_actuators(path))
            else:
                loaded = load_robot(path)
                problem = _insane(loaded.model)
                if problem:
                    return {"outcome": "failure", "why": f"accepted a bad model: {problem}"}
                build_arm(loaded, config)
    except HydromanipError as exc:
        message = str(exc)
        if "\n" in message or not message.strip():
            return {"outcome": "failure", "why": f"bad message {message!r}"}
        return {"outcome": "error", "class": type(exc).__name__, "message": message}
    except Exception as exc:  # the very thing the fuzz looks for
        import traceback

        return {"outcome": "failure", "why": "".join(traceback.format_exception(exc))}
    return {"outcome": "ok"}


def worker() -> None:
    from hydromanip.model.actuators import load_actuators
    from hydromanip.model.robot import DEFAULT_ACTUATORS, load_robot

    robot, config = load_robot(), load_actuators(DEFAULT_ACTUATORS)
    with tempfile.TemporaryDirectory(prefix="hydromanip-fuzz-") as tmp:
        for line in sys.stdin:
            req = json.loads(line)
            if req["kind"] in HOSTILE:
                reply = HOSTILE[req["kind"]](req, Path(tmp) / str(req["i"]))
            else:
                path = Path(tmp) / f"input{SUFFIX[req['kind']]}"
                path.write_bytes(base64.b64decode(req["data"]))
                reply = _try(req["kind"], path, robot, config)
            sys.stdout.write(json.dumps({"i": req["i"], **reply}) + "\n")
            sys.stdout.flush()


# ---------------------------------------------------------------------------------------------
# The hostile classes (issue 16): each case is a JSON request; the worker answers an outcome.

#: Number options and the command they go to; values are drawn from HUGE.
NUMBER_OPTIONS = [
    ("run", "--period", 1), ("run", "--radius", 1), ("run", "--payload", 1),
    ("run", "--rate", 1), ("run", "--laps", 1), ("run", "--trail", 1),
    ("run", "--center", 3), ("run", "--normal", 3), ("run", "--length-scale", 1),
    ("map", "--n", 1), ("map", "--y", 1), ("optimize", "--grid", 1),
    ("optimize", "--search-rate", 1), ("optimize", "--popsize", 1), ("run", "--max-memory", 1),
]  # fmt: skip
HUGE = [
    "1e308", "-1e308", "1e309", "nan", "inf", "-inf", "-1e-9", "1e-320", "-1E+2", "0",
    "1e9", "100000000", "1000000000000", "1e6", "-.5e-3", str(10**40), "2.5", "7",
]  # fmt: skip
#: The small circle every number case starts from (the option given replaces its value).
SMALL = ["--laps", "1", "--rate", "25", "--max-memory", "1024"]


def _scene_bytes(tmp: Path) -> bytes:
    """A real scene.npz: a one-lap 25 Hz run of the paper's arm, saved once per worker."""
    cached = Path(tempfile.gettempdir()) / f"hydromanip-fuzz-scene-{os.getpid()}.npz"
    if not cached.is_file():
        from hydromanip.model.actuators import load_actuators
        from hydromanip.model.arm import build_arm
        from hydromanip.model.robot import DEFAULT_ACTUATORS, load_robot
        from hydromanip.physics.trajectory import Circle
        from hydromanip.studies.pipeline import analyse_circle
        from hydromanip.viz.scene import SceneData

        arm = build_arm(load_robot(), load_actuators(DEFAULT_ACTUATORS))
        result = analyse_circle(arm, Circle(laps=1, rate=25.0))
        tmp.mkdir(parents=True, exist_ok=True)
        cached.write_bytes(SceneData.from_result(result).save(tmp).read_bytes())
    return cached.read_bytes()


def hostile_scene(data: bytes, rng: random.Random) -> bytes:
    """A truncated, bit-flipped or header-forged copy of the scene file ``data``."""
    import io
    import zipfile

    import numpy as np

    how = rng.choice(("truncate", "flip", "forge", "forge", "object"))
    if how == "truncate":
        return data[: rng.randrange(len(data))]
    if how == "flip":
        return mutate(data, rng)[0]
    buf = io.BytesIO()
    name = rng.choice(("t", "q", "J", "K_L", "urdf"))
    with zipfile.ZipFile(io.BytesIO(data)) as src, zipfile.ZipFile(buf, "w") as dst:
        for info in src.infolist():
            if info.filename != f"{name}.npy":
                dst.writestr(info, src.read(info))
                continue
            header = {"descr": "<f8", "fortran_order": False, "shape": (1,)}
            if how == "object":
                header["descr"] = "|O"
            else:
                header["shape"] = tuple(rng.choice((2**62, 10**12, 3)) for _ in range(3))
            with dst.open(info.filename, "w") as member:
                np.lib.format.write_array_header_1_0(member, header)
                member.write(b"\0" * rng.choice((0, 8, 64)))
    return buf.getvalue()


def _one_line(text: str, prefix: str) -> str:
    """'' if ``text`` is one line starting with ``prefix``, else what is wrong."""
    if text.count("\n") != 1 or not text.startswith(prefix) or "Traceback" in text:
        return f"not one {prefix!r} line: {text[-2000:]!r}"
    return ""


def _try_scene(req: dict, tmp: Path) -> dict:
    from hydromanip.errors import OutputError
    from hydromanip.viz.scene import SceneData

    tmp.mkdir(parents=True, exist_ok=True)
    (tmp / "scene.npz").write_bytes(base64.b64decode(req["data"]))
    try:
        SceneData.load(tmp)
    except OutputError as exc:
        bad = _one_line(f"{exc}\n", "")
        return {"outcome": "failure", "why": bad} if bad else _error(exc)
    except BaseException as exc:
        return _failure(exc)
    return {"outcome": "ok"}


def _try_numbers(req: dict, tmp: Path) -> dict:
    import contextlib
    import io
    import warnings

    from hydromanip.cli import main

    command, argv = req["argv"][0], req["argv"][1:]
    small = SMALL if command == "run" else ["--max-memory", "1024"]
    full = [command, *small, *argv, "--quiet", "--out", str(tmp / "out")]
    full += ["--no-viewer"] if command == "run" else []
    if command == "optimize":
        full += ["--quick", "--workers", "1"]
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), warnings.catch_warnings():
            code = main(full)
    except SystemExit as exc:  # argparse: an invalid int such as --laps 2.5
        code = exc.code
    except BaseException as exc:
        return _failure(exc)
    text = err.getvalue()
    if code == 0:
        return {"outcome": "ok"}
    bad = "" if code == 2 else f"exit status {code}"
    bad = bad or _one_line(text, f"hydromanip{' ' + command if 'see --help' in text else ''}: ")
    if bad:
        return {"outcome": "failure", "why": f"{full}: {bad}"}
    return {"outcome": "error", "class": "exit 2", "message": text.strip()}


def _make_target(kind: str, path: Path) -> None:
    import socket
    import stat

    path.parent.mkdir(parents=True, exist_ok=True)
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "socket":
        with socket.socket(socket.AF_UNIX) as sock:
            sock.bind(str(path))
    elif kind == "device":
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    elif kind == "directory":
        path.mkdir()
    elif kind == "dangling":
        path.symlink_to(path.parent / "nowhere")
    else:  # a link to a FIFO, or to a regular file
        target = path.parent / f"{path.name}.target"
        os.mkfifo(target) if kind == "link-fifo" else target.write_text("keep\n")
        path.symlink_to(target)


def _try_output(req: dict, tmp: Path) -> dict:
    from hydromanip.errors import OutputError
    from hydromanip.io.output import result_set, write_text

    target = tmp / req["name"]
    _make_target(req["target"], target)
    before = sorted((p.name, os.lstat(p).st_mode, os.lstat(p).st_ino) for p in tmp.rglob("*"))
    try:
        if req["how"] == "write_text":
            write_text(target, "<robot/>\n")
        else:
            with result_set(tmp, "fuzz", replace=True) as stage:  # the targets, not the owner
                (stage / req["name"]).parent.mkdir(parents=True, exist_ok=True)
                (stage / req["name"]).write_text("new\n")
    except OutputError as exc:
        after = sorted((p.name, os.lstat(p).st_mode, os.lstat(p).st_ino) for p in tmp.rglob("*"))
        if after != before:
            return {"outcome": "failure", "why": f"refused but changed: {before} -> {after}"}
        return _error(exc)
    except BaseException as exc:
        return _failure(exc)
    return {"outcome": "failure", "why": f"replaced a {req['target']} at {req['name']}"}


def _error(exc: BaseException) -> dict:
    return {"outcome": "error", "class": type(exc).__name__, "message": str(exc)}


def _failure(exc: BaseException) -> dict:
    import traceback

    return {"outcome": "failure", "why": "".join(traceback.format_exception(exc))}


HOSTILE = {"scene": _try_scene, "numbers": _try_numbers, "outputs": _try_output}
TARGETS = ["fifo", "socket", "directory", "dangling", "link-fifo", "link-file"]
TARGETS += ["device"] if hasattr(os, "geteuid") and os.geteuid() == 0 else []


def hostile_requests(n: int, seed: int):
    """``n`` requests of each worker class (scene, numbers, outputs), reproducible."""
    rng = random.Random(seed)
    scene = None
    for i in range(n):
        if scene is None:
            scene = _scene_bytes(Path(tempfile.mkdtemp(prefix="hydromanip-fuzz-scene-")))
        data = base64.b64encode(hostile_scene(scene, rng)).decode()
        yield {"i": i, "kind": "scene", "data": data}
        command, option, count = rng.choice(NUMBER_OPTIONS)
        values = [rng.choice(HUGE) for _ in range(count)]
        yield {"i": i, "kind": "numbers", "argv": [command, option, *values]}
        name = rng.choice(("summary.json", "figures/x.png", "a"))
        how = "write_text" if name == "a" else "result_set"
        yield {"i": i, "kind": "outputs", "target": rng.choice(TARGETS), "name": name, "how": how}


def signal_case(i: int, rng: random.Random, tmp: Path) -> dict:
    """``hydromanip run`` in its own session, a SIGTERM or SIGHUP after a random delay."""
    sig = rng.choice((signal.SIGTERM, signal.SIGTERM, signal.SIGHUP))
    delay = rng.uniform(0.2, 4.0)
    out = tmp / f"out{i}"
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    main = "import sys; from hydromanip.cli import main; sys.exit(main())"
    argv = ["run", "--laps", "1", "--rate", "100", "--no-viewer", "--quiet", "--out", str(out)]
    proc = subprocess.Popen(
        [sys.executable, "-c", main, *argv],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        env=env,
    )
    time.sleep(delay)
    proc.send_signal(sig)
    _, stderr = proc.communicate(timeout=120)
    deadline = time.monotonic() + 5
    while _group(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    left = _group(proc.pid)
    staging = [p.name for p in tmp.iterdir() if p.name.endswith(".partial")]
    code = {signal.SIGTERM: 143, signal.SIGHUP: 129}[sig]
    name = signal.Signals(sig).name
    want = f"hydromanip: terminated by {name}; earlier results are unchanged\n"
    if left or staging:
        return {"outcome": "failure", "why": f"left processes {left}, staging {staging}"}
    if proc.returncode == 0:
        return {"outcome": "ok"}
    if proc.returncode == -sig and not stderr and not out.exists():
        # the signal came while the interpreter started, before the command installed its
        # handler (~0.5 s): the default action ends it, with nothing printed or written
        return {"outcome": "error", "class": f"killed by {name} before the handler"}
    complete = (out / "summary.json").is_file() and not staging
    done = f"hydromanip: terminated by {name}; the results in {out}/ are complete\n"
    if complete and proc.returncode == code and stderr == done:
        # the signal came after the new set was moved in (docs/errors.md): it stays whole
        return {"outcome": "error", "class": f"{name} after the commit", "message": done.strip()}
    if complete and proc.returncode == -sig and not stderr:
        # after the command returned, its handler gone: the default action, the set whole
        return {"outcome": "error", "class": f"killed by {name} after the command"}
    if proc.returncode != code or stderr != want:
        return {
            "outcome": "failure",
            "why": f"{name} at {delay:.2f} s: {proc.returncode} {stderr!r}",
        }
    if out.exists():
        return {"outcome": "failure", "why": f"{name} at {delay:.2f} s: {out} was written"}
    return {"outcome": "error", "class": f"exit {code}", "message": stderr.strip()}


def _group(pgid: int) -> list[str]:
    """The processes of process group ``pgid`` (from /proc)."""
    found = []
    for p in Path("/proc").iterdir():
        try:
            fields = p.joinpath("stat").read_text().rsplit(") ", 1)[1].split()
        except (OSError, IndexError):
            continue
        if p.name.isdigit() and int(fields[2]) == pgid:
            found.append(p.name)
    return found


def run_hostile(n: int, signals: int, seed: int, echo=print) -> dict:
    """``n`` cases of each worker class and ``signals`` signal cases; the counts and failures."""
    counts = collections.Counter()
    failures = []
    worker_proc = Worker()
    start = time.monotonic()
    try:
        for req in hostile_requests(n, seed):
            reply = worker_proc.ask_request(req)
            counts[(req["kind"], reply["outcome"])] += 1
            if reply["outcome"] == "failure":
                failures.append((req, reply["why"]))
                echo(f"FAILURE in {req['kind']} case {req['i']}: {reply['why'].rstrip()}")
    finally:
        worker_proc.close()
    rng = random.Random(seed)
    with tempfile.TemporaryDirectory(prefix="hydromanip-fuzz-signals-") as tmp:
        for i in range(signals):
            reply = signal_case(i, rng, Path(tmp))
            counts[("signals", reply["outcome"])] += 1
            if reply["outcome"] == "failure":
                failures.append(({"kind": "signals", "i": i}, reply["why"]))
                echo(f"FAILURE in signals case {i}: {reply['why']}")
    kinds = ("scene", "numbers", "outputs", "signals")
    by_kind = {k: {o: counts[(k, o)] for o in ("ok", "error", "failure")} for k in kinds}
    echo(
        f"hostile: {sum(counts.values())} cases (seed {seed}, {time.monotonic() - start:.1f} s): "
        + "; ".join(
            f"{k} {c['ok']} accepted, {c['error']} documented refusals, {c['failure']} failures"
            for k, c in by_kind.items()
        )
    )
    return {"by_kind": by_kind, "failures": failures}


# ---------------------------------------------------------------------------------------------
# The driver


class Worker:
    """The worker process; restarted after a crash."""

    def __init__(self):
        self.proc = None

    def start(self):
        env = dict(os.environ)
        env.setdefault("HYDROMANIP_XACRO_TIMEOUT", "10")
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--worker"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env=env,
        )

    def ask(self, i: int, kind: str, data: bytes) -> dict:
        return self.ask_request({"i": i, "kind": kind, "data": base64.b64encode(data).decode()})

    def ask_request(self, req: dict) -> dict:
        if self.proc is None or self.proc.poll() is not None:
            self.start()
        try:
            self.proc.stdin.write(json.dumps(req) + "\n")
            self.proc.stdin.flush()
            line = self.proc.stdout.readline()
        except BrokenPipeError:
            line = ""
        if not line:
            code = self.proc.wait()
            self.proc = None
            return {"outcome": "failure", "why": f"the worker process died (status {code})"}
        return json.loads(line)

    def close(self):
        if self.proc is not None:
            self.proc.stdin.close()
            self.proc.wait(timeout=60)


def run(n: int, seed: int, xacro_share: float = 0.1, save: Path | None = None, echo=print):
    """Fuzz ``n`` inputs; returns the counts and the failures."""
    counts = collections.Counter()
    classes = collections.Counter()
    failures = []
    worker_proc = Worker()
    start = time.monotonic()
    try:
        for i, kind, data, done in inputs(n, seed, xacro_share):
            reply = worker_proc.ask(i, kind, data)
            counts[(kind, reply["outcome"])] += 1
            if reply["outcome"] == "error":
                classes[reply["class"]] += 1
            elif reply["outcome"] == "failure":
                failures.append((i, kind, data, done, reply["why"]))
                echo(f"FAILURE on input {i} ({kind}, mutations {', '.join(done)}):")
                echo(reply["why"].rstrip())
                echo(f"the input ({len(data)} bytes): {data!r}")
                if save is not None:
                    save.mkdir(parents=True, exist_ok=True)
                    (save / f"failure-{seed}-{i}{SUFFIX[kind]}").write_bytes(data)
    finally:
        worker_proc.close()
    elapsed = time.monotonic() - start
    by_kind = {k: {o: counts[(k, o)] for o in ("ok", "error", "failure")} for k in SUFFIX}
    tried = sum(counts.values())
    echo(
        f"fuzz: {tried} inputs tried (seed {seed}, {elapsed:.1f} s): "
        + "; ".join(
            f"{k} {c['ok']} loaded, {c['error']} documented errors, {c['failure']} failures"
            for k, c in by_kind.items()
        )
    )
    echo("documented errors seen: " + ", ".join(f"{c} {k}" for k, c in classes.most_common()))
    return {"tried": tried, "by_kind": by_kind, "classes": dict(classes), "failures": failures}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n", type=int, default=1000, help="number of inputs (default 1000)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument(
        "--xacro-share",
        type=float,
        default=0.1,
        help="share of xacro inputs, each expanded in a child process: slow (default 0.1); "
        "the rest is split between URDF and TOML",
    )
    p.add_argument("--save", type=Path, help="directory to write failing inputs to")
    p.add_argument(
        "--hostile",
        type=int,
        default=0,
        metavar="N",
        help="then N cases of each hostile class: scene, numbers, outputs (default 0)",
    )
    p.add_argument(
        "--signals",
        type=int,
        default=None,
        metavar="N",
        help="signal cases, each a run of ~1-4 s (default: --hostile / 10, at least 1 with it)",
    )
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        worker()
        return 0
    if args.n < 0 or not 0 <= args.xacro_share <= 1:
        p.error("--n must be >= 0 and --xacro-share in [0, 1]")
    failed = False
    if args.n:
        failed = bool(run(args.n, args.seed, args.xacro_share, args.save)["failures"])
    signals = args.signals if args.signals is not None else max(args.hostile // 10, 1)
    if args.hostile or args.signals:
        failed |= bool(run_hostile(args.hostile, signals, args.seed)["failures"])
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
