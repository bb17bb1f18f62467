"""Screenshots of a Meshcat page in headless Chromium, e.g. the README's picture of the view.

    python scripts/make_screenshot.py [results/circle] [--time 1.5] [-o docs/images/ellipsoids.png]

takes a screenshot of ``DIR/ellipsoids.html`` at an animation time. The browser is driven over
the DevTools protocol on a pipe (``--remote-debugging-pipe``): no port, no extra package. The
test ``tests/test_browser.py`` uses the same :class:`Chromium` for its screenshots, and writes the
README's picture with :func:`standalone_screenshot`.
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import fcntl
import json
import os
import selectors
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
README_IMAGE = REPO / "docs" / "images" / "ellipsoids.png"
#: Size of the screenshots [px].
SIZE = (1200, 800)
#: Animation time of the README's picture [s].
README_TIME = 3.5
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",
    "--use-angle=swiftshader",
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
    "--mute-audio",
)
#: A Meshcat page is ready when its viewer exists (static pages also set hydromanip_ready).
READY_STATIC = "window.hydromanip_ready === true"


class BrowserError(RuntimeError):
    """No browser, or the browser failed or timed out."""


def find_chromium() -> str | None:
    """Path of a Chromium or Chrome binary, or None."""
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    return None


#: Put fd argv[1] at 3 and argv[2] at 4, then become the browser (a shell cannot: dash takes
#: single-digit fd numbers only).
_EXEC = (
    "import os, sys; os.dup2(int(sys.argv[1]), 3); os.dup2(int(sys.argv[2]), 4); "
    "os.close(int(sys.argv[1])); os.close(int(sys.argv[2])); os.execv(sys.argv[3], sys.argv[3:])"
)


def _above_4(fd: int) -> int:
    """A duplicate of ``fd`` numbered 10 or more (``fd`` is closed)."""
    high = fcntl.fcntl(fd, fcntl.F_DUPFD, 10)
    os.close(fd)
    return high


class Chromium:
    """Headless Chromium driven over the DevTools protocol on a pipe.

    Args:
        binary: The browser (default :func:`find_chromium`).
        size: Viewport (width, height) [px].
        timeout: Seconds any single step may take.

    Raises:
        BrowserError: If no browser is found or it does not start.
    """

    def __init__(self, binary: str | None = None, size=SIZE, timeout: float = 30.0):
        binary = binary or find_chromium()
        if binary is None:
            raise BrowserError(
                "no Chromium found (looked for chromium, chromium-browser, google-chrome); "
                "install it, e.g. apt-get install -y chromium"
            )
        self.timeout = timeout
        self.size = size
        self._profile = tempfile.TemporaryDirectory(prefix="hydromanip-chromium-")
        self._log = open(Path(self._profile.name) / "chromium.log", "w+b")  # noqa: SIM115
        to_browser_r, self._to_browser = os.pipe()
        self._from_browser, from_browser_w = os.pipe()
        # Move the browser's ends above 4, so that putting them at 3 and 4 overwrites neither.
        to_browser_r, from_browser_w = _above_4(to_browser_r), _above_4(from_browser_w)
        args = [
            *CHROMIUM_FLAGS,
            f"--user-data-dir={self._profile.name}",
            f"--window-size={size[0]},{size[1]}",
            "--remote-debugging-pipe",
            "about:blank",
        ]
        # The DevTools pipe is fds 3 (commands in) and 4 (replies out) of the browser.
        try:
            self.proc = subprocess.Popen(
                [
                    sys.executable,
                    "-c",
                    _EXEC,
                    str(to_browser_r),
                    str(from_browser_w),
                    binary,
                    *args,
                ],
                pass_fds=(to_browser_r, from_browser_w),
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=self._log,
                start_new_session=True,
            )
        except OSError as exc:
            raise BrowserError(f"cannot start {binary}: {exc.strerror}") from exc
        finally:
            os.close(to_browser_r)
            os.close(from_browser_w)
        self._buf = b""
        self._id = 0
        self._session = None
        try:
            target = self.call("Target.createTarget", url="about:blank")["targetId"]
            self._session = self.call("Target.attachToTarget", targetId=target, flatten=True)[
                "sessionId"
            ]
            self.call(
                "Emulation.setDeviceMetricsOverride",
                width=size[0],
                height=size[1],
                deviceScaleFactor=1,
                mobile=False,
            )
        except BaseException:
            self.close()
            raise

    def call(self, method: str, **params) -> dict:
        """Send a DevTools command (to the page once attached) and return its result."""
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params}
        if self._session is not None and not method.startswith(("Target.", "Browser.")):
            msg["sessionId"] = self._session
        try:
            os.write(self._to_browser, json.dumps(msg).encode() + b"\0")
        except OSError as exc:
            raise BrowserError(f"the browser is gone ({exc.strerror})") from exc
        deadline = time.monotonic() + self.timeout
        while True:
            reply = self._read(deadline, method)
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise BrowserError(f"{method}: {reply['error'].get('message')}")
                return reply.get("result", {})

    def _read(self, deadline: float, what: str) -> dict:
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0:
                raise BrowserError(f"the browser did not answer {what} within {self.timeout:g} s")
            with selectors.DefaultSelector() as sel:
                sel.register(self._from_browser, selectors.EVENT_READ)
                if not sel.select(left):
                    continue
            chunk = os.read(self._from_browser, 1 << 20)
            if not chunk:
                raise BrowserError(
                    f"the browser exited while waiting for {what} ({self._last_log_line()})"
                )
            self._buf += chunk
        raw, self._buf = self._buf.split(b"\0", 1)
        return json.loads(raw)

    def _last_log_line(self) -> str:
        self._log.flush()
        self._log.seek(0)
        lines = [
            line
            for line in self._log.read().decode("utf-8", "replace").splitlines()
            if "ERROR" in line or "FATAL" in line or "rror" in line
        ]
        return lines[-1].strip() if lines else "no error message"

    def evaluate(self, expression: str):
        """Evaluate JavaScript in the page (promises are awaited) and return its value."""
        result = self.call(
            "Runtime.evaluate", expression=expression, awaitPromise=True, returnByValue=True
        )
        if "exceptionDetails" in result:
            detail = result["exceptionDetails"]
            text = detail.get("exception", {}).get("description") or detail.get("text")
            raise BrowserError(f"JavaScript error: {text}")
        return result.get("result", {}).get("value")

    def open(self, url: str, ready: str = READY_STATIC, timeout: float | None = None) -> None:
        """Load ``url`` and wait until the JavaScript ``ready`` is true."""
        self.call("Page.navigate", url=url)
        self.wait_for(ready, timeout)

    def wait_for(self, condition: str, timeout: float | None = None) -> None:
        """Wait until the JavaScript ``condition`` is true."""
        timeout = self.timeout if timeout is None else timeout
        deadline = time.monotonic() + timeout
        expr = f"(() => {{ try {{ return !!({condition}); }} catch (e) {{ return false; }} }})()"
        while not self.evaluate(expr):
            if time.monotonic() > deadline:
                raise BrowserError(f"the page was not ready ({condition}) within {timeout:g} s")
            time.sleep(0.1)

    def seek(self, t: float) -> None:
        """Pause Meshcat's animation at time ``t`` [s] (as the scrubber does)."""
        self.evaluate(
            "(() => { const a = viewer.animator; a.play(); a.pause(); "
            f"a.seek({float(t)!r}); a.display_progress({float(t)!r}); "
            "viewer.set_dirty(); return true; })()"
        )

    def screenshot(self, path: str | os.PathLike | None = None) -> bytes:
        """A PNG of the viewport after two more frames are drawn; written to ``path`` if given."""
        self.evaluate(
            "new Promise(r => requestAnimationFrame(() => requestAnimationFrame(() => r(true))))"
        )
        png = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        if path is not None:
            path = Path(path)
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f".{path.name}.tmp")
            tmp.write_bytes(png)
            os.replace(tmp, path)
        return png

    def close(self) -> None:
        """End the browser (idempotent)."""
        proc = getattr(self, "proc", None)
        if proc is not None and proc.poll() is None:
            try:
                self._session = None
                os.write(
                    self._to_browser,
                    json.dumps({"id": 0, "method": "Browser.close"}).encode() + b"\0",
                )
                proc.wait(timeout=5)
            except (OSError, subprocess.TimeoutExpired):
                pass
            if proc.poll() is None:
                os.killpg(proc.pid, 9)
                proc.wait(timeout=5)
        for fd in ("_to_browser", "_from_browser"):
            if getattr(self, fd, None) is not None:
                with contextlib.suppress(OSError):
                    os.close(getattr(self, fd))
                setattr(self, fd, None)
        if getattr(self, "_log", None) is not None:
            self._log.close()
            self._log = None
        if getattr(self, "_profile", None) is not None:
            self._profile.cleanup()
            self._profile = None

    def __enter__(self) -> Chromium:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def standalone_screenshot(
    browser: Chromium, html: str | os.PathLike, t: float, path: str | os.PathLike | None = None
) -> bytes:
    """Screenshot of a standalone ``ellipsoids.html`` at animation time ``t`` [s]."""
    browser.open(Path(html).resolve().as_uri())
    browser.seek(t)
    return browser.screenshot(path)


def main(argv: list[str] | None = None) -> int:
    """Write the picture of ``DIR/ellipsoids.html`` at ``--time``."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dir", nargs="?", type=Path, default=REPO / "results" / "circle")
    parser.add_argument("--time", type=float, default=README_TIME, help="animation time [s]")
    parser.add_argument("-o", "--output", type=Path, default=README_IMAGE)
    args = parser.parse_args(argv)
    html = args.dir / "ellipsoids.html"
    if not html.is_file():
        print(
            f"make_screenshot.py: error: {html} does not exist; run "
            f"`python scripts/run_circle.py --no-viewer --out {args.dir}` first",
            file=sys.stderr,
        )
        return 2
    try:
        with Chromium() as browser:
            standalone_screenshot(browser, html, args.time, args.output)
    except BrowserError as exc:
        print(f"make_screenshot.py: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
