"""The viser scene and GUI: terrain, Talos posed by IK, CoM paths, contacts, forces, landings, time bars,
playback.

Scene paths (each layer is a node that the "Layers" checkboxes toggle):

* ``/terrain/start_left``, ``/terrain/start_right``, ``/terrain/patch_007``: slabs coloured by slope;
* ``/talos``: one mesh per visual geometry of Talos, posed by the whole-body IK at the current time;
* ``/com/executed``: the executed CoM path; ``/com/now``: the CoM at the current time;
* ``/plan/com``: the CoM over the whole horizon of the current cycle's plan, ``/plan/landings``;
* ``/landings/executed``: the TO's landing points of the executed steps; ``/landings/oracle``: for
  LG-RHP, the oracle's predicted landing of every cycle, joined to the TO's choice by a line
  (``/landings/oracle_to_to``);
* ``/contacts/corners``: the sole corners in contact; ``/forces/corners``: the corner forces as
  arrows, length proportional to the magnitude (``force scale`` m/N).

:class:`Viewer` owns these; it is driven either by an :class:`~lgrhp_viewer.record.Episode`
(``show_episode``) or by a live :class:`~lgrhp_viewer.protocol.SessionState` (``show_session``).
"""

from __future__ import annotations

import re
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .geometry import quat_from_matrix
from .ik import FEET, IKResult, Talos, WholeBodyIK
from .record import Cycle, Episode, Instant, ReferenceMotion, Terrain
from .terrain_mesh import terrain_meshes
from .timebars import timebars_html, timebars_markdown

COM_EXECUTED_COLOUR = (220, 40, 40)
COM_PLAN_COLOUR = (40, 90, 230)
LANDING_COLOUR = (30, 30, 30)
ORACLE_COLOUR = (230, 120, 0)
CONTACT_COLOUR = (250, 250, 40)
FORCE_COLOUR = (200, 30, 200)
ROBOT_COLOUR = (175, 180, 190)
DEFAULT_FORCE_SCALE = 1e-3  # m per N: 400 N → 0.4 m
FRAME_RATE = 30.0
MOTION_NODES = (
    "/com/executed", "/plan/com", "/plan/landings", "/landings/executed", "/landings/oracle",
    "/landings/oracle_to_to", "/contacts/corners", "/forces/corners",
)
CAMERA_OFFSET = np.array([0.5, -2.1, 0.55])  # from the look-at point to the camera


def aim(cam, target: np.ndarray) -> None:
    """Moves a client's camera to look at ``target`` from where it was relative to its old look-at
    point (``CAMERA_OFFSET`` if that is degenerate). Viser's position setter carries ``look_at``
    along to keep the orientation, so the position is set first and the look-at point after it."""
    off = np.asarray(cam.position) - np.asarray(cam.look_at)
    if not 0.3 < np.linalg.norm(off) < 20:
        off = CAMERA_OFFSET
    cam.position = np.asarray(target) + off
    cam.look_at = np.asarray(target)


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name)


@dataclass
class FrameInfo:
    """What the scene shows at the current time (read by tests and the GUI)."""

    t: float
    cycle: int
    phase: str
    com: np.ndarray
    ik: IKResult | None
    contacts: dict[str, bool]


def _geometry_mesh(g, trimesh):
    """A trimesh of one Pinocchio geometry object (a mesh file, or a box / cylinder primitive)."""
    kind = type(g.geometry).__name__
    if kind == "Box":
        return trimesh.creation.box(extents=2.0 * np.asarray(g.geometry.halfSide))
    if kind == "Cylinder":
        return trimesh.creation.cylinder(radius=float(g.geometry.radius), height=2.0 * float(g.geometry.halfLength), sections=24)
    path = getattr(g, "meshPath", "")
    if not path or not Path(path).is_file():
        return None
    mesh = trimesh.load(path, force="mesh")
    mesh.vertices = np.asarray(mesh.vertices) * np.asarray(getattr(g, "meshScale", np.ones(3)), dtype=float)
    return mesh


