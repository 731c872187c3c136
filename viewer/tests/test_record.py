"""Reading real episode records into the reference motion, and bad records."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import run_viewer_cli
from lgrhp_viewer.record import (
    FEET,
    KNOTS_PER_STEP,
    RecordError,
    episode_from_json,
    load_record,
)
from lgrhp_viewer.swing import LIFT_FRACTION
from lgrhp_viewer.timebars import timebar_rows, timebars_html, timebars_markdown

MASS = 95.0  # the planner's mass (formulation 1.1)
G = np.array([0.0, 0.0, -9.80665])


@pytest.fixture(scope="module", params=["lg", "long"])
def episode(request, record_lg, record_long):
    return load_record(record_lg if request.param == "lg" else record_long)


def test_record_shapes(episode):
    assert episode.cycles, "the record has cycles"
    for c in episode.cycles:
        n = len(c.horizon)
        assert c.plan is not None and c.plan.steps == n
        assert len(c.plan.durations) == 3 * n
        assert len(c.plan.com) == KNOTS_PER_STEP * n + 1
        kt = c.plan.knot_times()
        assert np.all(np.diff(kt) > 0)
        # the executed step lasts motion_s
        assert kt[KNOTS_PER_STEP] == pytest.approx(c.motion_s, abs=1e-9)


def test_cycles_chain(episode):
    """Cycle r+1 starts at knot 24 of cycle r: the swing foot stands on the landing point, and the
    reference's time runs on without a gap."""
    ref = episode.reference()
    assert len(ref) == len(episode.cycles)
    assert ref.duration == pytest.approx(sum(c.motion_s for c in episode.cycles), abs=1e-9)
    for a, b in zip(episode.cycles, episode.cycles[1:]):
        assert b.swing == a.stance
        np.testing.assert_allclose(b.feet[a.swing], a.plan.landings[0], atol=1e-6)
        np.testing.assert_allclose(b.feet[a.stance], a.feet[a.stance], atol=1e-12)
        assert ref.cycle_start[b.index] == pytest.approx(ref.cycle_start[a.index] + a.motion_s)
        # the landing patch of a is where a's swing foot stands in b
        np.testing.assert_allclose(b.patches[a.swing].vertices, a.horizon[0].vertices)


def test_support_patches_from_terrain(episode):
    """The live viewer derives the feet's patches from the terrain; they agree with the record's problems."""
    for c in episode.cycles:
        sp = episode.terrain.support_patches(c.index, c.swing)
        for f in FEET:
            np.testing.assert_allclose(sp[f].vertices, c.patches[f].vertices)
        np.testing.assert_allclose(episode.terrain.patches[c.index].vertices, c.horizon[0].vertices)


def test_dynamics_from_reconstructed_contacts(episode):
    """The reference's corner positions and forces reproduce the planner's centroidal dynamics:
    m (v[k+1] - v[k]) / h = Σ f + m g and (L[k+1] - L[k]) / h = Σ (corner - c) × f at every
    executed knot, which checks the feet (stance, landing), the patch frames and the corner order."""
    ref = episode.reference()
    worst_lin = worst_ang = 0.0
    for c in ref.cycles:
        kt = c.plan.knot_times()
        for k in range(KNOTS_PER_STEP):
            ins = ref.instant_at_knot(c.index, k)
            h = kt[k + 1] - kt[k]
            lin = MASS * (c.plan.com_vel[k + 1] - c.plan.com_vel[k]) / h - (ins.forces.sum(axis=(0, 1)) + MASS * G)
            corners = ins.corners()
            tau = sum(np.cross(corners[i, j] - c.plan.com[k], ins.forces[i, j]) for i in range(2) for j in range(4))
            ang = (c.plan.ang_mom[k + 1] - c.plan.ang_mom[k]) / h - tau
            worst_lin = max(worst_lin, float(np.abs(lin).max()))
            worst_ang = max(worst_ang, float(np.abs(ang).max()))
            # no force on a foot in the air
            for i, f in enumerate(FEET):
                if not ins.contact[f]:
                    assert np.abs(ins.forces[i]).max() < 1e-6
    assert worst_lin < 1e-3, worst_lin
    assert worst_ang < 1e-3, worst_ang


