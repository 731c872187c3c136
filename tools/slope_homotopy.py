#!/usr/bin/env python3
"""Continuation in a slope's tilt: is a cycle that fails on a steep patch solvable at all?

Takes one cycle of an episode record, optionally re-plans it with a longer horizon from the
record's terrain, and solves it with the steepest horizon patch flattened: each vertex height z
replaced by z̄ + λ (z − z̄) (z̄ the patch's mean height; λ = 0 is level, 1 the real slope), for a
sequence of λ, each solve warm-started from the last converged plan. Where the real problem fails
from its own warm start, this tells whether a plan can be followed from an easy slope to the real
one, and the steepest tilt at which it still converges.

    lgrhp episode --terrain terrains/cs2/validation/cs2-seed-1004.json --method long --lookahead 3 \\
        --preset data --out ep1004.json
    python3 tools/slope_homotopy.py ep1004.json --cycle 4 --lambdas 0,0.5,0.75,0.8,0.9,1

Prints one line per λ (tilt, status, iterations, time, objective). Standard library only.
"""

import argparse
import copy
import json
import math
import os
import subprocess
import sys
import tempfile


def sub(a, b):
    return [x - y for x, y in zip(a, b)]


def cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def tilt_deg(patch):
    """The patch's tilt from level, from its vertex order (t_x = p1 − p2, t_y = p2 − p3)."""
    n = cross(sub(patch[0], patch[1]), sub(patch[1], patch[2]))
    norm = math.sqrt(sum(x * x for x in n))
    return math.degrees(math.acos(max(-1.0, min(1.0, n[2] / norm))))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("record", help="episode record (lgrhp episode --out)")
    ap.add_argument("--cycle", type=int, required=True, help="cycle index in the record")
    ap.add_argument("--horizon", type=int, help="re-plan with this many steps from the record's terrain")
    ap.add_argument("--lambdas", default="0,0.25,0.5,0.75,1", help="comma-separated tilt fractions")
    ap.add_argument("--preset", default="data", help="solver preset (default data: no wall-clock limit)")
    ap.add_argument("--lgrhp", default=os.environ.get("LGRHP", "target/release/lgrhp"), help="the lgrhp binary")
    a = ap.parse_args()

    rec = json.load(open(a.record))
    cycles = [c for c in rec["cycles"] if c["index"] == a.cycle]
    if not cycles:
        sys.exit(f"slope_homotopy: the record has no cycle {a.cycle}")
    problem = copy.deepcopy(cycles[0]["problem"])
    problem.pop("warm_start", None)
    if a.horizon:
        if problem.get("local_objective"):
            sys.exit("slope_homotopy: an LG-RHP cycle (local objective) cannot take a longer horizon")
        patches = rec["terrain"]["patches"][a.cycle : a.cycle + a.horizon]
        if len(patches) < a.horizon:
            sys.exit(f"slope_homotopy: the terrain has only {len(patches)} patches from step {a.cycle}")
        problem["horizon"] = patches
    tilts = [tilt_deg(p) for p in problem["horizon"]]
    k = max(range(len(tilts)), key=lambda i: tilts[i])
    slope = problem["horizon"][k]
    zbar = sum(v[2] for v in slope) / 4
    print(f"cycle {a.cycle}, {len(tilts)} steps, horizon tilts {[round(t, 1) for t in tilts]} deg; "
          f"continuation on step {k + 1} ({tilts[k]:.1f} deg)")
    warm = None
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "problem.json")
        for lam in (float(x) for x in a.lambdas.split(",")):
            p = copy.deepcopy(problem)
            p["horizon"][k] = [[v[0], v[1], zbar + lam * (v[2] - zbar)] for v in slope]
            if warm is not None:
                p["warm_start"] = warm
            with open(path, "w") as f:
                json.dump(p, f)
            out = subprocess.run([a.lgrhp, "solve", path, "--preset", a.preset], capture_output=True, text=True)
            if out.returncode != 0:
                sys.exit(out.stderr.strip())
            r = json.loads(out.stdout)
            print(f"lambda {lam:.2f}  tilt {tilt_deg(p['horizon'][k]):5.1f} deg  {r['status']:<20} "
                  f"{r['iterations']:>3} it  {r['solve_ms'] / 1e3:7.2f} s  objective {r['objective']:.4f}",
                  flush=True)
            if r["status"] == "converged":
                warm = r["plan"]


if __name__ == "__main__":
    main()
