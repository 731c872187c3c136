"""Pipeline step after ``lgrhp eval``: track a sample of each method's episodes and add a tracking table.

    python -m lgrhp_viewer.track.eval EVAL_DIR [--sample K] [--cycles C] [--force-scale S]

reads ``EVAL_DIR/records/<method>/<terrain>.json`` (what ``lgrhp eval --out EVAL_DIR`` writes), takes
for each method the first ``K`` records in name order (the same terrains for every method that has them:
a deterministic, paired sample), tracks each one (``lgrhp_viewer.track``; the first ``C`` executed
cycles, default all) and writes

* ``EVAL_DIR/tracking/<method>/<terrain>/`` — the per-episode report (track.md, track.json, plots);
* ``EVAL_DIR/tracking/tracking.json`` — every episode's metrics and a per-method summary;
* ``EVAL_DIR/tracking/tracking.md`` — the table (per episode and per method), with the command; it is
  meant to be read beside ``EVAL_DIR/report.md`` (the Rust report is not edited by this step).

Episodes that the planner itself failed are tracked over the cycles that executed before the failure.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from .. import record as rec
from . import track_episode
from .sim import SimOptions


def sample_records(eval_dir: Path, k: int) -> dict[str, list[Path]]:
    root = eval_dir / "records"
    if not root.is_dir():
        raise FileNotFoundError(f"{root} does not exist: not an `lgrhp eval --out` directory")
    out = {}
    for mdir in sorted(p for p in root.iterdir() if p.is_dir()):
        recs = sorted(mdir.glob("*.json"))
        if recs:
            out[mdir.name] = recs[:k]
    return out


def _row(m: dict) -> dict:
    return {
        "passed": m["passed"],
        "failures": m["failures"],
        "cycles": m.get("cycles_tracked"),
        "fall": m["fall"],
        "com_rms_m": m["com_rms_m"],
        "com_max_m": m["com_max_m"],
        "landing_error_max_m": m["landing_error_max_m"],
        "slip_max_m": m["slip_max_m"],
        "torque_saturation": m["torque_saturation"]["fraction"],
        "plan_friction_ratio_max": m["plan_consistency"]["max_friction_ratio"],
    }


def run(eval_dir: Path, k: int, cycles: int | None, force_scale: float, command: str, progress: bool = False, plots: bool = True) -> dict:
    sample = sample_records(eval_dir, k)
    out_root = eval_dir / "tracking"
    rows: dict[str, dict[str, dict]] = {}
    for method, paths in sample.items():
        rows[method] = {}
        for p in paths:
            ep = rec.load_record(p)
            n_exec = sum(1 for _ in rec.iter_executed(ep.cycles))
            if n_exec == 0:
                rows[method][p.stem] = {"skipped": "no executed cycle"}
                continue
            n = n_exec if cycles is None else min(cycles, n_exec)
            if progress:
                print(f"{method} / {p.stem}: tracking {n} cycles", flush=True)
            m = track_episode(
                ep,
                out_root / method / p.stem,
                SimOptions(max_cycles=n, force_scale=force_scale),
                command=f"python -m lgrhp_viewer.track {shlex.quote(str(p))} --cycles {n}"
                + (f" --force-scale {force_scale:g}" if force_scale != 1.0 else ""),
                plots=plots,
            )
            m["cycles_tracked"] = n
            rows[method][p.stem] = _row(m)
    summary = {}
    for method, eps in rows.items():
        done = [r for r in eps.values() if "skipped" not in r]
        summary[method] = {
            "episodes": len(done),
            "passed": sum(r["passed"] for r in done),
            "falls": sum(r["fall"] is not None for r in done),
            "com_rms_mean_m": (sum(r["com_rms_m"] for r in done) / len(done)) if done else None,
            "com_rms_worst_m": max((r["com_rms_m"] for r in done), default=None),
        }
    doc = {"command": command, "sample": k, "cycles": cycles, "force_scale": force_scale, "summary": summary, "episodes": rows}
    out_root.mkdir(parents=True, exist_ok=True)
    (out_root / "tracking.json").write_text(json.dumps(doc, indent=1))
    (out_root / "tracking.md").write_text(markdown(doc))
    return doc


def _cm(x) -> str:
    return "—" if x is None else f"{100 * x:.2f}"


def markdown(doc: dict) -> str:
    L = [
        "# Whole-body tracking of a sample of episodes",
        "",
        "```",
        doc["command"],
        "```",
        "",
        "Talos in MuJoCo, whole-body inverse-dynamics QP at 500 Hz (docs/tracking.md). Pass: no fall, CoM RMS ≤ 3 cm, "
        "landings within 5 cm, slip ≤ 2 cm, the plan's forces explain its motion.",
        "",
        "| method | episodes | passed | falls | mean CoM RMS (cm) | worst CoM RMS (cm) |",
        "|---|---|---|---|---|---|",
    ]
    for method, s in doc["summary"].items():
        L.append(f"| {method} | {s['episodes']} | {s['passed']} | {s['falls']} | {_cm(s['com_rms_mean_m'])} | {_cm(s['com_rms_worst_m'])} |")
    L += [
        "",
        "| method | terrain | cycles | verdict | fall | CoM RMS / max (cm) | landing max (cm) | slip max (cm) | torque sat. | plan max friction ratio |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for method, eps in doc["episodes"].items():
        for name, r in eps.items():
            if "skipped" in r:
                L.append(f"| {method} | {name} | 0 | skipped: {r['skipped']} | | | | | | |")
                continue
            fall = "—" if r["fall"] is None else f"{r['fall']['t']:.2f} s (cycle {r['fall']['cycle']})"
            verdict = "pass" if r["passed"] else "fail: " + "; ".join(r["failures"])
            L.append(
                f"| {method} | [{name}]({method}/{name}/track.md) | {r['cycles']} | {verdict} | {fall} | "
                f"{_cm(r['com_rms_m'])} / {_cm(r['com_max_m'])} | {_cm(r['landing_error_max_m'])} | {_cm(r['slip_max_m'])} | "
                f"{100 * r['torque_saturation']:.1f} % | {r['plan_friction_ratio_max']:.3f} |"
            )
    return "\n".join(L) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m lgrhp_viewer.track.eval", description=__doc__.split("\n\n")[0])
    ap.add_argument("eval_dir", help="an `lgrhp eval --out` directory (with records/<method>/*.json)")
    ap.add_argument("--sample", type=int, default=2, help="episodes per method (the first K by name; default 2)")
    ap.add_argument("--cycles", type=int, help="track at most C executed cycles of each episode (default all)")
    ap.add_argument("--force-scale", type=float, default=1.0, help="scale the plans' forces (a sanity check: 0.5 must fail)")
    ap.add_argument("--progress", action="store_true")
    a = ap.parse_args(argv)
    command = "python -m lgrhp_viewer.track.eval " + " ".join(shlex.quote(x) for x in (argv if argv is not None else sys.argv[1:]))
    try:
        doc = run(Path(a.eval_dir), a.sample, a.cycles, a.force_scale, command, a.progress)
    except (FileNotFoundError, rec.RecordError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for method, s in doc["summary"].items():
        print(f"{method}: {s['passed']}/{s['episodes']} passed, {s['falls']} falls, mean CoM RMS {_cm(s['com_rms_mean_m'])} cm")
    print(f"table: {Path(a.eval_dir) / 'tracking' / 'tracking.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
