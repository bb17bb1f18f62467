"""The standalone page stays light: key frames at a display rate (capped), each mesh embedded
once, the commands compressed."""

from __future__ import annotations

import base64
import json
import re
import zlib
from pathlib import Path

import numpy as np
import pytest

from hydromanip.viz.scene import (
    FPS,
    MAX_FRAMES,
    frame_indices,
    material,
    mesh_file,
    pack,
    page_pieces,
    scene_object,
    set_object,
    static_html,
)


@pytest.mark.parametrize(("seconds", "rate"), [(8.0, 500.0), (200.0, 500.0), (1000.0, 50.0)])
def test_key_frames_follow_the_display_rate_up_to_the_cap(seconds, rate):
    t = np.arange(round(seconds * rate) + 1) / rate
    idx = frame_indices(t)
    assert idx[0] == 0 and idx[-1] == len(t) - 1 and np.all(np.diff(idx) > 0)
    expected = min(round(seconds * FPS) + 1, MAX_FRAMES)
    assert expected - 1 <= len(idx) <= expected
    # evenly spaced in time: every gap within one sample of the mean gap
    gaps = np.diff(t[idx])
    assert np.ptp(gaps) <= 1 / rate + 1e-9


def test_a_mesh_used_twice_is_embedded_once_and_every_command_is_rebuilt(tmp_path):
    obj = tmp_path / "part.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n" * 2000)
    count = iter(range(100))

    def ids() -> str:
        return f"id-{next(count)}"

    commands = [
        set_object(f"/meshcat/a/{k}", scene_object(ids, mesh_file(obj), material(0x808080)))
        for k in range(3)
    ] + [{"type": "set_property", "path": "/x", "property": "visible", "value": True}]
    pieces, lists = page_pieces(commands)
    for command, ks in zip(commands, lists, strict=True):
        assert b"".join(pieces[k] for k in ks) == pack(command)
    mesh = pack(mesh_file(obj)["data"])
    assert sum(p == mesh for p in pieces) == 1
    assert (
        sum(len(p) for p in pieces)
        < 1.2 * len(mesh) + sum(len(pack(c)) for c in commands[3:]) + 3 * 1000
    )  # each command's own bytes: ~1 kB of object metadata

    html = static_html(commands)
    payload = re.search(r'var payload = "([A-Za-z0-9+/=]*)";', html).group(1)
    assert zlib.decompress(base64.b64decode(payload)) == b"".join(pieces)
    assert json.loads(re.search(r"var commands = (\[.*?\]);\n", html).group(1)) == lists


#: The budget of an example-robot-data arm's page [bytes] and of its first frame [s].
PAGE_BUDGET = 5_000_000
FIRST_FRAME_BUDGET = 20.0


@pytest.fixture(scope="module")
def ur5_page(tmp_path_factory):
    """The standalone page of ``hydromanip run --robot ur5`` (meshes: 6.6 MB of COLLADA)."""
    from hydromanip.cli import main

    out = tmp_path_factory.mktemp("ur5")
    assert main(["run", "--robot", "ur5", "--no-viewer", "--quiet", "--out", str(out)]) == 0
    return out / "ellipsoids.html"


def test_the_page_of_an_example_robot_data_arm_fits_its_budget(ur5_page):
    assert ur5_page.stat().st_size <= PAGE_BUDGET


def test_the_page_of_an_example_robot_data_arm_renders_in_time(ur5_page):
    import importlib.util
    import time

    spec = importlib.util.spec_from_file_location(
        "make_screenshot", Path(__file__).resolve().parents[1] / "scripts" / "make_screenshot.py"
    )
    shot = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(shot)
    if shot.find_chromium() is None:
        pytest.skip("headless Chromium is not installed (apt-get install -y chromium)")
    with shot.Chromium(timeout=FIRST_FRAME_BUDGET) as browser:
        start = time.monotonic()
        browser.open(ur5_page.as_uri())  # waits until every command has run
        elapsed = time.monotonic() - start
        picture = browser.screenshot()
    assert elapsed <= FIRST_FRAME_BUDGET
    assert len(picture) > 10_000  # a PNG of a drawn scene, not an empty one


