"""``--view``: the tracked motion beside the plan in the viser viewer.

Built on the viewer's public API (:class:`lgrhp_viewer.scene.Viewer`, :class:`RobotMeshes`): the
viewer shows the record as usual (terrain, the plan's CoM, contacts, forces, Talos posed by IK on the
plan); this adds a second Talos at ``/tracked/talos`` posed from the simulated configurations of
``replay.json`` (orange), the tracked CoM path ``/tracked/com`` and, if the robot fell, a label at the
fall. Both robots follow the viewer's time slider and playback.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np

TRACKED_COLOUR = (240, 140, 40)
TRACKED_COM_COLOUR = (240, 140, 40)


class ReplayMotion:
    """Configurations of a replay.json, interpolated in time (joints linearly, base by nlerp)."""

    def __init__(self, doc: dict):
        if doc.get("format") != "lgrhp-track-replay/1":
            raise ValueError("not an lgrhp-track-replay/1 document")
        self.t = np.asarray(doc["t"], dtype=float)
        self.q = np.asarray(doc["q"], dtype=float)
        self.com = np.asarray(doc["com"], dtype=float)
        self.fall = doc.get("fall")
        if len(self.t) == 0:
            raise ValueError("the replay has no sample")

    @staticmethod
    def load(path: str | Path) -> "ReplayMotion":
        return ReplayMotion(json.loads(Path(path).read_text()))

    def at(self, t: float) -> np.ndarray:
        t = float(np.clip(t, self.t[0], self.t[-1]))
        i = int(np.searchsorted(self.t, t, side="right") - 1)
        i = min(max(i, 0), len(self.t) - 2) if len(self.t) > 1 else 0
        if len(self.t) == 1:
            return self.q[0].copy()
        u = (t - self.t[i]) / max(self.t[i + 1] - self.t[i], 1e-12)
        u = min(max(u, 0.0), 1.0)
        q = (1 - u) * self.q[i] + u * self.q[i + 1]
        q[3:7] /= np.linalg.norm(q[3:7])
        return q


def attach_replay(viewer, replay: ReplayMotion):
    """Add the tracked robot and CoM to a :class:`lgrhp_viewer.scene.Viewer` showing the record, and
    make its ``show_time`` pose them too. Returns the tracked robot's meshes."""
    from ..scene import RobotMeshes

    server = viewer.server
    tracked = RobotMeshes(server, viewer.talos, root="/tracked/talos")
    for h in tracked.handles:
        if h is not None:
            try:
                h.color = TRACKED_COLOUR
            except (AttributeError, TypeError):
                pass
    if len(replay.com) > 1:
        pts = replay.com.astype(np.float32)
        segs = np.stack([pts[:-1], pts[1:]], axis=1)
        server.scene.add_line_segments("/tracked/com", segs, colors=TRACKED_COM_COLOUR, thickness=3.0, thickness_units="screen")
    if replay.fall is not None and len(replay.com):
        server.scene.add_label("/tracked/fall", f"fell at {replay.fall['t']:.2f} s", position=tuple(replay.com[-1]))
    original = viewer.show_time

    def show_time(t: float, from_gui: bool = False):
        frame = original(t, from_gui)
        with viewer.lock:
            tracked.pose(replay.at(t))
        return frame

    viewer.show_time = show_time
    viewer.show_time(viewer.t)
    return tracked


def view_replay(record: str | Path, replay_path: str | Path, port: int = 8080, host: str = "127.0.0.1") -> None:
    """Serve the viewer on the record with the tracked motion beside the plan (blocks; Ctrl-C stops)."""
    import viser

    from ..ik import Talos, configure_threads
    from ..record import load_record
    from ..scene import Viewer

    configure_threads()
    episode = load_record(record)
    replay = ReplayMotion.load(replay_path)
    server = viser.ViserServer(host=host, port=port)
    viewer = Viewer(server, talos=Talos.load(), title="lgrhp tracking: plan (grey, IK) and simulation (orange)")
    viewer.show_episode(episode)
    attach_replay(viewer, replay)
    viewer.start_playback()
    print(f"viewer: http://{host}:{port} (plan in grey, tracked motion in orange); Ctrl-C to stop", flush=True)
    stop = threading.Event()
    try:
        stop.wait()
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()


def snapshot_replay(record: str | Path, replay_path: str | Path, png: str | Path, t: float, host: str = "127.0.0.1") -> Path:
    """A PNG of the viewer at time ``t`` with the tracked robot beside the plan (headless Chromium,
    :func:`lgrhp_viewer.export.capture_png`)."""
    import viser

    from ..__main__ import free_port
    from ..export import capture_png
    from ..ik import Talos, configure_threads
    from ..record import load_record
    from ..scene import Viewer

    configure_threads()
    episode = load_record(record)
    replay = ReplayMotion.load(replay_path)
    port = free_port(host)
    server = viser.ViserServer(host=host, port=port, verbose=False)
    try:
        viewer = Viewer(server, talos=Talos.load(), title="lgrhp tracking: plan (grey) and simulation (orange)")
        viewer.show_episode(episode)
        attach_replay(viewer, replay)
        viewer.show_time(t)
        capture_png(f"http://{host}:{port}", png)
    finally:
        server.stop()
    return Path(png)
