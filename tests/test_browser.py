"""The view in a real browser: headless Chromium takes screenshots of ``ellipsoids.html`` (no
server) and of the live Meshcat page served by ``hydromanip view DIR --wait``, each at two
animation times, and compares them with a screenshot of an empty Meshcat scene.

The screenshots are kept in ``tests/screenshots/`` (git-ignored); the standalone one at
``README_TIME`` is also written to ``docs/images/ellipsoids.png``, the picture of the view in
the docs, so that picture is always generated, never drawn. Skipped, with the reason, when no
Chromium is installed (``.ci/run`` installs it with apt).
"""

from __future__ import annotations

import importlib.util
import shutil
import signal
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from hydromanip.model.actuators import load_actuators
from hydromanip.model.arm import build_arm
from hydromanip.model.robot import DEFAULT_ACTUATORS, load_robot
from hydromanip.studies.pipeline import analyse_circle
from hydromanip.viz.scene import (
    COLORS,
    HTML_FILE,
    SceneData,
    build_scene,
    viewer_script,
    write_html,
)

REPO = Path(__file__).resolve().parents[1]
SHOTS = REPO / "tests" / "screenshots"
_spec = importlib.util.spec_from_file_location(
    "make_screenshot", REPO / "scripts" / "make_screenshot.py"
)
shot = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(shot)

#: The two animation times [s]; the first is the README's picture.
TIMES = (shot.README_TIME, 0.5)
#: At most this fraction of pixels may differ between two pictures of the same thing.
SAME = 0.001
#: Rows at the top left out of the colour count: the legend's colour swatches are there.
LEGEND_ROWS = 120

pytestmark = pytest.mark.skipif(
    shot.find_chromium() is None,
    reason="headless Chromium is not installed (.ci/run installs it: "
    "apt-get update && apt-get install -y chromium)",
)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """The scene files of the default run (the README's), as ``run`` writes them."""
    out = tmp_path_factory.mktemp("circle")
    arm = build_arm(load_robot(), load_actuators(DEFAULT_ACTUATORS))
    data = SceneData.from_result(analyse_circle(arm))
    data.save(out)
    write_html(out / HTML_FILE, build_scene(data))
    return out


@pytest.fixture(scope="module")
def live(run_dir):
    """``hydromanip view DIR --wait`` on a free port: (page address, number of commands)."""
    port = free_port()
    code = "import sys; from hydromanip.cli import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.Popen(
        [sys.executable, "-c", code, "view", str(run_dir), "--wait", "--viewer-port", str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
    )
    url = None
    for line in proc.stdout:
        if line.startswith("Meshcat live view: "):
            url = line.split(": ", 1)[1].strip()
        if line.startswith("Press Ctrl-C"):
            break
    assert url == f"http://127.0.0.1:{port}/static/", proc.stderr.read()
    scene = build_scene(SceneData.load(run_dir))
    yield url, len(scene.commands) + len(scene.legend_commands)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=10) == 0


@pytest.fixture(scope="module")
def shots(run_dir, live):
    """All screenshots, as RGB arrays by name; also kept as files."""
    url, count = live
    SHOTS.mkdir(parents=True, exist_ok=True)
    for old in SHOTS.glob("*.png"):
        old.unlink()
    files = {}
    with shot.Chromium() as browser:
        empty = viewer_script().parent / "index.html"  # Meshcat's own page, nothing in it
        browser.open(empty.as_uri(), ready="typeof viewer !== 'undefined'")
        browser.screenshot(SHOTS / "empty.png")
        files["empty"] = SHOTS / "empty.png"
        for t in TIMES:
            name = f"standalone_t{t:g}"
            shot.standalone_screenshot(browser, run_dir / HTML_FILE, t, SHOTS / f"{name}.png")
            files[name] = SHOTS / f"{name}.png"
        # The live page fills in as the server streams the scene over its websocket.
        browser.open(
            url, ready=f"typeof viewer !== 'undefined' && viewer.num_messages_received >= {count}"
        )
        for t in TIMES:
            name = f"live_t{t:g}"
            browser.seek(t)
            browser.screenshot(SHOTS / f"{name}.png")
            files[name] = SHOTS / f"{name}.png"
    images = {k: load(p) for k, p in files.items()}
    # The docs' picture is this screenshot; rewritten only when it looks different, so that
    # another renderer's byte-level noise leaves the tracked file alone.
    readme = shot.README_IMAGE
    new = images[f"standalone_t{TIMES[0]:g}"]
    if not readme.is_file() or load(readme).shape != new.shape or changed(load(readme), new) > SAME:
        readme.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(files[f"standalone_t{TIMES[0]:g}"], readme)
    return images