@pytest.fixture(scope="module")
def z1_page(tmp_path_factory):
    """The page of ``hydromanip run --robot z1`` at the frame cap (15 laps of 4 s: 60 s at 30
    frames a second): its meshes are 21 MB of COLLADA, the heaviest of example-robot-data's
    arms, so they are reduced."""
    from hydromanip.cli import main

    out = tmp_path_factory.mktemp("z1")
    argv = ["run", "--robot", "z1", "--laps", "15", "--rate", "50", "--no-viewer", "--quiet"]
    assert main([*argv, "--out", str(out)]) == 0
    return out / "ellipsoids.html"


def test_the_page_of_an_arm_with_heavy_meshes_fits_its_budget_at_the_frame_cap(z1_page):
    assert z1_page.stat().st_size <= PAGE_BUDGET
    payload = re.search(r'var payload = "([A-Za-z0-9+/=]*)";', z1_page.read_text()).group(1)
    data = zlib.decompress(base64.b64decode(payload))
    assert b"_meshfile_geometry" not in data and b"BufferGeometry" in data  # reduced meshes


def test_a_reduced_mesh_keeps_its_shape_within_its_budget():
    """A finely tessellated sphere (81920 triangles) reduced to 2000: the closed form is the
    oracle. Quadric decimation keeps every vertex near the surface it removes triangles from;
    each merged vertex goes where the planes of its triangles meet, off the sphere by a few
    sagittas of its edges (~0.12 R long at 2000 triangles: ~0.2 % of R each), so within 2 % of
    R. Its normals (area-weighted over the uneven triangles left) point outwards everywhere,
    radially on average: inward ones would draw the mesh dark."""
    import trimesh

    from hydromanip.viz.meshes import reduced

    sphere = trimesh.creation.icosphere(subdivisions=6, radius=0.2)
    v, f, n = reduced(np.asarray(sphere.vertices), np.asarray(sphere.faces), 2000)
    assert len(f) <= 2000 and len(f) >= 1500
    r = np.linalg.norm(v, axis=1)
    np.testing.assert_allclose(r, 0.2, rtol=0.02)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, rtol=1e-6)
    radial = np.einsum("ij,ij->i", n, v / r[:, None])
    assert radial.min() > np.cos(np.radians(40)) and radial.mean() > 0.99
    same = reduced(np.asarray(sphere.vertices), np.asarray(sphere.faces), 10**6)
    assert len(same[1]) == len(sphere.faces)  # within its budget: as it is


def test_a_mesh_is_reduced_in_place():
    """The reduced geometry of a real arm's mesh (z1's first link, as Pinocchio loaded it)
    spans the same box: decimation moves the outline by a fraction of a triangle's size."""
    import warnings

    import pinocchio as pin

    from hydromanip.model.robot import load_robot
    from hydromanip.viz.meshes import reduced, triangles

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = load_robot("z1")
    model = pin.buildModelFromXML(robot.urdf)
    dirs = [str(d) for p in robot.package_dirs for d in (Path(p), Path(p).parent)]  # package://
    geom = pin.buildGeomFromUrdfString(model, robot.urdf, pin.GeometryType.VISUAL, None, dirs)
    mesh = max((g for g in geom.geometryObjects if g.meshPath), key=lambda g: g.geometry.num_tris)
    v0, f0 = triangles(mesh.geometry)
    v, _, _ = reduced(v0, f0, len(f0) // 10)
    extent = np.ptp(v0, axis=0)
    np.testing.assert_allclose(v.min(axis=0), v0.min(axis=0), atol=0.02 * extent.max())
    np.testing.assert_allclose(v.max(axis=0), v0.max(axis=0), atol=0.02 * extent.max())
