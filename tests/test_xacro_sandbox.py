"""A xacro file cannot run code, import modules, read files outside its directory or read the
environment; the legitimate features expand exactly as plain xacro expands them.

Every hostile case is a robot file a user could be given. Where the payload would run code it
writes a marker file, and the test asserts the marker does not exist afterwards; the cases marked
"live" are also expanded by plain xacro (in a separate process) to show that they do write the
marker there, i.e. that each test would fail without the sandbox.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hydromanip.cli import main
from hydromanip.errors import XacroError, XacroSandboxError
from hydromanip.model._xacro import expand
from hydromanip.model.robot import DEFAULT_ROBOT

ROBOT = '<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro">{body}<link name="a"/></robot>'
#: A payload that reaches os.system through dunder strings used as dictionary keys (issue 16).
ISSUE = (
    "${python.vars([c for c in python.vars(python.type)['__subclasses__']"
    "(python.type.mro(python.int)[-1]) if 'catch_warnings' in python.repr(c)][0]()._module)"
    "['__builtins__']['__import__']('os').system('touch MARKER')}"
)
DUNDERS = (
    "${[c for c in ().__class__.__bases__[0].__subclasses__() if c.__name__ == 'catch_warnings']"
    "[0]()._module.__builtins__['__import__']('os').system('touch MARKER')}"
)
EXEC = "exec('import os; os.system(&quot;touch MARKER&quot;)', {})"

#: name -> (files: relative path -> text, live in plain xacro, fragment of the message).
CASES = {
    "issue 16: python.vars(python.type)['__subclasses__']": (
        {"robot/r.xacro": ROBOT.format(body=f'<a x="{ISSUE}"/>')},
        True,
        "the key '__import__' contains '__'",  # python.vars is refused too, when evaluated
    ),
    "__import__": (
        {"robot/r.xacro": ROBOT.format(body="${__import__('os').system('touch MARKER')}")},
        False,
        "'__import__' starts with '_'",
    ),
    "().__class__.__bases__[0].__subclasses__()": (
        {"robot/r.xacro": ROBOT.format(body=DUNDERS)},
        False,
        "contains '__'",
    ),
    "open() for writing": (
        {"robot/r.xacro": ROBOT.format(body="${open('MARKER', 'w').write('x')}")},
        False,
        "'open' is not available",
    ),
    "open('/etc/passwd')": (
        {"robot/r.xacro": ROBOT.format(body="${open('/etc/passwd').read()}")},
        False,
        "'open' is not available",
    ),
    "$(eval ...) of a property holding exec(...)": (
        {
            "robot/r.xacro": ROBOT.format(
                body=f'<xacro:property name="p" value="{EXEC}"/><a x="$(eval ${{p}})"/>'
            )
        },
        True,
        "'exec' is not available",
    ),
    "$(eval ...) with an import": (
        {
            "robot/r.xacro": ROBOT.format(
                body='<xacro:property name="p" '
                "value=\"__import__('os').system('touch MARKER')\"/><a x=\"$(eval ${p})\"/>"
            )
        },
        False,
        "'__import__' starts with '_'",
    ),
    "load_yaml('/etc/passwd')": (
        {"robot/r.xacro": ROBOT.format(body="${xacro.load_yaml('/etc/passwd')}")},
        False,
        "is outside the directories a robot file may read",
    ),
    "load_yaml of a symlink to /etc/passwd": (
        {
            "robot/r.xacro": ROBOT.format(body="${xacro.load_yaml('cfg.yaml')}"),
            "robot/cfg.yaml": "-> /etc/passwd",
        },
        False,
        "is outside the directories a robot file may read",
    ),
    "include of an absolute path outside the robot's directory": (
        {
            "robot/r.xacro": ROBOT.format(body='<xacro:include filename="TMP/outside/e.xacro"/>'),
            "outside/e.xacro": ROBOT.format(body=f'<a x="{ISSUE}"/>'),
        },
        True,
        "the include",
    ),
    "include of ../ outside the robot's directory": (
        {
            "robot/r.xacro": ROBOT.format(body='<xacro:include filename="../outside/e.xacro"/>'),
            "outside/e.xacro": ROBOT.format(body=f'<a x="{ISSUE}"/>'),
        },
        True,
        "the include",
    ),
    "$(find PKG) of a directory that does not contain the robot": (
        {
            "robot/r.xacro": ROBOT.format(
                body='<xacro:include filename="$(find outside)/e.xacro"/>'
            ),
            "outside/e.xacro": ROBOT.format(body="<a/>"),
        },
        False,
        "no directory named 'outside' contains the robot file",
    ),
    "$(env HOME)": (
        {"robot/r.xacro": ROBOT.format(body='<a x="$(env HOME)"/>')},
        False,
        "may not read environment variables",
    ),
    "$(optenv HOME)": (
        {"robot/r.xacro": ROBOT.format(body='<a x="$(optenv HOME)"/>')},
        False,
        "may not read environment variables",
    ),
    "$(cwd)": (
        {"robot/r.xacro": ROBOT.format(body='<a x="$(cwd)"/>')},
        False,
        "$(cwd) is not allowed",
    ),
    "getattr() with a string": (
        {"robot/r.xacro": ROBOT.format(body="${python.getattr(python.int, '__class__')}")},
        False,
        "'getattr' is not available",
    ),
    "str.format reaching attributes": (
        {
            "robot/r.xacro": ROBOT.format(
                body='<xacro:property name="f" value="{0.__class__.__base__}"/>'
                '<a x="${f.format(python.int)}"/>'
            )
        },
        False,
        "attribute 'format' of a str value is not allowed",
    ),
    "lambda": (
        {"robot/r.xacro": ROBOT.format(body="${(lambda: 0)()}")},
        False,
        "lambda is not allowed",
    ),
    "python.vars (the issue's entry point)": (
        {"robot/r.xacro": ROBOT.format(body="${python.vars(python.type)}")},
        False,
        "'vars' is not available",
    ),
    "a computed dunder key": (
        {"robot/r.xacro": ROBOT.format(body="${python.dict(a=1)['_' + '_class__']}")},
        False,
        "contains '__'",
    ),
    "a namespace's class through a dunder key": (
        {"robot/r.xacro": ROBOT.format(body="${python['__class__']}")},
        False,
        "contains '__'",
    ),
}


def _write(tmp_path: Path, files: dict[str, str]) -> Path:
    marker = tmp_path / "marker"
    for name, text in files.items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if text.startswith("-> "):
            path.symlink_to(text[3:])
        else:
            path.write_text(text.replace("MARKER", str(marker)).replace("TMP", str(tmp_path)))
    return tmp_path / "robot" / "r.xacro"


@pytest.mark.parametrize("case", list(CASES))
def test_hostile_xacro_is_refused_without_running_code(case, tmp_path, capsys):
    files, _, fragment = CASES[case]
    path = _write(tmp_path, files)
    with pytest.raises(XacroSandboxError) as info:
        expand(path)
    message = str(info.value)
    assert fragment in message and "\n" not in message
    assert info.value.path == str(path)
    assert not (tmp_path / "marker").exists()
    assert main(["urdf", "--robot", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and fragment in err, err
    assert not (tmp_path / "marker").exists()


@pytest.mark.parametrize("case", [c for c in CASES if CASES[c][1]])
def test_the_live_escapes_run_code_in_plain_xacro(case, tmp_path):
    """Without the sandbox these files do run code: the tests above can fail."""
    path = _write(tmp_path, CASES[case][0])
    code = "import sys, xacro; xacro.process_file(sys.argv[1])"
    subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, check=False)
    assert (tmp_path / "marker").exists()


def test_yaml_python_tags_are_not_constructed(tmp_path):
    marker = tmp_path / "marker"
    path = _write(tmp_path, {"robot/r.xacro": ROBOT.format(body="${xacro.load_yaml('c.yaml')}")})
    (path.parent / "c.yaml").write_text(f"x: !!python/object/apply:os.system ['touch {marker}']\n")
    with pytest.raises(XacroError, match="python/object/apply"):
        expand(path)
    assert not marker.exists()


def test_include_of_a_fifo_is_refused_without_blocking(tmp_path):
    path = _write(tmp_path, {"robot/r.xacro": ROBOT.format(body='<xacro:include filename="p"/>')})
    os.mkfifo(path.parent / "p")
    with pytest.raises(XacroSandboxError, match="is a FIFO"):
        expand(path, timeout=10)  # a blocked open would end in XacroTimeoutError instead


def _plain_xacro(path: Path, args: dict[str, str] | None = None) -> str:
    """The oracle: xacro's own expansion, in this process (trusted files only)."""
    import xacro

    return xacro.process_file(str(path), mappings=args or {}).toprettyxml(indent="  ")


