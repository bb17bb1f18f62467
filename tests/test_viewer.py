"""Tests of the 3D view without a browser: scene data, the drawn ellipsoids against an
independent SVD, the arm and cylinders, the standalone page, and the Meshcat server's lifecycle
(taken port, dead server, cleanup at exit). The real-browser checks are in test_browser.py."""

from __future__ import annotations

import base64
import contextlib
import json
import os
import re
import select
import signal
import socket
import subprocess
import sys
import textwrap
import time
import urllib.request
import zlib
from pathlib import Path

import msgpack
import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from scipy.spatial.transform import Rotation

from hydromanip.errors import InputError, OutputError, ViewerError
from hydromanip.model.actuators import load_actuators
from hydromanip.model.arm import build_arm
from hydromanip.model.robot import DEFAULT_ACTUATORS, load_robot
from hydromanip.physics.trajectory import Circle
from hydromanip.studies.pipeline import analyse_circle
from hydromanip.viz.scene import (
    CAP,
    COLORS,
    ELLIPSOID_NAMES,
    HTML_FILE,
    MIN_RADIUS,
    ROOT,
    SCENE_FILE,
    TARGET_FRACTION,
    SceneData,
    arm_visuals,
    build_scene,
    characteristic_length,
    quaternions,
    static_html,
    write_html,
)

PY = sys.executable
CLI = "import sys; from hydromanip.cli import main; sys.exit(main(sys.argv[1:]))"


@pytest.fixture(scope="module")
def result():
    arm = build_arm(load_robot(), load_actuators(DEFAULT_ACTUATORS))
    return analyse_circle(arm, Circle(laps=1, rate=100.0))


@pytest.fixture(scope="module")
def data(result):
    return SceneData.from_result(result)


@pytest.fixture(scope="module")
def scene(data):
    return build_scene(data, trail=5)


def by_path(commands, kind):
    return {c["path"]: c for c in commands if c["type"] == kind}


def animation_of(commands) -> dict[str, dict[str, np.ndarray]]:
    """path -> track name -> (F, k) values, from the set_animation command."""
    (anim,) = [c for c in commands if c["type"] == "set_animation"]
    out = {}
    for a in anim["animations"]:
        out[a["path"]] = {
            t["name"]: np.array([k["value"] for k in t["keys"]]) for t in a["clip"]["tracks"]
        }
        out[a["path"]]["time"] = np.array([k["time"] for k in a["clip"]["tracks"][0]["keys"]])
        out[a["path"]]["fps"] = a["clip"]["fps"]
    return out


def matrix(cmd) -> np.ndarray:
    """The 4x4 matrix of a set_transform command (sent column-major)."""
    return np.array(cmd["matrix"]).reshape(4, 4).T


def keyed_transform(tracks, f) -> np.ndarray:
    """The transform the animation sets at key frame f: position, quaternion, scale."""
    T = np.eye(4)
    R = Rotation.from_quat(tracks[".quaternion"][f]).as_matrix()  # x, y, z, w
    scale = tracks[".scale"][f] if ".scale" in tracks else np.ones(3)
    T[:3, :3] = R * scale
    T[:3, 3] = tracks[".position"][f]
    return T


def oracle(result, k: int) -> dict[str, np.ndarray]:
    """The three mapping matrices at sample k, computed here independently."""
    J = result.kin.J[k]
    return {"MVE": J, "MFE": np.linalg.inv(J).T, "MPE_task": J @ np.linalg.inv(result.K_L[k])}


def assert_ellipsoid(T: np.ndarray, M: np.ndarray, scale: float, center: np.ndarray) -> None:
    """T = [U diag(scale * sigma) , center] with U a proper rotation, sigma, U from svd(M)."""
    U, s, _ = np.linalg.svd(M)
    A = T[:3, :3]
    d = np.linalg.norm(A, axis=0)
    R = A / d
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-9)  # a proper rotation
    np.testing.assert_allclose(np.sort(d), np.sort(scale * s), rtol=1e-9)
    # Same principal axes for the same radii: A A^T = U diag(scale s)^2 U^T.
    np.testing.assert_allclose(
        A @ A.T, U @ np.diag((scale * s) ** 2) @ U.T, atol=1e-9 * (scale * s.max()) ** 2
    )
    for j in range(3):  # each drawn axis is +-u_i with its own radius
        i = int(np.argmin(np.abs(scale * s - d[j])))
        assert abs(R[:, j] @ U[:, i]) == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(T[:3, 3], center, atol=1e-12)
    np.testing.assert_allclose(T[3], [0, 0, 0, 1])


# ---------------------------------------------------------------------------------------------
# Scene data
# ---------------------------------------------------------------------------------------------


