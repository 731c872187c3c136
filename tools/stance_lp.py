#!/usr/bin/env python3
"""Independent check of `lgrhp terrain stances`: the largest-margin double support of every step of a
terrain, as a linear program solved by scipy's HiGHS (the Rust side uses Clarabel).

Variables: the two feet's on-surface coordinates (a1, a2) with p = p3 + a1 (p1 - p2) + a2 (p2 - p3),
the CoM c and the margin s. Rows (each with unit normal g in CoM / relative-foot space, so s is in
metres): K_f R_f^T (c - p_f) <= k_f for both feet, 0.6 <= n_f . (c - p_f) <= 0.8 for both feet,
Q R_ref^T (p_moving - p_ref) <= q both ways; the foot rectangles (0.22 x 0.12 m) inside their patches
exactly. Maximise s (capped at 1). Negative s: no double support exists.

usage: python3 tools/stance_lp.py TERRAIN.json [STEP ...]     (needs numpy and scipy)
"""
import json
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import linprog

POLY = Path(__file__).resolve().parent.parent / "crates/ocp/data/talos_kinematics_polytopes.json"


def load_polytopes():
    d = json.loads(POLY.read_text())
    a = lambda k: np.array(d[k], dtype=float)
    com = {"L": (a("K_CoM_in_Left_Contact"), a("k_CoM_in_Left_Contact")),
           "R": (a("K_CoM_in_Right_Contact"), a("k_CoM_in_Right_Contact"))}
    rel = {("R", "L"): (a("Q_Right_Contact_in_Left_Contact"), a("q_Right_Contact_in_Left_Contact")),
           ("L", "R"): (a("Q_Left_Contact_in_Right_Contact"), a("q_Left_Contact_in_Right_Contact"))}
    return com, rel


def frame(vertices):
    p = np.array(vertices, dtype=float)
    r1, r2 = p[0] - p[1], p[1] - p[2]             # along x (p2 -> p1) and y (p3 -> p2)
    tx, ty = r1 / np.linalg.norm(r1), r2 / np.linalg.norm(r2)
    n = np.cross(tx, ty)
    return dict(p3=p[2], r1=r1, r2=r2, R=np.column_stack([tx, ty, n]),
                l1=np.linalg.norm(r1), l2=np.linalg.norm(r2))


def double_support(left, right, com, rel):
    f = {"L": (frame(left), 0), "R": (frame(right), 2)}
    rows, rhs = [], []

    def kin(g, b, coeffs, const):   # g . (point) <= b with point affine in x
        row = np.zeros(8)
        for j, v in coeffs:
            row[j] += v
        row[7] = np.linalg.norm(g)
        rows.append(row)
        rhs.append(b - const)

    for side, (fr, a) in f.items():
        K, k = com[side]
        for g0, b in list(zip(K @ fr["R"].T, k)) + [(fr["R"][:, 2], 0.8), (-fr["R"][:, 2], -0.6)]:
            g = np.asarray(g0)
            kin(g, b, [(4, g[0]), (5, g[1]), (6, g[2]), (a, -g @ fr["r1"]), (a + 1, -g @ fr["r2"])], -g @ fr["p3"])
    for mv, rf in (("R", "L"), ("L", "R")):
        (fm, am), (fr, ar) = f[mv], f[rf]
        Q, q = rel[(mv, rf)]
        for g, b in zip(Q @ fr["R"].T, q):
            kin(g, b, [(am, g @ fm["r1"]), (am + 1, g @ fm["r2"]), (ar, -g @ fr["r1"]), (ar + 1, -g @ fr["r2"])],
                g @ (fm["p3"] - fr["p3"]))
    # rectangles: for axis-aligned-in-plane rectangles the foot fits iff a in [0.11/l1, 1 - 0.11/l1] etc.
    bounds = []
    for side in ("L", "R"):
        fr = f[side][0]
        bounds += [(0.11 / fr["l1"], 1 - 0.11 / fr["l1"]), (0.06 / fr["l2"], 1 - 0.06 / fr["l2"])]
    bounds += [(None, None)] * 3 + [(None, 1.0)]
    cost = np.zeros(8)
    cost[7] = -1
    res = linprog(cost, A_ub=np.array(rows), b_ub=np.array(rhs), bounds=bounds, method="highs")
    return res.x[7] if res.status == 0 else None


def main():
    terrain = json.load(open(sys.argv[1]))
    steps = [int(s) for s in sys.argv[2:]]
    com, rel = load_polytopes()
    left, right = terrain["start"]["left_patch"], terrain["start"]["right_patch"]
    swing_left = terrain["start"].get("swing", "left") == "left"
    print(f"start  margin {double_support(left, right, com, rel):+.6f}" if not steps else "", end="")
    for k, patch in enumerate(terrain["patches"]):
        if swing_left:
            left = patch
        else:
            right = patch
        swing_left = not swing_left
        if not steps or k in steps:
            m = double_support(left, right, com, rel)
            print(f"\nstep {k:3d} margin {m:+.6f}" if m is not None else f"\nstep {k:3d} foot does not fit", end="")
    print()


if __name__ == "__main__":
    main()