def test_paper_arm_expands_exactly_as_plain_xacro():
    assert expand(DEFAULT_ROBOT) == _plain_xacro(DEFAULT_ROBOT)


LEGIT = """<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="scale" default="2"/>
  <xacro:property name="s" value="$(arg scale)"/>
  <xacro:property name="cfg" value="${xacro.load_yaml('cfg.yaml')}"/>
  <xacro:property name="names" value="${['x', 'y']}"/>
  <xacro:property name="f" value="%.3f"/>
  <xacro:include filename="part.xacro"/>
  <xacro:macro name="m" params="n:=1 *block">
    <link name="l${n}"><xacro:insert_block name="block"/></link>
  </xacro:macro>
  <xacro:m n="${int(s) + 1}"><inertial/></xacro:m>
  <a v="${pi / 2} ${cos(0.3)} ${math.atan2(1, 2)} ${radians(cfg.angle)} ${cfg['items'][1]}"/>
  <b v="${python.len(names)} ${max(1, 2)} ${sorted([3, 1])} ${'-'.join(names).upper()}"/>
  <c v="${f % 1.5} ${s * 3 if s > 1 else 0} ${not True or 2 ** 10} ${names[0:1]} ${-s // 3}"/>
  <d v="$(eval scale * 2)" w="${xacro.arg('scale')}" u="${dict(a=1).get('a')}"/>
  <xacro:if value="${s == 2}"><e/></xacro:if>
  <xacro:unless value="${s == 2}"><f/></xacro:unless>
  <link name="a"/>
</robot>
"""