def test_quaternions_equal_scipys_up_to_sign_and_stay_sign_continuous():
    """Eigen's matrix-to-quaternion (as the scene uses) against scipy's Rotation: the same
    rotation to 1e-15, unit, [x, y, z, w] order, and no sign flip between neighbours."""
    R = Rotation.random(500, random_state=3).as_matrix()
    R[1::2] = R[::2]  # neighbours equal: a flip there would be the sign rule's fault
    q = quaternions(R)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), R, rtol=0, atol=1e-15)
    ref = Rotation.from_matrix(R).as_quat()
    same = np.abs(np.einsum("ij,ij->i", q, ref))
    np.testing.assert_allclose(same, 1.0, rtol=0, atol=1e-15)
    assert (np.einsum("ij,ij->i", q[1:], q[:-1]) >= 0).all()


def test_scene_data_round_trip(tmp_path, data):
    path = data.save(tmp_path)
    assert path == tmp_path / SCENE_FILE
    assert [p.name for p in tmp_path.iterdir()] == [SCENE_FILE]  # no temporary left behind
    back = SceneData.load(tmp_path)
    for name in ("t", "q", "x", "x_ref", "J", "K_L", "base", "rod", "closed_length", "stroke"):
        np.testing.assert_array_equal(getattr(back, name), getattr(data, name))
    assert back.urdf == data.urdf and back.axes == (0, 1, 2)
    assert back.actuator_names == data.actuator_names == ("joint1", "joint2", "joint3")
    assert back.package_dirs == data.package_dirs and back.period == data.period
    np.testing.assert_array_equal(back.is_cylinder, [True, True, True])


def test_scene_data_load_errors(tmp_path, data):
    with pytest.raises(OutputError, match=r"scene.npz does not exist; run .*run_circle.py"):
        SceneData.load(tmp_path / "nothing")
    (tmp_path / SCENE_FILE).write_bytes(b"not a zip")
    with pytest.raises(OutputError, match="cannot read"):
        SceneData.load(tmp_path)
    data.save(tmp_path)
    with np.load(tmp_path / SCENE_FILE) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["format_version"] = np.asarray(99)
    np.savez(tmp_path / SCENE_FILE, **arrays)
    with pytest.raises(OutputError, match="format 99"):
        SceneData.load(tmp_path)


# ---------------------------------------------------------------------------------------------
# The ellipsoids drawn are those of J, J^-T and J K^-1
# ---------------------------------------------------------------------------------------------