class RobotMeshes:
    """Talos as one viser mesh per Pinocchio visual geometry, posed from a configuration."""

    def __init__(self, server, talos: Talos, root: str = "/talos"):
        import trimesh

        self.server = server
        self.talos = talos
        self.root = root
        self.handles = []
        self.frame = server.scene.add_frame(root, show_axes=False)
        for g in talos.visual_model.geometryObjects:
            mesh = _geometry_mesh(g, trimesh)
            if mesh is None:
                self.handles.append(None)
                continue
            verts = np.asarray(mesh.vertices, dtype=np.float32)
            colour = ROBOT_COLOUR
            if "foot" in g.name or "ankle" in g.name:
                colour = (90, 95, 105)
            h = server.scene.add_mesh_simple(
                f"{root}/{_safe(g.name)}", verts, np.asarray(mesh.faces, dtype=np.uint32), color=colour, flat_shading=False
            )
            self.handles.append(h)

    def pose(self, q: np.ndarray) -> None:
        for h, (p, r) in zip(self.handles, self.talos.visual_placements(q)):
            if h is None:
                continue
            h.position = p
            h.wxyz = quat_from_matrix(r)


class Viewer:
    """The viewer's scene and GUI on a viser server."""

    def __init__(self, server, *, talos: Talos | None = None, title: str = "lgrhp viewer", export_dir: Path | None = None):
        self.server = server
        self.lock = threading.RLock()
        self.talos = talos
        self.ik = WholeBodyIK(talos) if talos is not None else None
        self.robot = RobotMeshes(server, talos) if talos is not None else None
        self.export_dir = Path(export_dir) if export_dir else Path.cwd()
        self.terrain: Terrain | None = None
        self.cycles: list[Cycle] = []
        self.reference: ReferenceMotion | None = None
        self.method = ""
        self.t = 0.0
        self.playing = False
        self.frame: FrameInfo | None = None
        self._q: np.ndarray | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._stepped = 0  # patches already stepped on (faded)
        self._terrain_handles: dict[str, object] = {}
        self._layers: dict[str, list[str]] = {}
        self.live_actions: dict[str, Callable[[], None]] = {}
        self.status_text = ""
        self._bars_current: int | None = None
        server.scene.set_up_direction("+z")
        server.scene.add_grid("/grid", width=40.0, height=6.0, cell_size=0.5, position=(15.0, 0.0, -0.05), plane="xy")
        self._build_gui(title)
        self._com_now = server.scene.add_icosphere("/com/now", radius=0.03, color=COM_EXECUTED_COLOUR)

    # ------------------------------------------------------------------ GUI

    def _build_gui(self, title: str) -> None:
        gui = self.server.gui
        gui.configure_theme(control_width="large", dark_mode=False, show_logo=False)
        gui.set_panel_label(title)
        self.gui_info = gui.add_markdown("*(no motion yet)*")
        with gui.add_folder("Playback"):
            self.gui_play = gui.add_button("Play / pause")
            self.gui_time = gui.add_slider("time (s)", min=0.0, max=1.0, step=0.01, initial_value=0.0)
            self.gui_cycle = gui.add_slider("cycle", min=0, max=1, step=1, initial_value=0)
            self.gui_speed = gui.add_slider("speed", min=0.1, max=4.0, step=0.1, initial_value=1.0)
            self.gui_follow = gui.add_checkbox("follow camera", initial_value=True)
            self.gui_force_scale = gui.add_slider("force scale (mm/N)", min=0.1, max=3.0, step=0.1, initial_value=DEFAULT_FORCE_SCALE * 1e3)
        with gui.add_folder("Time bars (Fig. 5)"):
            self.gui_bars = gui.add_html(timebars_html([]))
            self.gui_table = gui.add_markdown("")
        with gui.add_folder("Layers", expand_by_default=False):
            self.gui_layers = {}
            for name in ("terrain", "robot", "CoM executed", "plan", "landings", "oracle", "contacts", "forces"):
                cb = gui.add_checkbox(name, initial_value=True)
                cb.on_update(lambda _e, n=name: self._apply_layers())
                self.gui_layers[name] = cb
        with gui.add_folder("Export", expand_by_default=False):
            self.gui_export_html = gui.add_button("Save static HTML")
            self.gui_export_mesh = gui.add_button("Save terrain mesh (.glb)")
            self.gui_export_png = gui.add_button("Save PNG snapshot (this view)")
            self.gui_export_note = gui.add_markdown("")
        self.live_folder = None

        self.gui_play.on_click(lambda _e: self.toggle_play())
        self.gui_time.on_update(lambda e: e.client is not None and self.show_time(self.gui_time.value, from_gui=True))
        self.gui_cycle.on_update(lambda e: e.client is not None and self.show_cycle(int(self.gui_cycle.value)))
        self.gui_force_scale.on_update(lambda e: e.client is not None and self.show_time(self.t, from_gui=True))
        self.gui_export_html.on_click(lambda _e: self._export_html_button())
        self.gui_export_mesh.on_click(lambda _e: self._export_mesh_button())
        self.gui_export_png.on_click(lambda e: self._export_png_button(e.client))

    def add_live_controls(self, step: Callable[[], None], run: Callable[[int], None], stop: Callable[[], None]) -> None:
        gui = self.server.gui
        with gui.add_folder("Live session"):
            self.gui_live = gui.add_markdown("")
            b_step = gui.add_button("Step")
            b_run = gui.add_button("Run 5 cycles")
            b_stop = gui.add_button("Stop")
        b_step.on_click(lambda _e: step())
        b_run.on_click(lambda _e: run(5))
        b_stop.on_click(lambda _e: stop())

    def _export_html_button(self) -> None:
        from .export import export_html

        p = export_html(self, self.export_dir / "lgrhp-replay.html")
        self.gui_export_note.content = f"saved `{p}`"

    def _export_png_button(self, client) -> None:
        """The clicking browser renders its current view; saved as lgrhp-snapshot-NNN.png."""
        if client is None:
            return
        from PIL import Image

        img = client.get_render(height=900, width=1400, transport_format="png")
        n = len(list(self.export_dir.glob("lgrhp-snapshot-*.png")))
        p = self.export_dir / f"lgrhp-snapshot-{n:03d}.png"
        Image.fromarray(img).save(p)
        self.gui_export_note.content = f"saved `{p}`"

    def _export_mesh_button(self) -> None:
        from .terrain_mesh import export_terrain_mesh

        if self.terrain is None:
            return
        p = export_terrain_mesh(self.terrain, self.export_dir / "lgrhp-terrain.glb")
        self.gui_export_note.content = f"saved `{p}`"

    def _apply_layers(self) -> None:
        for name, cb in self.gui_layers.items():
            for path in self._layers.get(name, []):
                h = self.server.scene.get_handle_by_name(path) if hasattr(self.server.scene, "get_handle_by_name") else None
                if h is not None:
                    h.visible = bool(cb.value)
        if self.robot is not None:
            self.robot.frame.visible = bool(self.gui_layers["robot"].value)
            for h in self.robot.handles:
                if h is not None:
                    h.visible = bool(self.gui_layers["robot"].value)

    def _vis(self, layer: str) -> bool:
        return bool(self.gui_layers[layer].value)

    def _layer(self, layer: str, path: str) -> str:
        paths = self._layers.setdefault(layer, [])
        if path not in paths:
            paths.append(path)
        return path

    # ------------------------------------------------------------------ content

    def set_terrain(self, terrain: Terrain, stepped: int = 0) -> None:
        """(Re)draw the terrain slabs; the first ``stepped`` contact patches are faded."""
        with self.lock, self.server.atomic():
            for path in list(self._terrain_handles):
                self.server.scene.remove_by_name(path)
            self._terrain_handles.clear()
            self._layers["terrain"] = []
            for name, _patch, mesh in terrain_meshes(terrain):
                path = self._layer("terrain", f"/terrain/{name}")
                faded = name.startswith("patch_") and int(name[6:]) < stepped
                colour = tuple(int(c) for c in mesh.visual.face_colors[0][:3])
                h = self.server.scene.add_mesh_simple(
                    path, np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32),
                    color=colour, opacity=0.45 if faded else None, flat_shading=True,
                )
                self._terrain_handles[path] = h
            self.terrain = terrain
            self._stepped = stepped
            self._apply_layers()

    def show_episode(self, episode: Episode) -> None:
        """Show a whole record, at time 0."""
        self.method = episode.method
        self.set_terrain(episode.terrain)
        self.set_cycles(episode.cycles, title=f"**record** `{Path(episode.source).name}` · {episode.terrain.name} · {episode.method}")
        self.show_time(0.0)

    def show_session(self, kind: str, state) -> None:
        """Follow a live session (called from the live client on every change)."""
        with self.lock:
            if state.terrain is not None and kind in ("session", "terrain"):
                self.set_terrain(state.terrain, stepped=state.locked)
            method = state.config.get("method", {})
            self.method = method.get("kind", "") if isinstance(method, dict) else str(method)
            if kind in ("session", "cycle"):
                was_end = self.reference is None or self.t >= self.reference.duration - 1e-9
                self.set_cycles(
                    state.cycles,
                    title=f"**live** session `{state.session}` · {state.terrain.name if state.terrain else ''} · {self.method}",
                )
                if kind == "cycle":
                    self.set_terrain(state.terrain, stepped=state.locked)
                # a new cycle: jump to the start of its executed step (the motion just planned)
                if self.reference is not None and not self.reference.empty and (was_end or kind == "cycle"):
                    last = self.reference.cycles[-1]
                    self.show_time(self.reference.cycle_start[last.index])
                elif self.reference is None or self.reference.empty:
                    self.show_time(0.0)
            if hasattr(self, "gui_live"):
                errs = state.errors[-1]["message"] if state.errors else ""
                self.gui_live.content = (
                    f"session `{state.session}`, {len(state.cycles)} cycles, seq {state.seq}, "
                    f"{state.clients} clients{', done' if state.done else ''}{', running' if state.running else ''}"
                    + (f"\n\n**server error:** {errs}" if errs else "")
                )

    def set_cycles(self, cycles: Sequence[Cycle], title: str = "") -> None:
        with self.lock:
            if len(cycles) < len(self.cycles) or not cycles:
                # a reset (or a new session): drop what the old cycles drew
                for path in MOTION_NODES:
                    self.server.scene.remove_by_name(path)
                self._q = None
            self.cycles = list(cycles)
            # swings clear of the terrain's patches, as the tracker's (lgrhp_viewer.swing)
            self.reference = ReferenceMotion(self.cycles, self.terrain.patch_list() if self.terrain is not None else None)
            ref = self.reference
            n_exec = len(ref)
            n_over = sum(c.over_budget for c in self.cycles)
            failed = [c for c in self.cycles if not c.executes]
            lines = [title, f"{len(self.cycles)} cycles planned, {n_exec} executed, motion {ref.duration:.2f} s, {n_over} over budget"]
            oracle = any(c.local_objective is not None for c in self.cycles)
            lines.append(
                "red: executed CoM · blue dashes: planned horizon · black diamonds: TO landings"
                + (" · orange: oracle's predicted landings" if oracle else "")
                + " · yellow: contacts · magenta: corner forces"
            )
            if failed:
                lines.append(f"cycle {failed[0].index} did not execute: `{failed[0].status}`")
            self.gui_info.content = "\n\n".join(l for l in lines if l)
            self.gui_bars.content = timebars_html(self.cycles)
            self._bars_current = None
            self.gui_table.content = timebars_markdown(self.cycles)
            self.gui_time.max = max(ref.duration, 0.01)
            self.gui_cycle.max = max(len(self.cycles) - 1, 1)
            sc = self.server.scene
            with self.server.atomic():
                if len(ref.com) >= 2:
                    seg = np.stack([ref.com[:-1], ref.com[1:]], axis=1)
                    sc.add_line_segments(self._layer("CoM executed", "/com/executed"), seg.astype(np.float32), COM_EXECUTED_COLOUR, thickness=0.012)
                lands = np.array([c.landing for c in ref.cycles]).reshape(-1, 3)
                if len(lands):
                    sc.add_point_cloud(self._layer("landings", "/landings/executed"), lands.astype(np.float32), LANDING_COLOUR, point_size=0.035, point_shape="diamond", precision="float32")
                pred = [(c.local_objective.landing, c.landing) for c in self.cycles if c.local_objective is not None and c.plan is not None]
                if pred:
                    p = np.array([a for a, _ in pred], dtype=np.float32)
                    sc.add_point_cloud(self._layer("oracle", "/landings/oracle"), p, ORACLE_COLOUR, point_size=0.035, point_shape="circle", precision="float32")
                    seg = np.array([[a, b] for a, b in pred], dtype=np.float32)
                    sc.add_line_segments(self._layer("oracle", "/landings/oracle_to_to"), seg, ORACLE_COLOUR, thickness=0.006)
            self._apply_layers()

    # ------------------------------------------------------------------ time

    def show_cycle(self, index: int) -> None:
        if self.reference is None:
            return
        if index in self.reference.cycle_start:
            self.show_time(self.reference.cycle_start[index])
        elif self.reference.cycles:
            self.show_time(self.reference.duration)
        self._show_plan(index)

    def _cycle(self, index: int) -> Cycle | None:
        for c in self.cycles:
            if c.index == index:
                return c
        return None

    def _show_plan(self, index: int) -> None:
        c = self._cycle(index)
        sc = self.server.scene
        if c is None or c.plan is None:
            return
        com = c.plan.com
        seg = np.stack([com[:-1], com[1:]], axis=1).astype(np.float32)
        # dashes: every other segment
        sc.add_line_segments(self._layer("plan", "/plan/com"), seg[::2], COM_PLAN_COLOUR, thickness=0.01, visible=self._vis("plan"))
        sc.add_point_cloud(self._layer("plan", "/plan/landings"), c.plan.landings.astype(np.float32), COM_PLAN_COLOUR, point_size=0.05, point_shape="square", precision="float32", visible=self._vis("plan"))

    def instant(self, t: float) -> Instant | None:
        if self.reference is None or self.reference.empty:
            return None
        return self.reference.sample(t)

    def show_time(self, t: float, from_gui: bool = False) -> FrameInfo | None:
        """Pose everything at time ``t`` of the executed motion."""
        with self.lock:
            ins = self.instant(t)
            if ins is None:
                if self.terrain is not None and self.robot is not None and self.ik is not None:
                    self._pose_standing()
                return None
            self.t = ins.t
            res = None
            sc = self.server.scene
            with self.server.atomic():
                if self.ik is not None and self.robot is not None:
                    res = self.ik.solve_instant(ins, self._q)
                    if not res.reached and self._q is not None:
                        cold = self.ik.solve_instant(ins, None)
                        res = cold if cold.max_pos_error < res.max_pos_error else res
                    self._q = res.q
                    self.robot.pose(res.q)
                self._com_now.position = ins.com
                corners = ins.corners()
                in_contact = [i for i, f in enumerate(FEET) if ins.contact[f]]
                pts = corners[in_contact].reshape(-1, 3) if in_contact else np.zeros((0, 3))
                if len(pts):
                    sc.add_point_cloud(self._layer("contacts", "/contacts/corners"), pts.astype(np.float32), CONTACT_COLOUR, point_size=0.03, point_shape="circle", precision="float32", visible=self._vis("contacts"))
                scale = float(self.gui_force_scale.value) * 1e-3
                arrows = []
                for i in in_contact:
                    for c in range(4):
                        f = ins.forces[i, c]
                        if np.linalg.norm(f) > 1.0:
                            arrows.append([corners[i, c], corners[i, c] + scale * f])
                if arrows:
                    sc.add_arrows(self._layer("forces", "/forces/corners"), np.array(arrows, dtype=np.float32), FORCE_COLOUR, shaft_radius=0.006, head_radius=0.014, head_length=0.03, visible=self._vis("forces"))
                self._show_plan(ins.cycle)
                if self.gui_follow.value:
                    target = ins.com - np.array([0.0, 0.0, 0.3])
                    self.server.initial_camera.look_at = target
                    self.server.initial_camera.position = target + CAMERA_OFFSET
                    for client in self.server.get_clients().values():
                        aim(client.camera, target)
                if not from_gui:
                    self.gui_time.value = round(ins.t, 2)
                self.gui_cycle.value = ins.cycle
                if ins.cycle != self._bars_current:
                    self._bars_current = ins.cycle
                    self.gui_bars.content = timebars_html(self.cycles, current=ins.cycle)
            self.frame = FrameInfo(t=ins.t, cycle=ins.cycle, phase=ins.phase, com=ins.com, ik=res, contacts=dict(ins.contact))
            return self.frame

    def _pose_standing(self) -> None:
        """Before any cycle: Talos standing on the start patches."""
        assert self.terrain is not None and self.ik is not None and self.robot is not None
        tr = self.terrain
        feet = {f: (tr.start_feet[f], tr.start_patches[f].rotation) for f in FEET}
        res = self.ik.solve(tr.start_com, feet, None)
        self._q = res.q
        self.robot.pose(res.q)
        self._com_now.position = tr.start_com

    # ------------------------------------------------------------------ playback

    def toggle_play(self) -> None:
        self.playing = not self.playing
        if self.playing and self.reference is not None and self.t >= self.reference.duration - 1e-6:
            self.t = 0.0

    def start_playback(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._loop, name="lgrhp-playback", daemon=True)
            self._thread.start()

    def _loop(self) -> None:
        last = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            dt, last = now - last, now
            if self.playing and self.reference is not None and not self.reference.empty:
                t = self.t + dt * float(self.gui_speed.value)
                if t >= self.reference.duration:
                    t = self.reference.duration
                    self.playing = False
                self.show_time(t)
            self._stop.wait(1.0 / FRAME_RATE)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)
