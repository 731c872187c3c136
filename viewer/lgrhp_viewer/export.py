"""Sharing a result without a running server: a static HTML page of the scene, the terrain as a mesh
file (:func:`lgrhp_viewer.terrain_mesh.export_terrain_mesh`) and PNG snapshots taken with headless
Chromium over the DevTools protocol.

Chromium is started headless with software WebGL (SwiftShader through ANGLE): since Chromium 137
WebGL no longer falls back to SwiftShader by itself, and with ``--disable-gpu`` alone some builds
(Debian's 148) give no WebGL context at all, so the flags ask for it explicitly
(``--use-angle=swiftshader --enable-unsafe-swiftshader``). A fresh profile, no background
networking, ``--remote-debugging-port=0`` (the DevTools URL is read from its stderr).
``LGRHP_CHROMIUM`` names another binary. :meth:`Chromium.webgl` probes the page's WebGL before a
render is awaited, so a browser without it fails at once with a message saying so.
"""

from __future__ import annotations

import asyncio
import base64
import io
import json
import os
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from pathlib import Path
from typing import Callable

CHROMIUM_FLAGS = [
    "--headless",
    # software WebGL: SwiftShader through ANGLE, asked for explicitly (no automatic fallback since
    # Chromium 137); no GPU process of its own
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-gpu",
    "--no-sandbox",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
    "--mute-audio",
    "--remote-debugging-port=0",
]


class ExportError(RuntimeError):
    """An export that could not be made (no Chromium, a page that never rendered, ...)."""


class NoWebGLError(ExportError):
    """The browser gives the page no WebGL context: viser cannot draw anything."""


# what the page's WebGL is: null without one, else the version and the renderer's name
WEBGL_PROBE = """(() => {
  const c = document.createElement('canvas');
  const gl = c.getContext('webgl2') || c.getContext('webgl');
  if (!gl) return null;
  const dbg = gl.getExtension('WEBGL_debug_renderer_info');
  const renderer = dbg ? gl.getParameter(dbg.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER);
  return {version: gl.getParameter(gl.VERSION), renderer: String(renderer)};
})()"""


