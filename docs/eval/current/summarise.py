#!/usr/bin/env python3
"""The figures of README.md and docs/eval/current/README.md from an evaluation's output directory:
rates with 95 % Wilson intervals from metrics.json, and (with the records) which over-budget
cycles of completed episodes were look-ahead rescues.

    python3 docs/eval/current/summarise.py EVAL_DIR [EVAL_DIR ...]
"""
import glob
import json
import math
import sys


def wilson(k, n, z=1.96):
    if n == 0:
        return float("nan"), float("nan"), float("nan")
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return 100 * p, 100 * (c - h), 100 * (c + h)


def show(label, k, n):
    p, lo, hi = wilson(k, n)
    print(f"  {label}: {k}/{n} = {p:.2f} % [{lo:.1f}, {hi:.1f}]")


def main():
    for d in sys.argv[1:]:
        for m in json.load(open(f"{d}/metrics.json")):
            print(f"{d}: {m['method']}")
            show("scored cycles converged", round(m["offline_pct"] * m["attempted"] / 100), m["attempted"])
            show("scored cycles online", m["online"], m["attempted"])
            show("episodes completed", m["episodes_completed"], m["episodes"])
            show("episodic success (Table V)", m["episodic_success"], m["episodic_counted"])
            g = m.get("ground_truth_population")
            if g:
                show("crossable: episodic success", g["episodic_success"], g["episodic_counted"])
                show("crossable: episodes completed", g["episodes_completed"], g["episodes"])
                show("crossable: scored cycles online", g["online"], g["attempted"])
            c, b = m["online_compute_s"]["mean"], m["online_budget_s"]["mean"]
            print(f"  online cycles: {c:.3f} s of {b:.3f} s ({100 * c / b:.1f} %); checker failures {m['check_failures']} of {m['plans_checked']}")
        late = {"rescue": 0, "other": 0}
        for f in glob.glob(f"{d}/records/*/*.json"):
            r = json.load(open(f))
            if not r["summary"]["completed"]:
                continue
            for cy in r["cycles"]:
                if cy.get("online") is False:
                    rescue = any("rescue" in a["start"] for a in cy["attempts"])
                    late["rescue" if rescue else "other"] += 1
        if any(late.values()):
            print(f"  over-budget cycles of completed episodes: {late['rescue']} rescues, {late['other']} others")


if __name__ == "__main__":
    main()
