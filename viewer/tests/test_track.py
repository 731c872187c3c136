"""The whole-body tracking check (lgrhp_viewer.track, issue 7).

A 2-cycle LG-RHP episode on the moderate demo terrain is planned by the `lgrhp` binary inside the test,
then tracked in MuJoCo. The feasible plan must be tracked without a fall and within 3 cm CoM RMS; the
same plan with its forces halved (a deliberately infeasible plan) must make the checker fail, and must
do so in simulation (fall or CoM error), not only in the plan's own algebra.

The binary comes from conftest's ``lgrhp`` fixture ($LGRHP_BIN or target/release/lgrhp, built if
missing). Each tracking run simulates 5.4 s and takes about 15-30 s on one core.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("clarabel")
pytest.importorskip("pinocchio")

from lgrhp_viewer import record as rec  # noqa: E402
from lgrhp_viewer.track import SimOptions, track_episode  # noqa: E402
from lgrhp_viewer.track.reference import TrackingReference  # noqa: E402
from lgrhp_viewer.track.report import Criteria  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
CYCLES = 2


@pytest.fixture(scope="module")
def episode_path(lgrhp, tmp_path_factory) -> Path:
    """A 2-cycle LG-RHP record on the moderate demo terrain, planned now (``lgrhp`` is conftest's)."""
    out = tmp_path_factory.mktemp("track") / "lg2.json"
    subprocess.run(
        [str(lgrhp), "episode", "--terrain", str(ROOT / "terrains/demo/moderate.json"), "--method", "lg-rhp",
         "--cycles", str(CYCLES), "--out", str(out), "--quiet"],
        check=True,
        cwd=ROOT,
        capture_output=True,
    )
    return out


@pytest.fixture(scope="module")
def episode(episode_path) -> rec.Episode:
    return rec.load_record(episode_path)


def test_models_agree():
    """MuJoCo's Talos (converted at run time) is the controller's Pinocchio Talos: same mass, same
    mass matrix at a random configuration, same sole frames."""
    import mujoco
    import pinocchio as pin

    from lgrhp_viewer.track.robot import FEET, build_mujoco, load_pinocchio

    pt = load_pinocchio()
    terrain = rec.Terrain.from_json(json.loads((ROOT / "terrains/demo/moderate.json").read_text()))
    mj, idx = build_mujoco([terrain.start_patches["left"], terrain.start_patches["right"]])
    assert abs(mj.body_mass.sum() - pt.mass) < 1e-6
    d = mujoco.MjData(mj)
    rng = np.random.default_rng(3)
    q = pt.q_half_sitting.copy()
    q[7:] += rng.uniform(-0.2, 0.2, size=len(q) - 7)
    q[3:7] = pin.Quaternion(pin.utils.rpyToMatrix(0.1, -0.2, 0.3)).coeffs()
    d.qpos[0:3] = q[0:3]
    d.qpos[3:7] = [q[6], q[3], q[4], q[5]]
    for n, j in zip(pt.joint_names, range(7, len(q))):
        d.qpos[idx["qpos"][n]] = q[j]
    mujoco.mj_forward(mj, d)
    Mm = np.zeros((mj.nv, mj.nv))
    mujoco.mj_fullM(mj, d, Mm)
    R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    T = np.zeros((mj.nv, pt.model.nv))
    T[0:3, 0:3] = R
    T[3:6, 3:6] = np.eye(3)
    for i, n in enumerate(pt.joint_names):
        T[idx["dof"][n], 6 + i] = 1.0
    M = pin.crba(pt.model, pt.data, q)
    M = np.triu(M) + np.triu(M, 1).T
    assert np.abs(T.T @ Mm @ T - M).max() < 1e-9
    pin.framesForwardKinematics(pt.model, pt.data, q)
    for f in FEET:
        assert np.allclose(pt.data.oMf[pt.sole_ids[f]].translation, d.xpos[mj.body(f"{f}_sole_link").id], atol=1e-9)


def test_reference_follows_the_plan(episode):
    """The reference passes through every planned knot, its feed-forward acceleration is the plan's
    forces' (so halving them changes it), and the swing arc lands on the planned point."""
    ref = TrackingReference(episode, 90.27)
    for i, c in enumerate(ref.cycles):
        kt = ref.knot_t[i]
        for k in range(0, 24, 5):
            r = ref.at(kt[k] + 1e-9)
            assert np.allclose(r.com, c.plan.com[k], atol=1e-6)
        # velocity is the derivative of the position
        t = 0.5 * (kt[3] + kt[4])
        dc = (ref.at(t + 1e-6).com - ref.at(t - 1e-6).com) / 2e-6
        assert np.allclose(dc, ref.at(t).com_vel, atol=1e-5)
        s = ref.swings[i]
        p, *_ = s.pose(s.t1)
        assert np.linalg.norm(p - c.plan.landings[0]) < 2e-3
    half = TrackingReference(episode, 90.27, force_scale=0.5)
    r1, r2 = ref.at(1.0), half.at(1.0)
    assert abs((r1.com_acc[2] + 9.80665) - 2 * (r2.com_acc[2] + 9.80665)) < 1e-9
    assert ref.plan_consistency()["max_velocity_residual"] < 1e-6
    assert half.plan_consistency()["max_velocity_residual"] > 0.1


@pytest.fixture(scope="module")
def tracked(episode, tmp_path_factory):
    """The 2-cycle episode tracked once, without plots (the report's plots need matplotlib)."""
    return track_episode(episode, options=SimOptions())


def test_short_episode_is_tracked(tracked):
    m = tracked
    assert m["fall"] is None, m["fall"]
    assert m["com_rms_m"] <= 0.03, m["com_rms_m"]
    assert m["com_max_m"] <= 0.06, m["com_max_m"]
    assert m["missed_landings"] == 0
    assert all(l["error"] is not None and l["error"] < 0.05 for l in m["landings"]), m["landings"]
    assert m["slip_max_m"] < 0.02
    # the slip diagnostics: the contact points move at least as far as the sole origin (their
    # centre), and the controller's corner forces stay inside its cone (0.98 mu)
    for st in m["stances"]:
        assert st["max_corner_slip"] >= st["max_slip"] - 1e-9, st
        assert st["max_friction_qp"] <= 0.98 * 0.3 + 1e-3, st
    assert m["qp"]["fallbacks"] == 0
    assert m["passed"], m["failures"]


def test_infeasible_plan_fails_the_check(episode):
    """Forces scaled by 0.5: the plan's forces no longer explain its motion. The checker must fail,
    and the simulation itself must show it (a fall or a CoM error beyond the bound)."""
    m = track_episode(episode, options=SimOptions(force_scale=0.5), criteria=Criteria())
    assert not m["passed"]
    assert m["tracking_failures"], m["failures"]
    assert m["fall"] is not None or m["com_rms_m"] > 0.03


def test_eval_step_writes_a_table(episode_path, tmp_path):
    """`python -m lgrhp_viewer.track.eval`: a fake eval directory with one record per method, one
    cycle tracked each; the table names both and the per-episode reports exist."""
    from lgrhp_viewer.track import eval as track_eval

    for method in ("lg-rhp", "long-n2"):
        d = tmp_path / "records" / method
        d.mkdir(parents=True)
        shutil.copy(episode_path, d / "moderate-seed-1.json")
    doc = track_eval.run(tmp_path, k=1, cycles=1, force_scale=1.0, command="test", plots=False)
    assert set(doc["summary"]) == {"lg-rhp", "long-n2"}
    for method in ("lg-rhp", "long-n2"):
        row = doc["episodes"][method]["moderate-seed-1"]
        assert row["cycles"] == 1 and row["passed"], row
        assert (tmp_path / "tracking" / method / "moderate-seed-1" / "track.json").is_file()
        assert row["planned"] == track_eval.planned_online(json.loads(episode_path.read_text())["summary"])
    s = doc["summary"]["lg-rhp"]
    assert (s["episodes"], s["passed"], s["falls"], s["online_but_fell"]) == (1, 1, 0, 0)
    assert 0 <= s["slip_max_worst_m"] < 0.02 and s["com_max_worst_m"] >= s["com_rms_worst_m"]
    md = (tmp_path / "tracking" / "tracking.md").read_text()
    planned = s["planned_online"]
    assert f"| lg-rhp | 1 | {planned} | 1 | 0 | 0 |" in md


def test_eval_step_samples_successes_and_counts_an_online_fall(tmp_path):
    """--successes keeps only the episodes planned online; a planned-online episode that falls is
    counted as `online_but_fell` (the summary is computed from the rows)."""
    from lgrhp_viewer.track import eval as track_eval

    d = tmp_path / "records" / "lg-rhp"
    d.mkdir(parents=True)
    ok = {"completed": True, "over_budget_cycles": 0}
    (d / "a.json").write_text(json.dumps({"summary": ok}))
    (d / "b.json").write_text(json.dumps({"summary": {"completed": False, "over_budget_cycles": 0}}))
    (d / "c.json").write_text(json.dumps({"summary": {"completed": True, "over_budget_cycles": 2}}))
    assert [p.name for p in track_eval.sample_records(tmp_path, 10, successes=True)["lg-rhp"]] == ["a.json"]
    assert len(track_eval.sample_records(tmp_path, 10)["lg-rhp"]) == 3
    done = track_eval.sample_records(tmp_path, 10, only_completed=True)["lg-rhp"]
    assert [p.name for p in done] == ["a.json", "c.json"]
    row = {"com_rms_m": 0.05, "com_max_m": 0.3, "slip_max_m": 0.04, "torque_saturation": 0.1, "passed": False}
    eps = {
        "a": dict(row, planned=True, fall={"t": 3.0, "cycle": 1}),
        "b": dict(row, planned=False, fall={"t": 2.0, "cycle": 1}),
        "c": dict(row, planned=True, fall=None, com_rms_m=0.01, com_max_m=0.02, slip_max_m=0.005, passed=True),
        "d": {"skipped": "no executed cycle"},
    }
    s = track_eval.summarize(eps)
    assert (s["episodes"], s["planned_online"], s["passed"], s["falls"], s["online_but_fell"]) == (3, 2, 1, 2, 1)
    assert s["slip_max_worst_m"] == 0.04 and abs(s["com_rms_mean_m"] - 0.11 / 3) < 1e-12


def test_view_replays_beside_the_plan(episode, tracked):
    """--view: the tracked robot is added to the viewer's scene and follows its time."""
    viser = pytest.importorskip("viser")
    from lgrhp_viewer.__main__ import free_port
    from lgrhp_viewer.ik import Talos
    from lgrhp_viewer.scene import Viewer
    from lgrhp_viewer.track.view import ReplayMotion, attach_replay

    replay = ReplayMotion(tracked["replay"])
    q = replay.at(1.0)
    assert q.shape == (39,) and abs(np.linalg.norm(q[3:7]) - 1) < 1e-9
    server = viser.ViserServer(host="127.0.0.1", port=free_port("127.0.0.1"), verbose=False)
    try:
        v = Viewer(server, talos=Talos.load())
        v.show_episode(episode)
        robot = attach_replay(v, replay)
        v.show_time(1.0)
        i = next(i for i, h in enumerate(robot.handles) if h is not None)
        placements = robot.talos.visual_placements(replay.at(1.0))
        assert np.allclose(robot.handles[i].position, placements[i][0], atol=1e-6)
    finally:
        server.stop()


def test_tables_track_each_suite_beside_the_planning_tables(lgrhp, tmp_path):
    """`lgrhp tables` runs the tracking step itself (this venv's Python): CS1's first episode of each
    method over one cycle, and the report carries the tracking table from tracking.json."""
    import sys

    out = tmp_path / "tables"
    r = subprocess.run(
        [
            str(lgrhp), "tables", "--out", str(out), "--cs2", "none", "--cs1-methods", "long:1",
            "--limit", "1", "--cycles", "2", "--jobs", "1",
            "--track", "1", "--track-cycles", "1", "--viewer-python", sys.executable,
        ],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "cs1" / "tracking" / "tracking.json").read_text())
    assert doc["cycles"] == 1 and doc["sample"] == 1
    methods = set(doc["summary"])
    assert "long-n1" in methods, methods
    report = (out / "report.md").read_text()
    assert "## Whole-body tracking (Talos in MuJoCo)" in report
    s = doc["summary"]["long-n1"]
    assert f"| long-n1 | {s['episodes']} | {s['planned_online']} | {s['passed']} | {s['falls']} |" in report
