"""Pipeline step after ``lgrhp eval``: track a sample of each method's episodes and add a tracking table.

    python -m lgrhp_viewer.track.eval EVAL_DIR [--sample K] [--successes] [--cycles C] [--force-scale S]

reads ``EVAL_DIR/records/<method>/<terrain>.json`` (what ``lgrhp eval --out EVAL_DIR`` writes), takes
for each method the first ``K`` records in name order (the same terrains for every method that has them:
a deterministic, paired sample; with ``--successes`` only the episodes the planner completed with
every cycle online, with ``--completed`` those it completed in whatever time), tracks each one (``lgrhp_viewer.track``; the first ``C`` executed
cycles, default all) and writes

* ``EVAL_DIR/tracking/<method>/<terrain>/`` — the per-episode report (track.md, track.json, plots);
* ``EVAL_DIR/tracking/tracking.json`` — every episode's metrics and a per-method summary;
* ``EVAL_DIR/tracking/tracking.md`` — the table (per episode and per method), with the command; it is
  meant to be read beside ``EVAL_DIR/report.md`` (the Rust report is not edited by this step).

Episodes that the planner itself failed are tracked over the cycles that executed before the failure.
Each row says what the planner did (``planned``: completed, every cycle online) beside what the robot
did, so an episode that plans online but falls is counted as such (``online_but_fell``).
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


def planned_online(summary: dict) -> bool:
    """The planner's episodic success: every requested cycle converged, none over its budget."""
    return bool(summary.get("completed")) and summary.get("over_budget_cycles", 0) == 0


def completed(summary: dict) -> bool:
    """Every requested cycle converged, in whatever time (the ground truth's success)."""
    return bool(summary.get("completed"))


def sample_records(eval_dir: Path, k: int, successes: bool = False, only_completed: bool = False) -> dict[str, list[Path]]:
    root = eval_dir / "records"
    if not root.is_dir():
        raise FileNotFoundError(f"{root} does not exist: not an `lgrhp eval --out` directory")
    out = {}
    for mdir in sorted(p for p in root.iterdir() if p.is_dir()):
        recs = sorted(mdir.glob("*.json"))
        if successes or only_completed:
            keep = planned_online if successes else completed
            recs = [r for r in recs if keep(json.loads(r.read_text()).get("summary", {}))]
        if recs:
            out[mdir.name] = recs[:k]
    return out