def load(path: Path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("RGB"), dtype=float)


def changed(a: np.ndarray, b: np.ndarray) -> float:
    """Fraction of pixels that differ clearly between two screenshots."""
    return float((np.abs(a - b).max(axis=2) > 30).mean())


def hsv(img: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hue [deg], saturation and value of each pixel of an RGB image (0-255)."""
    img = img / 255.0
    mx, mn = img.max(axis=-1), img.min(axis=-1)
    delta = np.where(mx > mn, mx - mn, 1.0)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    hue = 60 * np.select(
        [mx == r, mx == g], [((g - b) / delta) % 6, (b - r) / delta + 2], (r - g) / delta + 4
    )
    sat = np.where(mx > 0, (mx - mn) / np.where(mx > 0, mx, 1.0), 0.0)
    return hue, sat, mx


def colour_pixels(img_hsv: tuple, rgb: int, hue_tol: float = 14.0) -> int:
    """Pixels of the hue of ``rgb``, clearly coloured (not grey), in an image given by its
    :func:`hsv`."""
    hue, sat, val = img_hsv
    target = np.array([(rgb >> 16) & 255, (rgb >> 8) & 255, rgb & 255], float)
    t_hue = hsv(target[None, None])[0][0, 0]
    dh = np.abs((hue - t_hue + 180) % 360 - 180)
    return int(((dh < hue_tol) & (sat > 0.25) & (val > 0.2)).sum())


def test_screenshots_are_files(shots):
    for name in shots:
        assert (SHOTS / f"{name}.png").is_file()
    for img in shots.values():
        assert img.shape == (shot.SIZE[1], shot.SIZE[0], 3)


def test_each_screenshot_differs_from_an_empty_scene(shots):
    for name, img in shots.items():
        if name != "empty":
            assert changed(img, shots["empty"]) > 0.05, name


def test_two_animation_times_differ(shots):
    for page in ("standalone", "live"):
        a, b = (shots[f"{page}_t{t:g}"] for t in TIMES)
        assert changed(a, b) > 0.002, page


def test_live_page_shows_the_standalone_scene(shots):
    """The same scene: the two pages differ only by the legend (HTML here, 3D text there)."""
    for t in TIMES:
        a, b = shots[f"standalone_t{t:g}"], shots[f"live_t{t:g}"]
        lower = slice(shot.SIZE[1] // 3, None)  # below both legends
        assert changed(a[lower], b[lower]) < 0.01


def test_ellipsoid_colours_are_in_the_pixels(shots):
    below_legend = {page: hsv(img[LEGEND_ROWS:]) for page, img in shots.items()}
    for name, rgb in COLORS.items():
        base = colour_pixels(below_legend["empty"], rgb)
        for page in shots:
            if page != "empty":
                n = colour_pixels(below_legend[page], rgb)
                assert n > 1000 and n > 3 * base + 300, (name, page, n, base)


def test_docs_picture_is_the_generated_screenshot(shots):
    picture = load(shot.README_IMAGE)
    assert picture.shape == shots[f"standalone_t{TIMES[0]:g}"].shape
    assert changed(picture, shots[f"standalone_t{TIMES[0]:g}"]) <= SAME
    doc = (REPO / "docs" / "viewer.md").read_text()
    assert "images/ellipsoids.png" in doc
