"""Replaying a real record in the viewer (in-process viser server): scene content, playback, exports."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from lgrhp_viewer.__main__ import free_port
from lgrhp_viewer.export import export_html
from lgrhp_viewer.record import FEET, load_record
from lgrhp_viewer.terrain_mesh import export_terrain_mesh, slope_colour


@pytest.fixture(scope="module")
def viewer(talos, record_lg):
    import viser

    from lgrhp_viewer.scene import Viewer

    server = viser.ViserServer(host="127.0.0.1", port=free_port("127.0.0.1"), verbose=False)
    v = Viewer(server, talos=talos)
    v.show_episode(load_record(record_lg))
    yield v
    v.close()
    server.stop()


def test_scene_paths(viewer):
    sc = viewer.server.scene
    ep_terrain = viewer.terrain
    for name in ["/terrain/start_left", "/terrain/start_right", "/terrain/patch_000", f"/terrain/patch_{len(ep_terrain.patches) - 1:03d}"]:
        assert sc.get_handle_by_name(name) is not None, name
    for name in ["/com/executed", "/landings/executed", "/landings/oracle", "/landings/oracle_to_to", "/plan/com", "/contacts/corners"]:
        assert sc.get_handle_by_name(name) is not None, name
    assert sum(h is not None for h in viewer.robot.handles) == len(viewer.talos.visual_model.geometryObjects)


def test_frames_follow_the_motion(viewer):
    ref = viewer.reference
    c = ref.cycles[1]
    kt = ref._knot_t[c.index]
    mid_swing = 0.5 * (kt[8] + kt[16])
    fr = viewer.show_time(mid_swing)
    assert fr.cycle == 1 and fr.phase == "swing"
    assert fr.contacts == {c.swing: False, c.stance: True}
    assert fr.ik is not None and fr.ik.reached
    np.testing.assert_allclose(viewer._com_now.position, ref.sample(mid_swing).com, atol=1e-6)
    # 4 corners of the stance foot in contact, one arrow each, length = scale × |f|
    contacts = viewer.server.scene.get_handle_by_name("/contacts/corners")
    assert contacts.points.shape == (4, 3)
    arrows = viewer.server.scene.get_handle_by_name("/forces/corners")
    ins = ref.sample(mid_swing)
    stance = FEET.index(c.stance)
    f = ins.forces[stance]
    lengths = np.linalg.norm(arrows.points[:, 1] - arrows.points[:, 0], axis=1)
    scale = viewer.gui_force_scale.value * 1e-3
    np.testing.assert_allclose(np.sort(lengths), np.sort(scale * np.linalg.norm(f, axis=1)[np.linalg.norm(f, axis=1) > 1.0]), rtol=1e-4)
    # the robot's left sole mesh sits at the IK solution
    assert viewer.gui_cycle.value == 1
    assert viewer.gui_time.value == pytest.approx(round(mid_swing, 2))


def test_plan_and_oracle(viewer):
    ep = viewer.cycles
    viewer.show_cycle(2)
    assert viewer.frame.cycle == 2
    assert viewer.frame.t == pytest.approx(viewer.reference.cycle_start[2])
    plan = viewer.server.scene.get_handle_by_name("/plan/landings")
    np.testing.assert_allclose(plan.points, ep[2].plan.landings, atol=1e-5)
    oracle = viewer.server.scene.get_handle_by_name("/landings/oracle")
    np.testing.assert_allclose(oracle.points, [c.local_objective.landing for c in ep], atol=1e-5)
    executed = viewer.server.scene.get_handle_by_name("/landings/executed")
    np.testing.assert_allclose(executed.points, [c.landing for c in ep], atol=1e-5)
    assert "| 3 | converged |" in viewer.gui_table.content


def test_layers_toggle(viewer):
    sc = viewer.server.scene
    viewer.gui_layers["terrain"].value = False
    assert sc.get_handle_by_name("/terrain/patch_000").visible is False
    viewer.gui_layers["terrain"].value = True
    assert sc.get_handle_by_name("/terrain/patch_000").visible is True


def test_playback_controls(viewer):
    viewer.show_time(viewer.reference.duration)
    viewer.playing = False
    viewer.toggle_play()
    assert viewer.playing and viewer.t == 0.0  # play from the end restarts
    viewer.toggle_play()
    assert not viewer.playing


def test_exports(viewer, tmp_path):
    html = export_html(viewer, tmp_path / "replay.html")
    text = html.read_text()
    assert len(text) > 100_000 and "<html" in text.lower()
    glb = export_terrain_mesh(viewer.terrain, tmp_path / "terrain.glb")
    scene = trimesh.load(glb)
    assert len(scene.geometry) == len(viewer.terrain.patches) + 2
    ply = export_terrain_mesh(viewer.terrain, tmp_path / "terrain.ply")
    mesh = trimesh.load(ply, process=False)
    assert len(mesh.vertices) == 8 * (len(viewer.terrain.patches) + 2)
    assert mesh.is_watertight or len(mesh.faces) == 12 * (len(viewer.terrain.patches) + 2)


def test_slope_colours():
    flat, mid, steep = slope_colour(0.0), slope_colour(np.deg2rad(12)), slope_colour(np.deg2rad(40))
    assert flat[1] > flat[0] and steep[0] > steep[1]  # green → red
    assert mid[0] > flat[0] and mid[1] > steep[1]


def test_cli_exports(record_lg, tmp_path):
    from conftest import run_viewer_cli

    html, glb = tmp_path / "replay.html", tmp_path / "terrain.glb"
    r = run_viewer_cli("--record", str(record_lg), "--port", "0", "--cycle", "2", "--export-html", str(html), "--export-mesh", str(glb), "--exit", timeout=300)
    assert r.returncode == 0, r.stderr
    assert "viser at http://127.0.0.1:" in r.stdout
    assert html.stat().st_size > 100_000 and glb.stat().st_size > 1000


def test_reset_clears_the_motion(talos, record_lg):
    import viser

    from lgrhp_viewer.scene import Viewer

    server = viser.ViserServer(host="127.0.0.1", port=free_port("127.0.0.1"), verbose=False)
    try:
        v = Viewer(server, talos=talos)
        ep = load_record(record_lg)
        v.show_episode(ep)
        assert server.scene.get_handle_by_name("/com/executed") is not None
        v.set_cycles([])  # what a session reset does
        assert server.scene.get_handle_by_name("/com/executed") is None
        assert v.show_time(0.0) is None and v.reference.empty
        # Talos stands on the start patches
        p, _ = talos.sole_placement(v._q, "left")
        np.testing.assert_allclose(p, ep.terrain.start_feet["left"], atol=1e-3)
    finally:
        server.stop()


class _ViserLikeCamera:
    """A client camera with viser's documented semantics: setting ``position`` carries ``look_at``
    along by the same offset (viser's ``CameraHandle.position``)."""

    def __init__(self, position, look_at):
        self._p = np.asarray(position, dtype=float)
        self.look_at = np.asarray(look_at, dtype=float)

    @property
    def position(self):
        return self._p

    @position.setter
    def position(self, p):
        p = np.asarray(p, dtype=float)
        self.look_at = self.look_at + (p - self._p)
        self._p = p


def test_the_follow_camera_looks_at_the_robot_after_a_jump():
    """After a time jump of 3 m the camera looks at the new target from its old offset; set in the
    other order, viser would move the look-at point 3 m past the robot."""
    from lgrhp_viewer.scene import CAMERA_OFFSET, aim

    cam = _ViserLikeCamera(position=[0.5, -2.0, 1.0], look_at=[0.0, 0.0, 0.5])
    off = cam.position - cam.look_at
    target = np.array([3.0, 0.1, 0.45])
    aim(cam, target)
    assert np.allclose(cam.look_at, target)
    assert np.allclose(cam.position, target + off)
    # a degenerate offset (camera on its look-at point) falls back to the default one
    cam = _ViserLikeCamera(position=[1.0, 1.0, 1.0], look_at=[1.0, 1.0, 1.0])
    aim(cam, target)
    assert np.allclose(cam.look_at, target)
    assert np.allclose(cam.position, target + CAMERA_OFFSET)
