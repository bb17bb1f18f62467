"""The URDF checks take time proportional to the size of the tree, and still reject cycles and
links with two parents with the same messages, however deep the tree.

The time bound is 5 s for 10,000 links: the checks take about 0.2 s for that on a 2-core shared
machine, so the bound leaves a factor of 25 for a slower or busier CPU, while a check that grows
with the square of the depth (10^8 steps) or its cube (the earlier one: 4 s for 1,000 links, so
hours for 10,000) cannot meet it.
"""

from __future__ import annotations

import time

from hydromanip.errors import URDFError
from hydromanip.model.robot import robot_from_urdf
from hydromanip.model.validate import PINOCCHIO_MAX_DEPTH, validate_urdf

N = 10_000
SECONDS = 5.0

REVOLUTE = (
    '<joint name="j0" type="revolute"><parent link="l0"/><child link="l1"/><axis xyz="0 0 1"/>'
    '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
)
MASSIVE = (
    '<link name="l1"><inertial><mass value="1"/>'
    '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>'
)


def _fixed(name: str, parent: str, child: str) -> str:
    return (
        f'<joint name="{name}" type="fixed"><parent link="{parent}"/><child link="{child}"/>'
        '<origin xyz="0.001 0 0"/></joint>'
    )


def chain(n: int, extra: str = "", extra_links: tuple[str, ...] = ()) -> str:
    """A revolute joint l0 -> l1, then fixed joints l1 -> l2 -> ... -> l(n), then ``extra``."""
    links = ['<link name="l0"/>', MASSIVE]
    links += [f'<link name="l{i}"/>' for i in range(2, n + 1)]
    links += [f'<link name="{name}"/>' for name in extra_links]
    joints = [REVOLUTE] + [_fixed(f"j{i}", f"l{i}", f"l{i + 1}") for i in range(1, n)]
    return f'<robot name="chain">{"".join(links)}{"".join(joints)}{extra}</robot>'


def _timed(func, *args, **kwargs):
    start = time.perf_counter()
    try:
        return func(*args, **kwargs), time.perf_counter() - start
    except URDFError as exc:
        return exc, time.perf_counter() - start


def test_a_chain_of_10000_links_validates_in_linear_time():
    root, seconds = _timed(validate_urdf, chain(N), "chain.urdf")
    assert not isinstance(root, Exception), root
    assert len(root.findall("link")) == N + 1
    assert seconds < SECONDS


def test_a_cycle_of_10000_links_is_rejected_in_linear_time():
    text = chain(N, _fixed("back", f"l{N}", "l0"))
    error, seconds = _timed(validate_urdf, text, "ring.urdf")
    assert isinstance(error, URDFError)
    # the walk up from l0 (the first link of the file) goes l0 <- l(N) <- ... <- l1 <- l0
    ring = " -> ".join(["l0", *(f"l{i}" for i in range(1, N + 1)), "l0"])
    assert str(error) == (
        f"ring.urdf: link 'l0': the joints form a cycle ({ring}); "
        "a URDF is a tree: remove one joint of the cycle"
    )
    assert seconds < SECONDS


def test_a_small_cycle_beside_a_deep_chain_is_named():
    cycle = _fixed("c01", "c0", "c1") + _fixed("c12", "c1", "c2") + _fixed("c20", "c2", "c0")
    error, seconds = _timed(validate_urdf, chain(N, cycle, ("c0", "c1", "c2")), "c.urdf")
    assert str(error) == (
        "c.urdf: link 'c0': the joints form a cycle (c0 -> c1 -> c2 -> c0); "
        "a URDF is a tree: remove one joint of the cycle"
    )
    assert (error.element, error.name) == ("link", "c0")
    assert seconds < SECONDS


def test_a_link_with_two_parents_at_the_end_of_a_deep_chain_is_named():
    error, seconds = _timed(validate_urdf, chain(N, _fixed("twice", "l0", f"l{N}")), "t.urdf")
    assert str(error) == (
        f"t.urdf: link 'l{N}': it is the child of two joints ('j{N - 1}' and 'twice'); "
        "a link has one parent joint: remove or re-parent one of them"
    )
    assert seconds < SECONDS


def test_a_tree_deeper_than_pinocchio_can_parse_is_refused_with_one_line():
    """Pinocchio's parser overflows the stack (a segmentation fault) some thousands of levels
    deep: the model layer refuses such a tree before Pinocchio sees it."""
    error, seconds = _timed(robot_from_urdf, chain(N), "deep.urdf")
    assert isinstance(error, URDFError)
    assert f"link 'l{N}': it is {N} joints below the root link" in str(error)
    assert f"deeper than the {PINOCCHIO_MAX_DEPTH} hydromanip accepts" in str(error)
    assert seconds < SECONDS


def test_a_tree_as_deep_as_the_limit_loads():
    depth = PINOCCHIO_MAX_DEPTH
    robot = robot_from_urdf(chain(depth), "deep.urdf")
    assert robot.model.nv == 1
    # depth + 1 body frames, depth joint frames and Pinocchio's universe
    assert robot.model.nframes == 2 * depth + 2