def test_sample_matches_knots_and_is_continuous(episode):
    ref = episode.reference()
    for i, t in enumerate(ref.times):
        s = ref.sample(t)
        np.testing.assert_allclose(s.com, ref.com[i], atol=1e-9)
    ts = ref.times_for(200.0)
    pts = np.array([ref.sample(t).com for t in ts])
    feet = np.array([[ref.sample(t).feet[f] for f in FEET] for t in ts])
    dt = ts[1] - ts[0]
    assert np.abs(np.diff(pts, axis=0)).max() < 0.02  # 5 ms apart: no jumps
    # the swing foot moves no faster than its minimum-jerk line over its travel phases (peak
    # 1.875 d / (w T)) plus its lift's rise allow, in the fastest swing of the episode; a jump would
    # be a whole step length
    def peak_speed(c):
        s = ref.swings[c.index]
        w = s.travel[1] - s.travel[0]
        rise = max(abs(s.vertical(x)[1]) for x in np.linspace(0.0, 1.0, 201))
        return (1.875 / w * np.linalg.norm(c.plan.landings[0] - c.feet[c.swing]) + rise) / c.plan.durations[1]

    peak = max(peak_speed(c) for c in ref.cycles)
    assert np.abs(np.diff(feet, axis=0)).max() <= 1.05 * peak * dt
    assert 1.05 * peak * dt < 0.1, "a step's length is a jump"


def test_swing_arc(episode):
    ref = episode.reference()
    c = ref.cycles[0]
    kt = ref._knot_t[c.index]
    lift, land = kt[8], kt[16]
    mid = ref.sample(0.5 * (lift + land))
    assert mid.phase == "swing" and not mid.contact[c.swing] and mid.contact[c.stance]
    assert mid.swing_s == pytest.approx(0.5)
    # mid-swing: half-way along the straight line, the bump's apex above it
    swing = ref.swings[c.index]
    assert swing.lift is None and swing.travel == (LIFT_FRACTION, 1.0 - LIFT_FRACTION)  # the bump
    straight = 0.5 * (c.feet[c.swing] + c.plan.landings[0])
    np.testing.assert_allclose(mid.feet[c.swing], straight + [0.0, 0.0, swing.height], atol=1e-9)
    assert swing.height >= 0.06
    before, after = ref.sample(lift - 1e-6), ref.sample(land + 1e-6)
    np.testing.assert_allclose(before.feet[c.swing], c.feet[c.swing], atol=1e-9)
    np.testing.assert_allclose(after.feet[c.swing], c.plan.landings[0], atol=1e-9)
    np.testing.assert_allclose(after.rotations[c.swing], c.horizon[0].rotation, atol=1e-9)
    # the arc leaves and lands with zero velocity
    eps = 1e-4
    for s in (0.0, 1.0 - eps):
        v = (swing.at_phase(s + eps)[0] - swing.at_phase(s)[0]) / eps
        assert np.linalg.norm(v) < 1e-2


def test_lg_rhp_local_objective(record_lg):
    ep = load_record(record_lg)
    assert ep.method == "lg-rhp"
    for c in ep.cycles:
        assert c.local_objective is not None
        # the oracle's landing target and the TO's choice are both near the landing patch
        assert np.linalg.norm(c.local_objective.landing - c.landing) < 0.5


