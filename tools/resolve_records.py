#!/usr/bin/env python3
"""Re-solve every cycle of episode records without a clock, under one or more solver settings.

    python3 tools/resolve_records.py RECORDS_DIR [--lgrhp BIN] [--out FILE.json]
        --variant NAME ONE_STEP.json RESCUE.json [--variant ...]

Each cycle's problem (as the record keeps it, warm start included) is solved with
`lgrhp solve P --settings S`: S = ONE_STEP.json for a 1-step problem (LG-RHP's own solve),
RESCUE.json for a longer one (a rescue), both with `time_limit_s` 3600 added unless given, so that
iterations, not the machine's load, end every solve. Prints per variant and kind the statuses,
SQP iterations (median, mean, max), interior-point iterations (total, median) and solve time, and
with --out writes one row per cycle and variant. Online statuses differ where the budget's
deadline stopped a solve; this shows what the solver itself does on the cycles an evaluation met.
"""
import collections
import glob
import json
import os
import statistics
import subprocess
import sys
import tempfile


def parse(argv):
    if len(argv) < 1 or argv[0] in ("-h", "--help"):
        sys.exit(__doc__)
    a = {"records": argv[0], "lgrhp": "target/release/lgrhp", "out": None, "variants": []}
    i = 1
    while i < len(argv):
        if argv[i] == "--lgrhp":
            a["lgrhp"] = argv[i + 1]; i += 2
        elif argv[i] == "--out":
            a["out"] = argv[i + 1]; i += 2
        elif argv[i] == "--variant":
            a["variants"].append(tuple(argv[i + 1:i + 4])); i += 4
        else:
            sys.exit(f"unknown argument {argv[i]!r}\n{__doc__}")
    if not a["variants"] or any(len(v) != 3 for v in a["variants"]):
        sys.exit("give at least one --variant NAME ONE_STEP.json RESCUE.json")
    return a


def settings_file(path, tmp):
    s = json.load(open(path))
    s.setdefault("time_limit_s", 3600)
    f = os.path.join(tmp, f"s{abs(hash(path))}.json")
    json.dump(s, open(f, "w"))
    return f


def main():
    a = parse(sys.argv[1:])
    files = sorted(glob.glob(os.path.join(a["records"], "**", "*.json"), recursive=True))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        sfiles = {v[0]: (settings_file(v[1], tmp), settings_file(v[2], tmp)) for v in a["variants"]}
        for f in files:
            r = json.load(open(f))
            if "cycles" not in r:
                continue
            for c in r["cycles"]:
                p = c["problem"]
                n = len(p["horizon"]) if isinstance(p["horizon"], list) else p["horizon"]
                pf = os.path.join(tmp, "p.json")
                json.dump(p, open(pf, "w"))
                for name, (one, rescue) in sfiles.items():
                    out = os.path.join(tmp, "r.json")
                    proc = subprocess.run(
                        [a["lgrhp"], "solve", pf, "--settings", one if n == 1 else rescue,
                         "--compact", "--out", out], capture_output=True, text=True)
                    if proc.returncode != 0:
                        sys.exit(f"{f} cycle {c['index']}: {proc.stderr.strip()}")
                    j = json.load(open(out))
                    rows.append({"record": os.path.relpath(f, a["records"]), "cycle": c["index"],
                                 "variant": name, "kind": "one-step" if n == 1 else "rescue",
                                 "status": j["status"], "iterations": j["iterations"],
                                 "qp_iterations": j["solver"]["qp_iterations"],
                                 "solve_ms": j["solve_ms"], "objective": j["objective"]})
    if a["out"]:
        json.dump(rows, open(a["out"], "w"), indent=0)
    groups = collections.defaultdict(list)
    for row in rows:
        groups[(row["variant"], row["kind"])].append(row)
    for (name, kind), g in sorted(groups.items()):
        st = collections.Counter(x["status"] for x in g)
        its = [x["iterations"] for x in g]
        ip = [x["qp_iterations"] for x in g]
        print(f"{name:>10} {kind:>8}: {len(g)} solves, " + ", ".join(f"{k} {v}" for k, v in sorted(st.items())))
        print(f"{'':>20} SQP iterations median {statistics.median(its)} mean {sum(its)/len(its):.2f} "
              f"max {max(its)}; IP iterations total {sum(ip)} median {statistics.median(ip)}; "
              f"solve time total {sum(x['solve_ms'] for x in g)/1e3:.1f} s")


if __name__ == "__main__":
    main()
