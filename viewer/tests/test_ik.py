"""Whole-body IK accuracy over the knots of real episode records."""

from __future__ import annotations

import numpy as np
import pytest

from lgrhp_viewer.geometry import rotation_angle
from lgrhp_viewer.ik import FEET, WholeBodyIK, talos_files
from lgrhp_viewer.record import load_record

MM = 1e-3
DEG = np.deg2rad(1.0)


def test_talos_from_installed_package(talos):
    files = talos_files()
    assert "site-packages" in str(files.urdf) and files.urdf.name == "talos_reduced.urdf"
    assert talos.model.nq == 39 and talos.model.nv == 38
    assert talos.mass == pytest.approx(90.27, abs=0.01)
    assert len(talos.active_v) == 20  # base 6 + legs 12 + torso 2


@pytest.mark.parametrize("which", ["lg", "long"])
def test_ik_over_record_knots(talos, record_lg, record_long, which):
    """Every executed knot: soles within 1 mm and 1° of their targets and the CoM within 1 mm,
    checked by forward kinematics independently of the solver's own report; joints within limits."""
    ep = load_record(record_lg if which == "lg" else record_long)
    instants = ep.reference().knot_instants()
    assert len(instants) == 25 * len(ep.cycles)
    ik = WholeBodyIK(talos)
    results = ik.solve_sequence(instants)
    m = talos.model
    lo, hi = np.array(m.lowerPositionLimit[7:]), np.array(m.upperPositionLimit[7:])
    unreached = [i for i, r in enumerate(results) if not r.reached]
    # all the targets of these records are reachable with the soles flat on the patches
    assert unreached == [], f"unreached knots {unreached}"
    worst = {"com": 0.0, "pos": 0.0, "rot": 0.0}
    for ins, r in zip(instants, results):
        assert np.all(r.q[7:] >= lo - 1e-9) and np.all(r.q[7:] <= hi + 1e-9)
        com = talos.com(r.q)
        worst["com"] = max(worst["com"], float(np.linalg.norm(com - ins.com)))
        for f in FEET:
            p, rot = talos.sole_placement(r.q, f)
            worst["pos"] = max(worst["pos"], float(np.linalg.norm(p - ins.feet[f])))
            worst["rot"] = max(worst["rot"], rotation_angle(rot, ins.rotations[f]))
        # the base stays roughly upright (the posture term works in the null space)
        R = talos.pin.Quaternion(r.q[3:7]).matrix()
        assert np.degrees(np.arccos(R[2, 2])) < 20.0
    assert worst["com"] <= MM and worst["pos"] <= MM and worst["rot"] <= DEG, worst


def test_ik_reports_unreachable(talos, record_lg):
    ins = load_record(record_lg).reference().knot_instants()[0]
    ik = WholeBodyIK(talos)
    far = ins.com + np.array([0.0, 0.0, 1.0])  # 1.75 m above the soles: the legs are too short
    feet = {f: (ins.feet[f], ins.rotations[f]) for f in FEET}
    r = ik.solve(far, feet)
    assert not r.reached and r.com_error > 0.1
    ok = ik.solve(ins.com, feet)
    assert ok.reached and ok.com_error < 1e-6
