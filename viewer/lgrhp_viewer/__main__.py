"""``python -m lgrhp_viewer``: replay an episode record, or follow a live `lgrhp serve` session.

    python -m lgrhp_viewer --record EPISODE.json
    python -m lgrhp_viewer --server ws://127.0.0.1:8080/ws [--session ID] [--token T]

It prints the viser URL to open. ``--export-html``, ``--export-mesh`` and ``--snapshot`` write a
static page, the terrain mesh and a PNG (headless Chromium); with ``--exit`` the viewer stops after
writing them.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import sys
import threading
from pathlib import Path


def free_port(host: str) -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m lgrhp_viewer", description=__doc__.split("\n\n")[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--record", metavar="EPISODE.json", help="an episode record (lgrhp episode --out, or GET /api/episodes/{id})")
    src.add_argument("--server", metavar="WS_URL", help="the WebSocket URL of lgrhp serve, e.g. ws://127.0.0.1:8080/ws")
    p.add_argument("--session", help="join this session (default: create one)")
    p.add_argument("--token", default=os.environ.get("LGRHP_TOKEN"), help="the server's access token (default $LGRHP_TOKEN)")
    p.add_argument("--terrain-id", type=int, default=1, help="terrain of a created session (default 1)")
    p.add_argument("--method", default="lg-rhp", choices=["lg-rhp", "long"], help="method of a created session")
    p.add_argument("--cycles", type=int, default=10, help="cycles of a created session")
    p.add_argument("--host", default="127.0.0.1", help="where viser listens (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8081, help="viser's port (0: a free one; default 8081)")
    p.add_argument("--time", type=float, default=None, help="start at this time of the motion (s)")
    p.add_argument("--cycle", type=int, default=None, help="start at the start of this cycle")
    p.add_argument("--play", action="store_true", help="start playing")
    p.add_argument("--no-robot", action="store_true", help="do not load Talos (no IK)")
    p.add_argument("--export-html", metavar="FILE.html", help="write the scene as a static HTML page")
    p.add_argument("--export-mesh", metavar="FILE.glb", help="write the terrain as a mesh (.glb, .ply, .obj, .stl)")
    p.add_argument("--snapshot", metavar="FILE.png", help="write a PNG screenshot (headless Chromium)")
    p.add_argument("--exit", action="store_true", help="exit after the exports instead of serving")
    p.add_argument("--ik-report", action="store_true", help="solve the IK at every executed knot of the record, print its accuracy and exit")
    return p.parse_args(argv)


def _fail(msg: str) -> int:
    print(f"lgrhp_viewer: error: {msg}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from .record import RecordError
    from .protocol import ProtocolError
    from .ik import TalosNotFound, configure_threads
    from .export import ExportError

    configure_threads()
    try:
        return _run(args)
    except (RecordError, ProtocolError, TalosNotFound, ExportError) as e:
        return _fail(str(e))
    except OSError as e:
        return _fail(f"{e.strerror or e}{': ' + e.filename if getattr(e, 'filename', None) else ''}")
    except KeyboardInterrupt:
        return 0


def _run(args: argparse.Namespace) -> int:
    from .record import RecordError, load_record
    from .protocol import LiveClient, Protocol, fetch_schema

    # read the input first: a bad record or an unreachable server fails before anything starts
    episode = load_record(args.record) if args.record else None
    if args.ik_report:
        if episode is None:
            raise RecordError("--ik-report needs --record")
        return ik_report(episode)
    protocol = Protocol(fetch_schema(args.server, args.token)) if args.server else None

    import viser

    from .ik import Talos
    from .scene import Viewer

    talos = None if args.no_robot else Talos.load()
    port = free_port(args.host) if args.port == 0 else args.port
    server = viser.ViserServer(host=args.host, port=port, verbose=False)
    url = f"http://{args.host if args.host != '0.0.0.0' else 'localhost'}:{server.get_port()}/"
    out_dir = Path(args.export_html or args.snapshot or ".").resolve().parent
    viewer = Viewer(server, talos=talos, title="lgrhp viewer", export_dir=out_dir)
    client = None
    try:
        if episode is not None:
            viewer.show_episode(episode)
        else:
            assert protocol is not None
            create = {"terrain_id": args.terrain_id, "method": args.method, "cycles": args.cycles}
            client = LiveClient(args.server, session=args.session, token=args.token, create=create, protocol=protocol, on_change=viewer.show_session)
            client.start()
            viewer.show_session("session", client.state)
            viewer.add_live_controls(
                step=lambda: client.request({"type": "step"}),
                run=lambda n: client.request({"type": "run", "cycles": n}),
                stop=lambda: client.request({"type": "stop"}),
            )
            print(f"lgrhp_viewer: following session {client.state.session} on {args.server}", flush=True)
        if viewer.reference is not None and not viewer.reference.empty:
            if args.cycle is not None:
                viewer.show_cycle(args.cycle)
            elif args.time is not None:
                viewer.show_time(args.time)
        print(f"lgrhp_viewer: viser at {url}", flush=True)
        exports(viewer, args, url)
        if args.exit:
            return 0
        viewer.playing = bool(args.play)
        viewer.start_playback()
        stop = threading.Event()
        signal.signal(signal.SIGTERM, lambda *_: stop.set())
        while not stop.wait(0.5):
            if client is not None and client.failure:
                print(f"lgrhp_viewer: error: {client.failure}", file=sys.stderr)
                return 2
        return 0
    finally:
        viewer.close()
        if client is not None:
            client.close()
        server.stop()


def ik_report(episode) -> int:
    """IK at every executed knot (warm-started along the motion): accuracy and time per solve."""
    import time

    import numpy as np

    from .geometry import rotation_angle
    from .ik import FEET, Talos, WholeBodyIK

    talos = Talos.load()
    ik = WholeBodyIK(talos)
    instants = episode.reference().knot_instants()
    t0 = time.perf_counter()
    results = ik.solve_sequence(instants)
    dt = time.perf_counter() - t0
    com = pos = rot = 0.0
    for ins, r in zip(instants, results):  # measured by forward kinematics
        com = max(com, float(np.linalg.norm(talos.com(r.q) - ins.com)))
        for f in FEET:
            p, rr = talos.sole_placement(r.q, f)
            pos = max(pos, float(np.linalg.norm(p - ins.feet[f])))
            rot = max(rot, rotation_angle(rr, ins.rotations[f]))
    reached = sum(r.reached for r in results)
    print(f"{episode.source}: {len(episode.reference())} executed cycles, {len(results)} knots")
    print(f"reached (CoM and soles within 1 mm, soles within 1 deg): {reached}/{len(results)}")
    print(f"worst CoM error {com * 1e3:.2e} mm, sole position {pos * 1e3:.2e} mm, sole orientation {np.degrees(rot):.2e} deg")
    print(f"iterations mean {np.mean([r.iterations for r in results]):.1f}, max {max(r.iterations for r in results)}; "
          f"{1e3 * dt / max(len(results), 1):.2f} ms per solve")
    return 0 if reached == len(results) else 1


def exports(viewer, args: argparse.Namespace, url: str) -> None:
    from .export import capture_png, export_html
    from .terrain_mesh import export_terrain_mesh

    if args.export_html:
        print(f"lgrhp_viewer: wrote {export_html(viewer, args.export_html)}", flush=True)
    if args.export_mesh and viewer.terrain is not None:
        print(f"lgrhp_viewer: wrote {export_terrain_mesh(viewer.terrain, args.export_mesh)}", flush=True)
    if args.snapshot:
        capture_png(url, args.snapshot)
        print(f"lgrhp_viewer: wrote {args.snapshot}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
