"""Dynamic feasibility check: track an episode's plan on the full Talos in a physics simulation.

``python -m lgrhp_viewer.track EPISODE.json [--out DIR] [--view]`` simulates Talos (the installed
example-robot-data model) in MuJoCo, starting from the episode's initial state, and tracks the executed
part of every cycle with a whole-body inverse-dynamics QP (Pinocchio + Clarabel) at 500 Hz; it writes a
report (JSON, Markdown, plots) and a replay of the tracked motion. See docs/tracking.md.

Modules: ``robot`` (the Pinocchio and MuJoCo models), ``reference`` (record → reference with
accelerations and feed-forward wrench), ``controller`` (the QP), ``sim`` (the loop, contact schedule, fall
detection), ``report`` (metrics, verdict, plots), ``eval`` (a sample of an eval directory's episodes),
``view`` (replay beside the plan in viser).
"""

from __future__ import annotations

import json
import shlex
import sys
from pathlib import Path

from .. import record as rec
from .report import Criteria, metrics, write_report
from .sim import SimOptions, Tracker

__all__ = ["track_episode", "Criteria", "SimOptions", "Tracker"]


def track_episode(
    episode: rec.Episode | str | Path,
    out_dir: str | Path | None = None,
    options: SimOptions | None = None,
    criteria: Criteria | None = None,
    title: str | None = None,
    command: str | None = None,
    plots: bool = True,
) -> dict:
    """Track one episode; returns the metrics (with ``passed`` / ``failures``) and, with ``out_dir``,
    writes ``track.json``, ``track.md``, ``replay.json`` and the plots there (``metrics["files"]``);
    ``metrics["replay"]`` is the replay document (:func:`replay_document`)."""
    if not isinstance(episode, rec.Episode):
        src = str(episode)
        episode = rec.load_record(episode)
    else:
        src = episode.source
    tracker = Tracker(episode, options)
    out = tracker.run()
    m = metrics(out, criteria)
    out["replay_doc"] = replay_document(tracker, out, src)
    if title is None:
        title = f"{episode.method or 'episode'} on {episode.terrain.name} ({len(tracker.ref.cycles)} cycles)"
        if tracker.opt.force_scale != 1.0:
            title += f", forces x {tracker.opt.force_scale:g}"
        if abs(tracker.opt.mu - 0.3) > 1e-12:
            title += f", simulated mu = {tracker.opt.mu:g}"
    m["title"] = title
    m["record"] = src
    if out_dir is not None:
        m["files"] = write_report(out, m, Path(out_dir), title, command, plots=plots)
    m["replay"] = out["replay_doc"]  # not written into track.json (replay.json has it)
    return m


def replay_document(tracker: Tracker, out: dict, source: str) -> dict:
    """What a viewer needs to replay the tracked motion beside the plan: Pinocchio configurations
    (free flyer ``x y z qx qy qz qw`` then the joints in ``joint_names`` order) at 50 Hz, the record
    they track, and the planned and tracked CoM at 100 Hz."""
    return {
        "format": "lgrhp-track-replay/1",
        "record": source,
        "model": "example-robot-data talos_reduced.urdf (Pinocchio free flyer)",
        "joint_names": tracker.robot.joint_names,
        "t": out["replay"]["t"],
        "q": out["replay"]["q"],
        "com_t": out["log"]["t"],
        "com": out["log"]["com"],
        "com_plan": out["log"]["com_ref"],
        "fall": out["fall"],
    }


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(
        prog="python -m lgrhp_viewer.track",
        description="Track an episode record's plan with a whole-body controller on Talos in MuJoCo.",
    )
    ap.add_argument("record", help="episode record (lgrhp episode --out)")
    ap.add_argument("--out", help="report directory (default: <record stem>.track/ beside the record)")
    ap.add_argument("--cycles", type=int, help="track only the first N cycles")
    ap.add_argument("--force-scale", type=float, default=1.0,
                    help="scale the plan's forces (0.5: a deliberately infeasible plan)")
    ap.add_argument("--mu", type=float, default=0.3,
                    help="friction coefficient of the simulation and the controller (default 0.3, the planner's)")
    ap.add_argument("--controller-mu", type=float, default=None,
                    help="friction coefficient of the controller's cones alone (default: --mu)")
    ap.add_argument("--cone", choices=("elliptic", "pyramidal"), default="elliptic",
                    help="MuJoCo's friction cone (default elliptic: the true Coulomb cone)")
    ap.add_argument("--impratio", type=float, default=10.0,
                    help="MuJoCo's frictional-to-normal impedance ratio (default 10; MuJoCo's own 1 lets loaded soles creep)")
    ap.add_argument("--noslip", type=int, default=0, metavar="N",
                    help="iterations of MuJoCo's no-slip solver (default 0: off)")
    ap.add_argument("--view", action="store_true", help="then replay the tracked motion beside the plan in viser")
    ap.add_argument("--port", type=int, default=8080, help="viser port for --view")
    ap.add_argument("--snapshot", metavar="FILE.png", help="also save a PNG of the viewer (plan and tracked robot; headless Chromium)")
    ap.add_argument("--snapshot-time", type=float, default=None, help="time of the snapshot (s; default: the middle of the motion)")
    ap.add_argument("--progress", action="store_true", help="print the CoM error every second of simulated time")
    a = ap.parse_args(argv)
    out_dir = Path(a.out) if a.out else Path(a.record).with_suffix(".track")
    try:
        episode = rec.load_record(a.record)
    except rec.RecordError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    command = "python -m lgrhp_viewer.track " + " ".join(shlex.quote(x) for x in (argv if argv is not None else sys.argv[1:]))
    m = track_episode(
        episode,
        out_dir,
        SimOptions(max_cycles=a.cycles, force_scale=a.force_scale, progress=a.progress, mu=a.mu,
                   controller_mu=a.controller_mu, cone=a.cone, impratio=a.impratio, noslip_iterations=a.noslip),
        command=command,
    )
    summary = {k: m[k] for k in ("title", "passed", "failures", "com_rms_m", "com_max_m", "landing_error_max_m", "slip_max_m", "fall")}
    summary["torque_saturation_fraction"] = m["torque_saturation"]["fraction"]
    print(json.dumps(summary, indent=2))
    print(f"report: {m['files']['markdown']}")
    if a.snapshot:
        from .view import snapshot_replay

        t_snap = a.snapshot_time if a.snapshot_time is not None else 0.5 * m["simulated_s"]
        print(f"snapshot: {snapshot_replay(a.record, m['files']['replay'], a.snapshot, t_snap)}")
    if a.view:
        from .view import view_replay

        view_replay(a.record, m["files"]["replay"], port=a.port)
    return 0 if m["passed"] else 1
