"""The viewer in headless Chromium: the robot and the terrain are drawn (screenshots saved to
target/tmp/viewer-tests/), and the static HTML export renders from file://."""

from __future__ import annotations

import io
import os

import numpy as np
import pytest

from lgrhp_viewer.__main__ import free_port
from lgrhp_viewer.export import Chromium, NoWebGLError, capture_png, drawn_fraction, find_chromium
from lgrhp_viewer.record import load_record


def need_chromium() -> None:
    if find_chromium() is None:
        if os.environ.get("LGRHP_REQUIRE_CHROMIUM") == "1":
            pytest.fail("Chromium is required (LGRHP_REQUIRE_CHROMIUM=1) but not installed")
        pytest.skip("no Chromium (apt-get install chromium)")


def pixels(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def stable_shot(br: Chromium, tries: int = 60) -> bytes:
    """A screenshot once two consecutive ones are identical (the scene finished drawing)."""
    import time

    prev = None
    for _ in range(tries):
        time.sleep(1.0)
        br.dismiss_notifications()
        png = br.screenshot()
        if png == prev and drawn_fraction(png) > 0.05:
            return png
        prev = png
    raise AssertionError("the page never settled")


def test_chromium_gives_webgl():
    """The flags the viewer starts Chromium with give pages a WebGL context (SwiftShader): without
    one viser draws nothing and every render below would only time out."""
    need_chromium()
    with Chromium(width=320, height=240) as br:
        info = br.webgl()
        version = br.evaluate("navigator.userAgent")
    assert "WebGL" in info["version"], info
    assert info["renderer"].strip(), info
    print(f"{version}: {info['version']}, {info['renderer']}")


def test_no_webgl_is_a_clear_error():
    """A browser that gives no WebGL fails the probe at once, naming the binary and its flags."""
    need_chromium()
    with Chromium(width=320, height=240, extra_flags=("--disable-3d-apis",)) as br:
        with pytest.raises(NoWebGLError, match="no WebGL context.*--disable-3d-apis"):
            br.webgl()


@pytest.fixture(scope="module")
def live_viewer(talos, record_lg):
    import viser

    from lgrhp_viewer.scene import Viewer

    port = free_port("127.0.0.1")
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    v = Viewer(server, talos=talos)
    ep = load_record(record_lg)
    v.show_episode(ep)
    ref = v.reference
    kt = ref._knot_t[1]
    v.show_time(kt[8] + 0.45 * (kt[16] - kt[8]))  # cycle 1, mid-swing
    yield v, f"http://127.0.0.1:{port}/"
    v.close()
    server.stop()


def test_robot_and_terrain_drawn(live_viewer, out_dir, tmp_path):
    need_chromium()
    v, url = live_viewer
    with Chromium(width=1400, height=900) as br:
        br.webgl()
        br.navigate(url)
        full = stable_shot(br)
        (out_dir / "viewer-replay.png").write_bytes(full)
        # the GUI's "Save PNG snapshot" asks the browser for a render of its view
        v.export_dir = tmp_path
        clients = list(v.server.get_clients().values())
        assert len(clients) == 1
        v._export_png_button(clients[0])
        snaps = sorted(tmp_path.glob("lgrhp-snapshot-*.png"))
        assert len(snaps) == 1 and drawn_fraction(snaps[0].read_bytes()) > 0.05
        (out_dir / "viewer-gui-snapshot.png").write_bytes(snaps[0].read_bytes())
        v.gui_layers["robot"].value = False
        no_robot = stable_shot(br)
        (out_dir / "viewer-no-robot.png").write_bytes(no_robot)
        v.gui_layers["robot"].value = True
        v.gui_layers["terrain"].value = False
        no_terrain = stable_shot(br)
        (out_dir / "viewer-no-terrain.png").write_bytes(no_terrain)
        v.gui_layers["terrain"].value = True
    a, b, c = pixels(full), pixels(no_robot), pixels(no_terrain)
    h, w, _ = a.shape
    robot = np.abs(a - b).max(axis=2) > 25
    terrain = np.abs(a - c).max(axis=2) > 25
    # the robot: a few percent of the page, in the 3-D view (left of the GUI panel), grey
    assert robot.mean() > 0.01, robot.mean()
    ys, xs = np.nonzero(robot)
    assert np.median(xs) < 0.7 * w and 0.1 * h < np.median(ys) < 0.9 * h
    grey = a[robot]
    assert np.mean(np.abs(grey[:, 0] - grey[:, 2])) < 40  # the robot's meshes are grey
    # the terrain: more of the page, below the robot's head, coloured by slope (green/yellow: G > B)
    assert terrain.mean() > 0.03, terrain.mean()
    ty = np.nonzero(terrain)[0]
    assert np.median(ty) > np.percentile(ys, 10)
    tc = a[terrain & ~robot]
    assert np.mean(tc[:, 1]) > np.mean(tc[:, 2]) + 30


def test_static_html_renders(live_viewer, out_dir, tmp_path):
    need_chromium()
    from lgrhp_viewer.export import export_html

    v, _ = live_viewer
    page = export_html(v, out_dir / "viewer-replay.html")
    png = capture_png(page.as_uri(), out_dir / "viewer-static-html.png", timeout=150)
    assert drawn_fraction(png) > 0.05
    # the exported page shows the robot: grey pixels in the view
    a = pixels(png)
    greyish = (np.abs(a[:, :, 0] - a[:, :, 2]) < 12) & (a.max(axis=2) < 215) & (a.max(axis=2) > 90)
    assert greyish.mean() > 0.005
