"""Fuzz the loaders: mutated bytes of the paper's xacro, its expanded URDF and its actuators TOML.

Each input is one to four mutations (flip a bit, overwrite a byte, delete a span, insert bytes
or a troublesome token, duplicate a chunk) of a real file, fed to the loaders through a
temporary file: ``load_robot`` (xacro and URDF, then ``build_arm`` with the paper's actuators)
and ``load_actuators`` (then ``build_arm`` on the paper's arm). An outcome is a success or a
documented error (a ``HydromanipError`` with a one-line message); anything else (another
exception, a multi-line message, a crash of the process) is a failure: the input is printed
and the exit status is 1.

The inputs run in a worker process, so that a segfault in C code is caught and reported with
the input that caused it. Usage::

    python scripts/fuzz.py --n 200 --seed 0          # short, as in CI (tests/test_fuzz.py)
    python scripts/fuzz.py --n 20000 --seed 7        # longer, on demand
    python scripts/fuzz.py --n 500 --save fuzz-out   # keep failing inputs as files
"""

from __future__ import annotations

import argparse
import base64
import collections
import json
import os
import random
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
            path = Path(tmp) / f"input{SUFFIX[req['kind']]}"
            path.write_bytes(base64.b64decode(req["data"]))
            reply = _try(req["kind"], path, robot, config)
            sys.stdout.write(json.dumps({"i": req["i"], **reply}) + "\n")
            sys.stdout.flush()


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
        if self.proc is None or self.proc.poll() is not None:
            self.start()
        req = {"i": i, "kind": kind, "data": base64.b64encode(data).decode()}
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
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        worker()
        return 0
    if args.n < 0 or not 0 <= args.xacro_share <= 1:
        p.error("--n must be >= 0 and --xacro-share in [0, 1]")
    stats = run(args.n, args.seed, args.xacro_share, args.save)
    return 1 if stats["failures"] else 0


if __name__ == "__main__":
    sys.exit(main())