def test_timebars(record_lg):
    obj = json.loads(record_lg.read_text())
    ep = episode_from_json(obj)
    rows = timebar_rows(ep.cycles)
    assert [r.cycle for r in rows] == list(range(len(ep.cycles)))
    assert rows[0].budget_s is None and rows[1].budget_s is None
    for r, c in zip(rows, obj["cycles"]):
        assert r.compute_s == c["compute_s"] and r.budget_s == c["budget_s"]
        assert r.over_budget == (c["online"] is False)
    # make cycle 2 over budget: red, marked, in the table
    obj["cycles"][2]["compute_s"] = obj["cycles"][2]["budget_s"] * 3
    obj["cycles"][2]["online"] = False
    ep2 = episode_from_json(obj)
    html = timebars_html(ep2.cycles)
    assert html.count("data-over='1'") == 1 and "data-cycle='2' data-over='1'" in html
    assert "OVER BUDGET" in html
    table = timebars_markdown(ep2.cycles)
    line = [l for l in table.splitlines() if l.startswith("| 2 |")][0]
    assert "**no**" in line and f"{obj['cycles'][2]['compute_s']:.3f}" in line


@pytest.mark.parametrize(
    "mutate, needle",
    [
        (lambda r: r.pop("cycles"), 'missing field "cycles"'),
        (lambda r: r["cycles"][1]["result"]["plan"]["knots"].pop(), "record.cycles[1].result.plan.knots: 24 knots"),
        (lambda r: r["cycles"][0]["problem"].__setitem__("swing", "middle"), "record.cycles[0].problem.swing"),
        (lambda r: r["cycles"][2]["result"]["plan"]["knots"][3]["com"].__setitem__(1, "x"), "record.cycles[2].result.plan.knots[3].com[1]"),
        (lambda r: r.__setitem__("version", 7), "record.version"),
        (lambda r: r["terrain"]["patches"][0].pop(), "record.terrain.patches[0]"),
    ],
)
def test_malformed_record(record_lg, tmp_path, mutate, needle):
    obj = json.loads(record_lg.read_text())
    mutate(obj)
    with pytest.raises(RecordError) as e:
        episode_from_json(obj)
    assert needle in str(e.value)


def test_cli_bad_input(record_lg, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"version": 1, "cycles": [')
    r = run_viewer_cli("--record", str(bad), "--no-robot", "--exit")
    assert r.returncode == 2
    assert "not valid JSON" in r.stderr and "Traceback" not in r.stderr
    r = run_viewer_cli("--record", str(tmp_path / "missing.json"), "--no-robot", "--exit")
    assert r.returncode == 2 and "cannot read the record" in r.stderr and "Traceback" not in r.stderr
    obj = json.loads(record_lg.read_text())
    del obj["cycles"][0]["result"]["plan"]["landings"]
    bad.write_text(json.dumps(obj))
    r = run_viewer_cli("--record", str(bad), "--no-robot", "--exit")
    assert r.returncode == 2 and 'record.cycles[0].result.plan: missing field "landings"' in r.stderr
    assert "Traceback" not in r.stderr


def test_failed_cycle_ends_the_motion(record_lg):
    obj = json.loads(record_lg.read_text())
    obj["cycles"][2]["result"]["status"] = "time_limit"
    obj["cycles"][2]["motion_s"] = 0.0
    ep = episode_from_json(obj)
    assert [c.executes for c in ep.cycles] == [True, True, False, True]
    ref = ep.reference()
    assert len(ref) == 2 and ref.duration == pytest.approx(ep.cycles[0].motion_s + ep.cycles[1].motion_s)
    assert ref.sample(1e9).cycle == 1  # clamped to the end of the executed motion
    assert "#7a3f9d" in timebars_html(ep.cycles)  # the failed cycle's bar
    # a result without a plan is read too (and does not execute)
    obj["cycles"][2]["result"].pop("plan")
    ep = episode_from_json(obj)
    assert ep.cycles[2].plan is None and not ep.cycles[2].executes and len(ep.reference()) == 2


def test_rest_episode_body(record_lg):
    """GET /api/episodes/{id} wraps the record: the viewer reads that body too."""
    obj = json.loads(record_lg.read_text())
    ep = episode_from_json({"id": 3, "status": "done", "record": obj})
    assert len(ep.cycles) == len(obj["cycles"]) and ep.method == "lg-rhp"
