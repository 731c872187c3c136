#!/bin/bash
# Solves every problem of a directory with given solver settings and summarises.
#   tools/solve_set.sh SETTINGS.json PROBLEM_DIR [JOBS]
# Problems named *_converged.json / *_near_optimal.json count as "previously converged", the rest
# as "previously failed" (the names tools/extract_problems.py writes). Prints one line per group:
# successes (converged or near_optimal), median iterations and the total solve time.
set -euo pipefail
S=$1; DIR=$2; JOBS=${3:-2}
BIN=${LGRHP_BIN:-$(dirname "$0")/../target/release/lgrhp}
OUT=$(mktemp)
ls "$DIR"/*.json | xargs -P "$JOBS" -I{} sh -c "r=\$('$BIN' solve {} --settings '$S' --compact 2>/dev/null | python3 -c 'import json,sys; d=json.load(sys.stdin); print(d[\"status\"], d[\"iterations\"], round(d[\"solve_ms\"]))'); echo \"\$(basename {} .json) \$r\"" > "$OUT"
python3 - "$OUT" <<'PY'
import sys
rows = [l.split() for l in open(sys.argv[1])]
def group(sel, label):
    ok = [r for r in sel if r[1] in ("converged", "near_optimal")]
    conv = [r for r in sel if r[1] == "converged"]
    its = sorted(int(r[2]) for r in ok) or [0]
    ms = sum(int(r[3]) for r in sel)
    print(f"{label}: {len(ok)}/{len(sel)} succeed ({len(conv)} converged), median iterations {its[len(its)//2]}, total {ms/1000:.0f} s")
prev_ok = lambda r: r[0].endswith("_converged") or r[0].endswith("_near_optimal")
group([r for r in rows if not prev_ok(r)], "previously failed")
group([r for r in rows if prev_ok(r)], "previously converged")
PY
rm -f "$OUT"
