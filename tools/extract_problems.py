#!/usr/bin/env python3
"""Cycle problems out of episode records, for solver comparisons.

    python3 tools/extract_problems.py OUT_DIR RECORDS_DIR... [--ok-sample K] [--seed S]

Writes every cycle that did not converge (as `<method>_<terrain>_c<i>_<status>.json`) and a random
sample of K converged cycles (default 50). The problems carry no warm start: `lgrhp solve` on them
is a cold solve. Compare settings with tools/solve_set.sh.
"""
import glob, json, os, random, sys

def main():
    args = sys.argv[1:]
    k, seed = 50, 1
    if "--ok-sample" in args:
        i = args.index("--ok-sample"); k = int(args[i + 1]); del args[i:i + 2]
    if "--seed" in args:
        i = args.index("--seed"); seed = int(args[i + 1]); del args[i:i + 2]
    if len(args) < 2:
        sys.exit(__doc__)
    out, dirs = args[0], args[1:]
    os.makedirs(out, exist_ok=True)
    fails, oks = [], []
    for d in dirs:
        for f in sorted(glob.glob(os.path.join(d, "**", "*.json"), recursive=True)):
            r = json.load(open(f))
            if "cycles" not in r:
                continue
            for c in r["cycles"]:
                st = c["result"]["status"]
                name = f"{r['method']}_{os.path.basename(f)[:-5]}_c{c['index']}_{st}"
                (oks if st in ("converged", "near_optimal") else fails).append((name, c["problem"]))
    random.seed(seed)
    chosen = fails + random.sample(oks, min(k, len(oks)))
    for name, p in chosen:
        p = dict(p); p.pop("warm_start", None)
        json.dump(p, open(os.path.join(out, name + ".json"), "w"))
    print(f"{len(fails)} failed and {min(k, len(oks))} converged problems -> {out}")

main()
