#!/usr/bin/env python3
"""Run the independent checker `check_plan.py` over every converged cycle of episode records.

    python3 tools/check_records.py RECORD.json|DIR ... [--checker PATH] [--tol 1e-6]

DIR is searched recursively for *.json episode records (e.g. an `lgrhp eval --out` directory).
The checker defaults to ../shared/tools/check_plan.py beside the checkout, or $LGRHP_SHARED/tools.
Exit 0 if every converged plan passes, 1 if one does not, 2 for bad input.

The shared checker knows one friction model, the authors' pyramid |f.t_x|, |f.t_y| <= MU f.n with
MU = 0.3. Each record is checked with the model it was planned with (its config's `friction` and
`mu`, default pyramid and 0.3) by setting the checker's MU: a pyramid at mu checks with MU = mu,
the inscribed pyramid with MU = mu/sqrt(2) (both exact); the cone with MU = mu, the pyramid around
it (a necessary condition only: `lgrhp check` checks the cone itself).
"""
import importlib.util
import json
import math
import os
import sys


def checker_mu(config):
    """The shared checker's MU for a record's friction model and coefficient."""
    friction = config.get("friction", "pyramid")
    mu = config.get("mu") or 0.3
    if friction == "inscribed":
        return mu / math.sqrt(2.0)
    if friction in ("pyramid", "cone"):
        return mu
    raise ValueError(f"unknown friction model {friction!r}")


def load_checker(path):
    spec = importlib.util.spec_from_file_location("check_plan", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def default_checker():
    here = os.path.dirname(os.path.abspath(__file__))
    cands = [os.path.join(here, "..", "..", "shared", "tools", "check_plan.py")]
    if os.environ.get("LGRHP_SHARED"):
        cands.insert(0, os.path.join(os.environ["LGRHP_SHARED"], "tools", "check_plan.py"))
    for c in cands:
        if os.path.isfile(c):
            return c
    return None


def records(paths):
    for p in paths:
        if os.path.isdir(p):
            for root, _, files in os.walk(p):
                for f in sorted(files):
                    if f.endswith(".json"):
                        yield os.path.join(root, f)
        else:
            yield p


def main(argv):
    tol, checker, paths = 1e-6, None, []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a == "--tol":
            tol = float(argv[i + 1]); i += 1
        elif a == "--checker":
            checker = argv[i + 1]; i += 1
        else:
            paths.append(a)
        i += 1
    checker = checker or default_checker()
    if not checker:
        print("check_records: check_plan.py not found (use --checker PATH)", file=sys.stderr)
        return 2
    if not paths:
        print(__doc__, file=sys.stderr)
        return 2
    cp = load_checker(checker)
    n_rec = n_plans = n_bad = 0
    worst = 0.0
    for path in records(paths):
        with open(path) as f:
            rec = json.load(f)
        if not isinstance(rec, dict) or "cycles" not in rec or "terrain" not in rec:
            continue  # metrics.json and other files of an eval directory
        n_rec += 1
        try:
            cp.MU = checker_mu(rec.get("config", {}))
        except ValueError as e:
            print(f"{path}: {e}", file=sys.stderr)
            return 2
        for c in rec["cycles"]:
            if c["result"]["status"] != "converged":
                continue
            n_plans += 1
            report, ok = cp.check(c["problem"], c["result"], tol)
            worst = max(worst, report["max_violation"])
            if not ok:
                n_bad += 1
                print(f"{path}: cycle {c['index']}: max violation {report['max_violation']:.2e}")
    print(f"check_plan.py over {n_rec} records: {n_plans} converged plans, {n_bad} failing at tol {tol:g}, "
          f"largest violation {worst:.2e}")
    if n_rec == 0:
        print("check_records: no episode record found", file=sys.stderr)
        return 2
    return 1 if n_bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