def test_ellipsoid_transforms_equal_the_svd(result, data, scene):
    anim = animation_of(scene.commands)
    first = by_path(scene.commands, "set_transform")
    F = len(scene.frame_index)
    assert scene.duration * scene.fps <= F  # real time at the display rate
    target = TARGET_FRACTION * characteristic_length(data)
    for name in ELLIPSOID_NAMES:
        path = f"{ROOT}/ellipsoids/{name}/at_end_effector"
        tracks = anim[path]
        assert tracks["fps"] == scene.fps
        # Key times are the samples' own times: the animation runs in real time.
        t = result.traj.t[scene.frame_index] - result.traj.t[0]
        np.testing.assert_allclose(tracks["time"] / scene.fps, t, atol=1e-12)
        for f in sorted({0, 1, F // 3, F // 2, 2 * F // 3, F - 1}):
            k = int(scene.frame_index[f])
            M = oracle(result, k)[name]
            s = np.linalg.svd(M, compute_uv=False) * scene.scales[name]
            assert s.min() > MIN_RADIUS and s.max() < CAP * target  # no clamping here
            assert_ellipsoid(keyed_transform(tracks, f), M, scene.scales[name], result.kin.x[k])
        # The transform sent before the animation plays, scale baked in: frame 0.
        k0 = int(scene.frame_index[0])
        assert_ellipsoid(
            matrix(first[path]), oracle(result, k0)[name], scene.scales[name], result.kin.x[k0]
        )


def test_trail_ellipsoids_equal_the_svd_at_evenly_spaced_points(result, data, scene):
    first = by_path(scene.commands, "set_transform")
    assert len(scene.trail_index) == 5
    k = scene.trail_index
    gaps = np.linalg.norm(np.diff(result.kin.x[np.append(k, k[0])], axis=0), axis=1)
    np.testing.assert_allclose(gaps, gaps.mean(), rtol=0.05)  # evenly spaced round the circle
    for name in ELLIPSOID_NAMES:
        for j, kj in enumerate(k):
            T = matrix(first[f"{ROOT}/ellipsoids/{name}/trail/{j:03d}"])
            assert_ellipsoid(T, oracle(result, int(kj))[name], scene.scales[name], result.kin.x[kj])


def test_scales_are_readable_and_stated_in_the_legend(data, scene):
    target = TARGET_FRACTION * characteristic_length(data)
    for name in ELLIPSOID_NAMES:
        s = scene.scales[name]
        mantissa = s / 10 ** np.floor(np.log10(s))
        assert round(mantissa, 9) in (1.0, 2.0, 5.0)  # a round number for the legend
    mid = int(scene.frame_index[len(scene.frame_index) // 2])
    sizes = []
    for name in ELLIPSOID_NAMES:
        M = {"MVE": data.J[mid], "MFE": np.linalg.inv(data.J[mid]).T}.get(name)
        if M is None:
            M = data.J[mid] @ np.linalg.inv(data.K_L[mid])
        sizes.append(np.linalg.svd(M, compute_uv=False).max() * scene.scales[name])
    # All three drawn at comparable sizes, close to the target.
    assert all(0.3 * target < s < 3 * target for s in sizes)
    text = "\n".join(scene.legend)
    for name in ELLIPSOID_NAMES:
        assert f"{name} (" in text and f"drawn as {scene.scales[name]:.3g} m" in text
    legend3d = [c["object"]["textures"][0]["text"] for c in scene.legend_commands if "object" in c]
    assert any(f"{scene.scales['MPE_task']:.3g} m" in t for t in legend3d)


def test_scale_override(result, data):
    sc = build_scene(data, scales={"MVE": 0.3, "MFE": 0.01, "MPE_task": 100.0})
    assert sc.scales == {"MVE": 0.3, "MFE": 0.01, "MPE_task": 100.0}
    tracks = animation_of(sc.commands)[f"{ROOT}/ellipsoids/MFE/at_end_effector"]
    k = int(sc.frame_index[5])
    assert_ellipsoid(keyed_transform(tracks, 5), oracle(result, k)["MFE"], 0.01, result.kin.x[k])
    assert any("drawn as 0.3 m" in line for line in sc.legend)
    for bad in ({"MVE": 0.0}, {"MVE": float("nan")}, {"XYZ": 1.0}):
        with pytest.raises(InputError):
            build_scene(data, scales=bad)
    with pytest.raises(InputError, match="trail"):
        build_scene(data, trail=-1)


def test_each_ellipsoid_has_its_own_node_and_colour(scene):
    objects = by_path(scene.commands, "set_object")
    colours = set()
    for name in ELLIPSOID_NAMES:
        obj = objects[f"{ROOT}/ellipsoids/{name}/at_end_effector"]["object"]
        assert obj["geometries"][0]["type"] == "SphereGeometry"
        assert obj["geometries"][0]["radius"] == 1.0  # a unit sphere: the transform shapes it
        assert obj["materials"][0]["color"] == COLORS[name]
        assert obj["materials"][0]["transparent"] is True
        colours.add(obj["materials"][0]["color"])
    assert len(colours) == 3


# ---------------------------------------------------------------------------------------------
# The arm, the cylinders and the paths
# ---------------------------------------------------------------------------------------------


def test_arm_visuals_follow_the_joints(result, scene):
    objects = by_path(scene.commands, "set_object")
    anim = animation_of(scene.commands)
    arm = [p for p in objects if p.startswith(f"{ROOT}/arm/")]
    assert sorted(p.rsplit("/", 1)[1] for p in arm) == [
        "base_link_0",
        "link1_0",
        "link2_0",
        "link3_0",
    ]
    model = result.arm.model
    mdata = model.createData()
    path = f"{ROOT}/arm/link2_0"
    obj = objects[path]["object"]
    geo = obj["geometries"][0]
    assert geo["type"] == "CylinderGeometry"
    assert geo["height"] == pytest.approx(0.549) and geo["radiusTop"] == pytest.approx(0.03)
    # meshcat's cylinder axis is y; the object's own matrix turns it onto the URDF's z.
    shape = np.array(obj["object"]["matrix"]).reshape(4, 4).T
    np.testing.assert_allclose(shape[:3, :3] @ [0, 1, 0], [0, 0, 1], atol=1e-12)
    j2, j3 = model.getJointId("joint2"), model.getJointId("joint3")
    for f in (0, len(scene.frame_index) // 2, len(scene.frame_index) - 1):
        k = int(scene.frame_index[f])
        pin.forwardKinematics(model, mdata, result.traj.q[k])
        p2, p3 = mdata.oMi[j2].translation, mdata.oMi[j3].translation
        T = keyed_transform(anim[path], f)
        np.testing.assert_allclose(T[:3, 3], (p2 + p3) / 2, atol=1e-9)  # link 2's middle
        axis = T[:3, :3] @ shape[:3, :3] @ [0, 1, 0]
        np.testing.assert_allclose(
            np.cross(axis, (p3 - p2) / np.linalg.norm(p3 - p2)), 0, atol=1e-9
        )


def test_cylinders_slide_between_their_pins(result, scene):
    objects = by_path(scene.commands, "set_object")
    anim = animation_of(scene.commands)
    for i, joint in enumerate(("joint1", "joint2", "joint3")):
        barrel = objects[f"{ROOT}/cylinders/{joint}/barrel"]["object"]["geometries"][0]["height"]
        rod = objects[f"{ROOT}/cylinders/{joint}/rod"]["object"]["geometries"][0]["height"]
        overlaps = []
        for f in range(0, len(scene.frame_index), 7):
            k = int(scene.frame_index[f])
            base, tip = result.kin.base[k, i], result.kin.rod[k, i]
            L = np.linalg.norm(tip - base)
            assert pytest.approx(result.kin.L[k, i], abs=1e-12) == L
            u = (tip - base) / L
            Tb = keyed_transform(anim[f"{ROOT}/cylinders/{joint}/barrel"], f)
            Tr = keyed_transform(anim[f"{ROOT}/cylinders/{joint}/rod"], f)
            np.testing.assert_allclose(Tb[:3, :3] @ [0, 1, 0], u, atol=1e-9)  # along the pins
            np.testing.assert_allclose(Tr[:3, :3] @ [0, 1, 0], u, atol=1e-9)
            np.testing.assert_allclose(Tb[:3, 3] - u * barrel / 2, base, atol=1e-9)  # on the base
            np.testing.assert_allclose(Tr[:3, 3] + u * rod / 2, tip, atol=1e-9)  # on the rod pin
            overlaps.append(barrel + rod - L)
        assert min(overlaps) > 0  # the rod stays in the barrel
        assert np.ptp(overlaps) > 1e-3  # and slides as the joint moves


def test_paths_and_end_effector(result, scene):
    objects = by_path(scene.commands, "set_object")
    assert objects[f"{ROOT}/path/reference"]["object"]["object"]["type"] == "Line"
    traced = objects[f"{ROOT}/path/traced"]["object"]["geometries"][0]
    assert traced["type"] == "BufferGeometry" and "index" in traced["data"]
    pos = np.frombuffer(traced["data"]["attributes"]["position"]["array"].data, np.float32)
    pos = pos.reshape(-1, 3)
    # The tube surrounds the traced path.
    dist = np.linalg.norm(pos[:, None] - result.kin.x[None, ::10], axis=2).min(axis=1)
    assert dist.max() < 0.02
    ref = objects[f"{ROOT}/path/reference"]["object"]["geometries"][0]
    ref_pos = np.frombuffer(ref["data"]["attributes"]["position"]["array"].data, np.float32)
    ref_pos = ref_pos.reshape(-1, 3)
    np.testing.assert_allclose(np.linalg.norm(ref_pos - [0.8, 0, 0], axis=1), 0.08, atol=1e-6)
    ee = animation_of(scene.commands)[f"{ROOT}/path/end_effector"][".position"]
    np.testing.assert_allclose(ee, result.kin.x[scene.frame_index], atol=1e-12)


MESH_URDF = """<?xml version="1.0"?>
<robot name="meshy">
  <link name="base">
    <visual><geometry><mesh filename="{obj}" scale="2 2 2"/></geometry>
      <material name="m"><color rgba="0 0 1 1"/></material></visual>
    <visual><geometry><box size="0.1 0.2 0.3"/></geometry></visual>
  </link>
  <link name="tip">
    <visual><geometry><mesh filename="{stl}"/></geometry></visual>
    <visual><origin xyz="0.5 0 0"/><geometry><sphere radius="0.05"/></geometry></visual>
  </link>
  <joint name="j" type="revolute"><parent link="base"/><child link="tip"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
</robot>
"""

STL = (
    b"\0" * 80
    + (1).to_bytes(4, "little")
    + np.array([0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0], np.float32).tobytes()
    + b"\0\0"
)


def fake_data(urdf: str, N: int = 5) -> SceneData:
    t = np.arange(N) * 0.1
    q = np.linspace(0, 0.5, N)[:, None]
    x = np.column_stack([0.5 * np.cos(q[:, 0]), 0.5 * np.sin(q[:, 0]), np.zeros(N)])
    J = np.zeros((N, 3, 1))
    J[:, 0, 0], J[:, 1, 0] = -x[:, 1], x[:, 0]
    return SceneData(
        t=t,
        q=q,
        x=x,
        x_ref=x,
        J=J,
        axes=(0, 1, 2),
        K_L=np.full((N, 1, 1), 100.0),
        base=np.zeros((N, 1, 3)),
        rod=np.zeros((N, 1, 3)),
        is_cylinder=np.array([False]),
        closed_length=np.zeros(1),
        stroke=np.ones(1),
        cap_area=np.ones(1),
        annulus_area=np.ones(1),
        actuator_names=("j",),
        urdf=urdf,
        package_dirs=(),
        source="meshy.urdf",
        period=1.0,
    )


def test_urdf_meshes_boxes_and_spheres(tmp_path):
    obj = tmp_path / "part.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    stl = tmp_path / "part.stl"
    stl.write_bytes(STL)
    data = fake_data(MESH_URDF.format(obj=obj, stl=stl))
    from hydromanip.viz.scene import _Ids

    visuals = arm_visuals(data, np.arange(5), _Ids())
    kinds = {v.name: v.obj["geometries"][0] for v in visuals}
    assert len(kinds) == 4
    meshes = [g for g in kinds.values() if g["type"] == "_meshfile_geometry"]
    assert sorted(g["format"] for g in meshes) == ["obj", "stl"]
    obj_vis = next(v for v in visuals if v.obj["geometries"][0].get("format") == "obj")
    shape = np.array(obj_vis.obj["object"]["matrix"]).reshape(4, 4).T
    np.testing.assert_allclose(np.diag(shape), [2, 2, 2, 1])  # the URDF's mesh scale
    assert obj_vis.obj["materials"][0]["color"] == 0x0000FF
    assert {g["type"] for g in kinds.values()} >= {"BoxGeometry", "SphereGeometry"}
    sphere_vis = next(v for v in visuals if v.obj["geometries"][0]["type"] == "SphereGeometry")
    np.testing.assert_allclose(
        sphere_vis.poses[:, :3, 3],
        0.5 * np.column_stack([np.cos(data.q[:, 0]), np.sin(data.q[:, 0]), np.zeros(5)]),
        atol=1e-12,
    )
    # The whole scene, with the 1-joint arm's flat ellipsoids, builds and packs.
    sc = build_scene(data)
    static_html(sc.commands, sc.legend)


def test_missing_mesh_warns_and_draws_the_joints(tmp_path):
    data = fake_data(MESH_URDF.format(obj=tmp_path / "gone.obj", stl=tmp_path / "gone.stl"))
    from hydromanip.viz.scene import _Ids

    with pytest.warns(UserWarning, match="visuals cannot be loaded"):
        visuals = arm_visuals(data, np.arange(5), _Ids())
    assert [v.name for v in visuals] == ["j"]


def test_planar_task_draws_flat_ellipsoids(data):
    """A task in x-z (a planar arm): the ellipsoids are ellipses in that plane."""
    import dataclasses

    planar = dataclasses.replace(data, J=data.J[:, [0, 2]], axes=(0, 2))
    sc = build_scene(planar)
    tracks = animation_of(sc.commands)[f"{ROOT}/ellipsoids/MFE/at_end_effector"]
    T = keyed_transform(tracks, 3)
    thin = np.argmin(np.linalg.norm(T[:3, :3], axis=0))
    assert np.linalg.norm(T[:3, thin]) == pytest.approx(MIN_RADIUS)
    assert abs(T[1, thin]) == pytest.approx(MIN_RADIUS)  # flat across y, the missing axis


# ---------------------------------------------------------------------------------------------
# The wire format is Meshcat's own
# ---------------------------------------------------------------------------------------------


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # meshcat imports zmq.eventloop
def test_commands_are_what_meshcat_sends():
    import meshcat.animation as ma
    import meshcat.commands as mc
    import meshcat.geometry as mg
    from meshcat.path import Path as MPath

    from hydromanip.viz import scene as sc

    def strip(d):
        if isinstance(d, dict):
            return {k: strip(v) for k, v in d.items() if k not in ("uuid", "geometry", "material")}
        if isinstance(d, list):
            return [strip(v) for v in d]
        return d

    T = np.eye(4)
    T[:3, 3] = [1, 2, 3]
    T[:3, :3] = Rotation.from_euler("xyz", [0.1, 0.2, 0.3]).as_matrix() * 2.0
    ours = sc.set_transform("/meshcat/a/b", T)
    theirs = mc.SetTransform(T, MPath(("meshcat", "a", "b"))).lower()
    assert ours == theirs
    assert (
        sc.set_property("/Background", "top_color", [1, 1, 1])
        == mc.SetProperty("top_color", [1, 1, 1], MPath(("Background",))).lower()
    )
    box = mc.SetObject(
        mg.Box([1, 2, 3]),
        mg.MeshPhongMaterial(color=0xFF0000, opacity=0.5),
        MPath(("meshcat", "x")),
    ).lower()
    mine = sc.set_object(
        "/meshcat/x", sc.scene_object(sc._Ids(), sc.box([1, 2, 3]), sc.material(0xFF0000, 0.5))
    )
    assert strip(mine) == strip(box)
    line = mg.Line(mg.PointsGeometry(np.arange(6.0).reshape(3, 2)), mg.LineBasicMaterial())
    mine = sc.scene_object(
        sc._Ids(),
        sc.buffer_geometry(np.arange(6.0).reshape(3, 2).T),
        sc.material(0xFFFFFF, kind="LineBasicMaterial"),
        kind="Line",
    )
    assert umsgpack.packb(strip(mine), ext_handlers=AS_UMSGPACK) == umsgpack.packb(
        strip(line.lower())
    )
    cyl = strip(mg.Cylinder(0.5, 0.1).lower({}))
    assert strip(sc.cylinder(0.5, 0.1)) == cyl | {"radialSegments": 32}
    # Animation: meshcat keys position and quaternion per frame, as we do (plus our scale).
    anim = ma.Animation()
    frame = ma.AnimationFrameVisualizer(anim, MPath(("meshcat", "a")), 3)
    R = Rotation.from_euler("z", 0.4).as_matrix()
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, [1, 2, 3]
    frame.set_transform(T)
    theirs = mc.SetAnimation(anim, play=True, repetitions=1).lower()
    tracks = [
        sc._track("position", "vector3", [3], [[1, 2, 3]]),
        sc._track("quaternion", "quaternion", [3], sc.quaternions(R[None])),
    ]
    ours = sc.set_animation({"/meshcat/a": tracks}, 30, play=True, repetitions=1)
    assert ours["options"] == theirs["options"] and ours["path"] == theirs["path"]
    (a,) = theirs["animations"]
    assert ours["animations"][0]["path"] == a["path"]
    assert ours["animations"][0]["clip"]["fps"] == a["clip"]["fps"]
    for mine_t, their_t in zip(
        ours["animations"][0]["clip"]["tracks"], a["clip"]["tracks"], strict=True
    ):
        assert mine_t["name"] == their_t["name"] and mine_t["type"] == their_t["type"]
        np.testing.assert_allclose(mine_t["keys"][0]["value"], their_t["keys"][0]["value"])
        assert mine_t["keys"][0]["time"] == their_t["keys"][0]["time"]


# ---------------------------------------------------------------------------------------------
# The standalone page
# ---------------------------------------------------------------------------------------------


#: Our typed arrays (msgpack's ExtType) as Meshcat's own packer (umsgpack) writes them.
AS_UMSGPACK = {msgpack.ExtType: lambda e: umsgpack.Ext(e.code, e.data)}


def embedded_bytes(html: str) -> list[bytes]:
    """The msgpack bytes of each command of a page, read as its script reads them."""
    payload = re.search(r'var payload = "([A-Za-z0-9+/=]*)";', html).group(1)
    pieces = json.loads(re.search(r"var pieces = (\[.*?\]);\n", html, re.S).group(1))
    lists = json.loads(re.search(r"var commands = (\[.*?\]);\n", html, re.S).group(1))
    data = zlib.decompress(base64.b64decode(payload))
    return [b"".join(data[pieces[k][0] : sum(pieces[k])] for k in ks) for ks in lists]


def embedded_commands(html: str) -> list[dict]:
    return [umsgpack.unpackb(b) for b in embedded_bytes(html)]


def test_standalone_page_embeds_scene_and_animation(tmp_path, scene):
    path = write_html(tmp_path / HTML_FILE, scene)
    html = path.read_text()
    assert "MeshCat.Viewer" in html and len(html) > 800_000  # meshcat's viewer script is inside
    assert not re.search(r"<script[^>]+src=|<link[^>]+href=|<iframe", html)  # nothing to fetch
    cmds = embedded_commands(html)
    assert len(cmds) == len(scene.commands)
    # The very same commands, in the very bytes Meshcat's own packer writes with its floats at
    # single precision (as pack() writes them)
    single = {"ext_handlers": AS_UMSGPACK, "force_float_precision": "single"}
    assert embedded_bytes(html) == [umsgpack.packb(c, **single) for c in cmds]
    assert umsgpack.packb(cmds, **single) == umsgpack.packb(scene.commands, **single)
    anim = animation_of(cmds)
    for name in ELLIPSOID_NAMES:
        assert {".position", ".quaternion", ".scale"} <= set(
            anim[f"{ROOT}/ellipsoids/{name}/at_end_effector"]
        )
    for line in scene.legend:
        assert line.split(":")[0] in html  # the legend, with the scales
    assert [p.name for p in tmp_path.iterdir()] == [HTML_FILE]


# ---------------------------------------------------------------------------------------------
# The command line: --no-viewer, not a terminal, view
# ---------------------------------------------------------------------------------------------

NO_MESHCAT = (
    "import sys; "
    "from hydromanip.cli import run_circle_main; rc = run_circle_main(sys.argv[1:]); "
    "bad = [m for m in sys.modules if m.split('.')[0] in ('meshcat', 'zmq', 'tornado')]; "
    "print('LOADED', bad); sys.exit(rc)"
)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    proc = subprocess.run(
        [
            PY,
            "-c",
            NO_MESHCAT,
            "--no-viewer",
            "--laps",
            "1",
            "--rate",
            "100",
            "--out",
            str(out),
            "--trail",
            "4",
        ],
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    return out, proc.stdout


def test_no_viewer_never_loads_meshcat_and_still_writes_the_page(run_dir):
    out, stdout = run_dir
    assert "LOADED []" in stdout
    assert (out / HTML_FILE).is_file() and (out / SCENE_FILE).is_file()
    cmds = embedded_commands((out / HTML_FILE).read_text())
    assert f"{ROOT}/ellipsoids/MPE_task/trail/003" in by_path(cmds, "set_object")
    assert "viewer" not in stdout.lower().replace("--no-viewer", "")


def test_not_a_terminal_starts_no_server(tmp_path):
    proc = subprocess.run(
        [PY, "-c", NO_MESHCAT, "--laps", "1", "--rate", "25", "--out", str(tmp_path), "--quiet"],
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "LOADED []" in proc.stdout  # no server, so no Meshcat
    assert (tmp_path / HTML_FILE).is_file()


def test_view_when_not_a_terminal(run_dir):
    out, _ = run_dir
    t0 = time.monotonic()
    proc = subprocess.run(
        [PY, "-c", CLI, "view", str(out)],
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
        timeout=60,
    )
    assert proc.returncode == 0
    assert "not attached to a terminal" in proc.stdout and f"hydromanip view {out}" in proc.stdout
    assert time.monotonic() - t0 < 30


def test_view_without_a_run_is_a_one_line_error(tmp_path):
    proc = subprocess.run(
        [PY, "-c", CLI, "view", str(tmp_path / "none"), "--wait"],
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
        timeout=60,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "scene.npz does not exist" in proc.stderr
    assert "Traceback" not in proc.stderr


# ---------------------------------------------------------------------------------------------
# The server: taken port, dead server, cleanup
# ---------------------------------------------------------------------------------------------


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    status = Path(f"/proc/{pid}/status")
    return not (status.exists() and "State:\tZ" in status.read_text())


def wait_dead(pid: int, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not alive(pid):
            return True
        time.sleep(0.1)
    return False


def test_server_serves_the_scene_and_stops(scene):
    from hydromanip.viz.viewer import MeshcatClient, MeshcatServer, send_scene

    port = free_port()
    with MeshcatServer(port) as server:
        assert server.web_url == f"http://127.0.0.1:{port}/static/"
        client = MeshcatClient(server.zmq_url)
        assert client.web_url == server.web_url
        send_scene(client, scene.commands)
        page = urllib.request.urlopen(server.web_url, timeout=5).read().decode()
        assert "MeshCat.Viewer" in page
        client.close()
        pid = server.proc.pid
    assert wait_dead(pid, 5)
    with socket.socket() as s:  # nothing listens there any more
        assert s.connect_ex(("127.0.0.1", port)) != 0


def test_taken_port_is_a_clear_error(tmp_path):
    from hydromanip.viz.viewer import MeshcatServer

    with socket.socket() as busy:
        busy.bind(("", 0))
        busy.listen()
        port = busy.getsockname()[1]
        t0 = time.monotonic()
        with pytest.raises(ViewerError, match=rf"port {port} is already in use.*--viewer-port"):
            MeshcatServer(port)
        assert time.monotonic() - t0 < 20
    with pytest.raises(ViewerError, match="port number"):
        MeshcatServer(70000)


def test_dead_or_foreign_server_is_a_clear_error_not_a_hang():
    from hydromanip.viz.viewer import MeshcatClient

    t0 = time.monotonic()
    with pytest.raises(ViewerError, match=r"no Meshcat server answers at tcp://127.0.0.1:\d+"):
        MeshcatClient(f"tcp://127.0.0.1:{free_port()}", connect_timeout=0.5)
    with socket.socket() as other:  # something that is not Meshcat
        other.bind(("127.0.0.1", 0))
        other.listen()
        with pytest.raises(ViewerError, match="no Meshcat server answers"):
            MeshcatClient(f"tcp://127.0.0.1:{other.getsockname()[1]}", connect_timeout=0.5)
    with pytest.raises(ViewerError, match="bad Meshcat address"):
        MeshcatClient("nonsense")
    assert time.monotonic() - t0 < 5


def test_server_that_dies_is_a_clear_error(scene):
    from hydromanip.viz.viewer import MeshcatClient, MeshcatServer

    with MeshcatServer(free_port()) as server:
        client = MeshcatClient(server.zmq_url, timeout=1.0)
        client.send(scene.commands[0])
        server.proc.kill()
        server.proc.wait()
        t0 = time.monotonic()
        with pytest.raises(ViewerError, match="stopped answering"):
            client.send(scene.commands[1])
        assert time.monotonic() - t0 < 3
        assert "exited unexpectedly" in server.exited_message()
        client.close()


CHILD = textwrap.dedent(
    """
    import sys, time
    from hydromanip.viz.viewer import MeshcatServer
    server = MeshcatServer({port})
    print(server.proc.pid, flush=True)
    # "exit" still lives 1 s, so the test sees the server up before the program ends.
    time.sleep(60 if sys.argv[1] == "sleep" else 1.0)
    """
)


@pytest.mark.parametrize("how", ["exit", "sigterm", "sigkill"])
def test_server_ends_with_the_program(how):
    """atexit on a normal exit; the signal handler of show() is tested with `view --wait`; after
    SIGKILL (no cleanup possible) the server notices its parent is gone and stops itself."""
    proc = subprocess.Popen(
        [PY, "-c", CHILD.format(port=free_port()), "sleep" if how != "exit" else "exit"],
        stdout=subprocess.PIPE,
        text=True,
    )
    pid = int(proc.stdout.readline())
    assert alive(pid)
    if how == "sigterm":
        proc.send_signal(signal.SIGTERM)
    elif how == "sigkill":
        proc.kill()
    proc.wait(timeout=10)
    assert wait_dead(pid, 10), f"meshcat server {pid} outlived the program ({how})"


def test_view_wait_serves_until_sigterm(run_dir):
    out, _ = run_dir
    port = free_port()
    proc = subprocess.Popen(
        [PY, "-c", CLI, "view", str(out), "--wait", "--viewer-port", str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        stdin=subprocess.DEVNULL,
    )
    try:
        lines = []
        for line in proc.stdout:
            lines.append(line)
            if line.startswith("Press Ctrl-C"):
                break
        text = "".join(lines)
        assert f"Meshcat live view: http://127.0.0.1:{port}/static/" in text
        assert f"standalone page (no server needed): {out / HTML_FILE}" in text
        assert "MPE_task (purple)" in text and "drawn as" in text
        assert (
            "MeshCat"
            in urllib.request.urlopen(f"http://127.0.0.1:{port}/static/", timeout=5).read().decode()
        )
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
        assert "viewer stopped" in proc.stdout.read()
    finally:
        if proc.poll() is None:
            proc.kill()
    with socket.socket() as s:  # the server is gone with its port
        assert s.connect_ex(("127.0.0.1", port)) != 0


def _sigint_as_in_a_terminal() -> None:
    """In the child before it starts: SIGINT as a terminal's foreground job has it. A suite run
    in the background (``cmd &``, a CI script) inherits SIGINT ignored, and Python then
    installs no Ctrl-C handler."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_in_a_terminal_the_server_stays_up_until_ctrl_c(run_dir):
    """On a terminal (a pty here) `view` serves without --wait, and Ctrl-C ends it cleanly."""
    import pty

    out, _ = run_dir
    port = free_port()
    leader, follower = pty.openpty()
    proc = subprocess.Popen(
        [PY, "-c", CLI, "view", str(out), "--viewer-port", str(port)],
        stdin=follower,
        stdout=follower,
        stderr=follower,
        preexec_fn=_sigint_as_in_a_terminal,
    )
    os.close(follower)
    text = b""
    try:
        deadline = time.monotonic() + 60
        while b"Press Ctrl-C" not in text and time.monotonic() < deadline:
            text += os.read(leader, 4096)
        assert f"http://127.0.0.1:{port}/static/".encode() in text
        time.sleep(0.5)
        assert proc.poll() is None  # still serving
        proc.send_signal(signal.SIGINT)
        # Shutdown ends the server (terminate, then kill after 3 s): 30 s leaves room for a
        # loaded CI machine; the loop keeps draining the pty so the program never blocks on it.
        deadline = time.monotonic() + 30
        while proc.poll() is None and time.monotonic() < deadline:
            if select.select([leader], [], [], 0.2)[0]:
                with contextlib.suppress(OSError):
                    text += os.read(leader, 4096)
        assert proc.wait(timeout=1) == 0
        with contextlib.suppress(OSError):
            text += os.read(leader, 4096)
        assert b"viewer stopped" in text
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(leader)
    with socket.socket() as s:
        assert s.connect_ex(("127.0.0.1", port)) != 0


def test_cli_with_a_dead_zmq_url_is_a_one_line_error(run_dir):
    out, _ = run_dir
    t0 = time.monotonic()
    proc = subprocess.run(
        [PY, "-c", CLI, "view", str(out), "--wait", "--zmq-url", f"tcp://127.0.0.1:{free_port()}"],
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
        timeout=60,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "no Meshcat server answers at" in proc.stderr
    assert time.monotonic() - t0 < 20


def test_no_browser_is_a_clear_message_not_a_hang(tmp_path, monkeypatch):
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "make_screenshot", Path(__file__).resolve().parents[1] / "scripts" / "make_screenshot.py"
    )
    shot = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(shot)
    monkeypatch.setattr(shot.shutil, "which", lambda name: None)
    assert shot.find_chromium() is None
    with pytest.raises(shot.BrowserError, match=r"no Chromium found.*apt-get install -y chromium"):
        shot.Chromium()
    t0 = time.monotonic()
    with pytest.raises(shot.BrowserError, match="browser exited"):
        shot.Chromium(binary="/bin/false")
    assert time.monotonic() - t0 < 10
    assert shot.main([str(tmp_path)]) == 2  # no ellipsoids.html there: a message, status 2