def export_html(viewer, path: str | Path) -> Path:
    """Write the viewer's current scene as a self-contained HTML page (viser's ``scene.as_html``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with viewer.lock:
        page = viewer.server.scene.as_html()
    path.write_text(page, encoding="utf-8")
    return path


def find_chromium() -> str | None:
    """``$LGRHP_CHROMIUM``, else ``chromium`` / ``chromium-browser`` / ``google-chrome`` on PATH."""
    env = os.environ.get("LGRHP_CHROMIUM")
    if env:
        return env if Path(env).is_file() else shutil.which(env)
    for name in ("chromium", "chromium-browser", "google-chrome"):
        p = shutil.which(name)
        if p:
            return p
    return None


class Chromium:
    """A headless Chromium driven over the DevTools protocol (one page)."""

    def __init__(
        self, binary: str | None = None, width: int = 1400, height: int = 900, extra_flags: tuple[str, ...] = ()
    ):
        self.binary = binary or find_chromium()
        if self.binary is None:
            raise ExportError("no Chromium found (apt-get install chromium, or set LGRHP_CHROMIUM)")
        self.width, self.height = width, height
        self.flags = [*CHROMIUM_FLAGS, *extra_flags]
        self._profile = tempfile.TemporaryDirectory(prefix="lgrhp-chromium-", ignore_cleanup_errors=True)
        self.proc = subprocess.Popen(
            [self.binary, *self.flags, f"--window-size={width},{height}", f"--user-data-dir={self._profile.name}", "about:blank"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,  # its own process group: close() ends Chromium's helpers too
        )
        self.devtools_url = self._read_devtools_url(60.0)
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, daemon=True, name="cdp")
        self._thread.start()
        self._ws = None
        self._next = 0
        self._session: str | None = None
        self._call_sync(self._connect())

    def _read_devtools_url(self, timeout: float) -> str:
        found: list[str] = []
        done = threading.Event()

        def reader() -> None:
            assert self.proc.stderr is not None
            for line in self.proc.stderr:
                if not found and "ws://" in line:
                    found.append(line[line.index("ws://") :].strip())
                    done.set()
            done.set()

        threading.Thread(target=reader, daemon=True).start()
        done.wait(timeout)
        if not found:
            self.close()
            raise ExportError(f"{self.binary} did not print its DevTools URL")
        return found[0]

    def _call_sync(self, coro, timeout: float = 120.0):
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(timeout)

    async def _connect(self) -> None:
        import websockets

        self._ws = await websockets.connect(self.devtools_url, max_size=64 * 1024 * 1024)
        target = await self._cmd("Target.createTarget", {"url": "about:blank"}, session=False)
        att = await self._cmd("Target.attachToTarget", {"targetId": target["targetId"], "flatten": True}, session=False)
        self._session = att["sessionId"]
        await self._cmd("Page.enable", {})
        await self._cmd(
            "Emulation.setDeviceMetricsOverride",
            {"width": self.width, "height": self.height, "deviceScaleFactor": 1, "mobile": False},
        )

    async def _cmd(self, method: str, params: dict, session: bool = True) -> dict:
        assert self._ws is not None
        self._next += 1
        mid = self._next
        msg = {"id": mid, "method": method, "params": params}
        if session and self._session:
            msg["sessionId"] = self._session
        await self._ws.send(json.dumps(msg))
        while True:
            reply = json.loads(await asyncio.wait_for(self._ws.recv(), 120))
            if reply.get("id") == mid:
                if "error" in reply:
                    raise ExportError(f"DevTools {method}: {reply['error'].get('message')}")
                return reply.get("result", {})

    def navigate(self, url: str) -> None:
        self._call_sync(self._cmd("Page.navigate", {"url": url}))

    def evaluate(self, expression: str):
        r = self._call_sync(self._cmd("Runtime.evaluate", {"expression": expression, "returnByValue": True}))
        return r.get("result", {}).get("value")

    def webgl(self) -> dict:
        """The WebGL context a page gets (``version``, ``renderer``), probed on ``about:blank``
        before anything is loaded; :class:`NoWebGLError`, naming the binary, its version and its
        flags, when there is none (viser would show "WebGL unavailable" and draw nothing)."""
        info = self.evaluate(WEBGL_PROBE)
        if not info:
            version = self.evaluate("navigator.userAgent") or "?"
            raise NoWebGLError(
                f"{self.binary} gives pages no WebGL context ({version}; flags: {' '.join(self.flags)}); "
                "viser cannot draw. Set LGRHP_CHROMIUM to a Chromium with software WebGL (SwiftShader)."
            )
        return info

    def dismiss_notifications(self) -> None:
        """Close viser's toasts (e.g. "Software WebGL rendering detected") so they do not cover the view."""
        self.evaluate("document.querySelectorAll('.mantine-Notification-closeButton').forEach(b => b.click())")

    def screenshot(self) -> bytes:
        r = self._call_sync(self._cmd("Page.captureScreenshot", {"format": "png"}))
        return base64.b64decode(r["data"])

    def close(self) -> None:
        try:
            if getattr(self, "_ws", None) is not None:
                self._call_sync(self._ws.close(), timeout=5)
        except Exception:  # noqa: BLE001 - the browser may be gone already
            pass
        if getattr(self, "_loop", None) is not None:
            self._loop.call_soon_threadsafe(self._loop.stop)
        self._signal_group(signal.SIGTERM)
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self._signal_group(signal.SIGKILL)
            self.proc.wait()
        # helpers of the group still writing to the profile: give them a moment, then remove it
        for _ in range(20):
            if not self._group_alive():
                break
            time.sleep(0.1)
        self._signal_group(signal.SIGKILL)
        self._profile.cleanup()

    def _signal_group(self, sig: int) -> None:
        try:
            os.killpg(self.proc.pid, sig)  # the group of the Chromium this object started
        except (ProcessLookupError, PermissionError):
            pass

    def _group_alive(self) -> bool:
        try:
            os.killpg(self.proc.pid, 0)
            return True
        except (ProcessLookupError, PermissionError):
            return False

    def __enter__(self) -> "Chromium":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def drawn_fraction(png: bytes, box: tuple[float, float, float, float] = (0.0, 0.0, 1.0, 1.0), tol: int = 12) -> float:
    """Fraction of the pixels in ``box`` (fractions x0, y0, x1, y1 of the image) that differ from
    the image's most common colour (the background) by more than ``tol`` in some channel."""
    import numpy as np
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    h, w, _ = img.shape
    flat = img.reshape(-1, 3)
    colours, counts = np.unique(flat[:: max(len(flat) // 50000, 1)], axis=0, return_counts=True)
    bg = colours[np.argmax(counts)]
    x0, y0, x1, y1 = box
    sub = img[int(y0 * h) : int(y1 * h), int(x0 * w) : int(x1 * w)]
    return float((np.abs(sub - bg).max(axis=2) > tol).mean())


def capture_png(
    url: str,
    path: str | Path,
    *,
    width: int = 1400,
    height: int = 900,
    ready: Callable[[bytes], bool] | None = None,
    timeout: float = 120.0,
    settle: float = 2.0,
    chromium: Chromium | None = None,
) -> bytes:
    """Open ``url`` in headless Chromium and save a PNG screenshot to ``path``.

    Screenshots are taken every ``settle`` seconds until ``ready(png)`` holds (by default: a
    scene is drawn, more than 5 % of the pixels differ from the background, and two consecutive
    shots are identical) or ``timeout`` passes (then :class:`ExportError`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    own = chromium is None
    br = chromium or Chromium(width=width, height=height)
    try:
        br.webgl()  # no WebGL: say so now rather than wait out the timeout
        br.navigate(url)
        deadline = time.monotonic() + timeout
        prev: bytes | None = None
        while True:
            time.sleep(settle)
            br.dismiss_notifications()
            png = br.screenshot()
            ok = ready(png) if ready is not None else (drawn_fraction(png) > 0.05 and png == prev)
            if ok:
                path.write_bytes(png)
                return png
            prev = png
            if time.monotonic() > deadline:
                path.write_bytes(png)
                raise ExportError(f"{url} did not render within {timeout:.0f} s (last screenshot saved to {path})")
    finally:
        if own:
            br.close()