def _package(tmp_path: Path, text: str) -> Path:
    (tmp_path / "pkg" / "urdf").mkdir(parents=True)
    robot = tmp_path / "pkg" / "urdf" / "r.xacro"
    robot.write_text(text)
    (robot.parent / "cfg.yaml").write_text("angle: 30\nitems: [1, 2.5]\n")
    (robot.parent / "part.xacro").write_text(ROBOT.format(body='<link name="p${1 + 1}"/>'))
    return robot


def test_legitimate_features_expand_exactly_as_plain_xacro(tmp_path):
    robot = _package(tmp_path, LEGIT)
    for args in ({}, {"scale": "3"}):
        assert expand(robot, args) == _plain_xacro(robot, args)


def test_find_resolves_to_the_enclosing_directory_of_that_name(tmp_path):
    """$(find pkg)/urdf/part.xacro from pkg/urdf/r.xacro is pkg/urdf/part.xacro (plain xacro
    would ask ROS's package index, absent here: the oracle is the relative include)."""
    found = _package(tmp_path / "a", LEGIT.replace('"part.xacro"', '"$(find pkg)/urdf/part.xacro"'))
    relative = _package(tmp_path / "b", LEGIT)
    assert expand(found).replace(str(found), "R") == _plain_xacro(relative).replace(
        str(relative), "R"
    )


def test_xacro_child_does_not_outlive_a_killed_parent(tmp_path):
    """The child dies with the process that started it (PR_SET_PDEATHSIG), even when its own
    expression never ends."""
    path = _write(tmp_path, {"robot/r.xacro": ROBOT.format(body="${9**9**9}")})
    pids = tmp_path / "pids"
    code = (
        "import os, sys, threading, time\n"
        "from hydromanip.model._xacro import expand\n"
        "threading.Thread(target=expand, args=(sys.argv[1],), daemon=True).start()\n"
        "time.sleep(3)\n"
        "tasks = f'/proc/{os.getpid()}/task'\n"
        "kids = [k for t in os.listdir(tasks)\n"
        "        for k in open(f'{tasks}/{t}/children').read().split()]\n"
        "open(sys.argv[2], 'w').write(' '.join(kids))\n"
        "os._exit(0)\n"
    )
    subprocess.run([sys.executable, "-c", code, str(path), str(pids)], check=True, timeout=60)
    kids = pids.read_text().split()
    assert kids, "the xacro child had not started"
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(Path(f"/proc/{k}").exists() for k in kids):
        time.sleep(0.1)
    assert not any(_alive(k) for k in kids)


def _alive(pid: str) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except OSError:
        return False
    return state != "Z"