def _row(m: dict, planned: bool) -> dict:
    return {
        "planned": planned,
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


def run(
    eval_dir: Path,
    k: int,
    cycles: int | None,
    force_scale: float,
    command: str,
    progress: bool = False,
    plots: bool = True,
    successes: bool = False,
    only_completed: bool = False,
) -> dict:
    sample = sample_records(eval_dir, k, successes, only_completed)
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
            rows[method][p.stem] = _row(m, planned_online(ep.summary))
    summary = {method: summarize(eps) for method, eps in rows.items()}
    doc = {
        "command": command,
        "sample": k,
        "successes_only": successes,
        "completed_only": only_completed,
        "cycles": cycles,
        "force_scale": force_scale,
        "summary": summary,
        "episodes": rows,
    }
    out_root.mkdir(parents=True, exist_ok=True)
    (out_root / "tracking.json").write_text(json.dumps(doc, indent=1))
    (out_root / "tracking.md").write_text(markdown(doc))
    return doc


def summarize(eps: dict[str, dict]) -> dict:
    """A method's tracked episodes in figures: falls (and of them the episodes the planner completed
    online), CoM error, slip and torque saturation."""
    done = [r for r in eps.values() if "skipped" not in r]
    mean = lambda key: (sum(r[key] for r in done) / len(done)) if done else None  # noqa: E731
    return {
        "episodes": len(done),
        "planned_online": sum(r["planned"] for r in done),
        "passed": sum(r["passed"] for r in done),
        "falls": sum(r["fall"] is not None for r in done),
        "online_but_fell": sum(r["planned"] and r["fall"] is not None for r in done),
        "com_rms_mean_m": mean("com_rms_m"),
        "com_rms_worst_m": max((r["com_rms_m"] for r in done), default=None),
        "com_max_worst_m": max((r["com_max_m"] for r in done), default=None),
        "slip_max_worst_m": max((r["slip_max_m"] for r in done), default=None),
        "torque_saturation_mean": mean("torque_saturation"),
    }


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
        "| method | episodes | planned online | passed | falls | online but fell | mean CoM RMS (cm) | worst CoM RMS / max (cm) | worst slip (cm) | mean torque sat. |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for method, s in doc["summary"].items():
        sat = "—" if s["torque_saturation_mean"] is None else f"{100 * s['torque_saturation_mean']:.1f} %"
        L.append(
            f"| {method} | {s['episodes']} | {s['planned_online']} | {s['passed']} | {s['falls']} | {s['online_but_fell']} | "
            f"{_cm(s['com_rms_mean_m'])} | {_cm(s['com_rms_worst_m'])} / {_cm(s['com_max_worst_m'])} | "
            f"{_cm(s['slip_max_worst_m'])} | {sat} |"
        )
    L += [
        "",
        "| method | terrain | planned online | cycles | verdict | fall | CoM RMS / max (cm) | landing max (cm) | slip max (cm) | torque sat. | plan max friction ratio |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for method, eps in doc["episodes"].items():
        for name, r in eps.items():
            if "skipped" in r:
                L.append(f"| {method} | {name} | | 0 | skipped: {r['skipped']} | | | | | | |")
                continue
            fall = "—" if r["fall"] is None else f"{r['fall']['t']:.2f} s (cycle {r['fall']['cycle']})"
            verdict = "pass" if r["passed"] else "fail: " + "; ".join(r["failures"])
            L.append(
                f"| {method} | [{name}]({method}/{name}/track.md) | {'yes' if r['planned'] else 'no'} | {r['cycles']} | {verdict} | {fall} | "
                f"{_cm(r['com_rms_m'])} / {_cm(r['com_max_m'])} | {_cm(r['landing_error_max_m'])} | {_cm(r['slip_max_m'])} | "
                f"{100 * r['torque_saturation']:.1f} % | {r['plan_friction_ratio_max']:.3f} |"
            )
    return "\n".join(L) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m lgrhp_viewer.track.eval", description=__doc__.split("\n\n")[0])
    ap.add_argument("eval_dir", help="an `lgrhp eval --out` directory (with records/<method>/*.json)")
    ap.add_argument("--sample", type=int, default=2, help="episodes per method (the first K by name; default 2)")
    ap.add_argument("--successes", action="store_true", help="only the episodes the planner completed with every cycle online")
    ap.add_argument("--completed", action="store_true", help="only the episodes the planner completed, in whatever time (offline planners: the ground truth)")
    ap.add_argument("--cycles", type=int, help="track at most C executed cycles of each episode (default all)")
    ap.add_argument("--force-scale", type=float, default=1.0, help="scale the plans' forces (a sanity check: 0.5 must fail)")
    ap.add_argument("--progress", action="store_true")
    a = ap.parse_args(argv)
    command = "python -m lgrhp_viewer.track.eval " + " ".join(shlex.quote(x) for x in (argv if argv is not None else sys.argv[1:]))
    try:
        doc = run(
            Path(a.eval_dir), a.sample, a.cycles, a.force_scale, command, a.progress,
            successes=a.successes, only_completed=a.completed,
        )
    except (FileNotFoundError, rec.RecordError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for method, s in doc["summary"].items():
        print(
            f"{method}: {s['passed']}/{s['episodes']} passed, {s['falls']} falls "
            f"({s['online_but_fell']} of them planned online), mean CoM RMS {_cm(s['com_rms_mean_m'])} cm, "
            f"worst slip {_cm(s['slip_max_worst_m'])} cm"
        )
    print(f"table: {Path(a.eval_dir) / 'tracking' / 'tracking.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
