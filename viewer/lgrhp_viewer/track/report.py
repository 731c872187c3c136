"""Metrics, verdict, JSON / Markdown report and plots of one tracking run.

Metrics (all from the simulation, sampled at 100 Hz):

* CoM tracking error ``|c − c_ref|`` (RMS and max) against the planned CoM, and per axis;
* foot placement error at each landing: the sole's position when it touched down minus the plan's
  landing point (and the touch-down time minus the planned one);
* contact slip: the largest in-plane displacement of a sole from where it touched down, per stance;
* fall: when, in which cycle, why (see :mod:`.sim`);
* torque saturation: the fraction of control steps with a joint at its URDF limit, per joint;
* forces: the simulated contact force of each foot against the plan's (scaled to the robot's mass);
* the plan's own consistency: do its forces explain its CoM velocity and angular momentum (1.6.2)?

Verdict (:class:`Criteria`): a run **passes** when the robot did not fall, the CoM RMS error is at most
3 cm, every landing is within 5 cm of the plan, no stance slips more than 2 cm, and the plan's forces
explain its own motion. Each failed criterion is named in ``failures``.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..record import FEET


@dataclass
class Criteria:
    com_rms: float = 0.03  # m
    landing_error: float = 0.05  # m
    slip: float = 0.02  # m
    plan_velocity_residual: float = 1e-3  # m/s per knot interval


def metrics(out: dict, criteria: Criteria | None = None) -> dict:
    crit = criteria or Criteria()
    log = out["log"]
    t = np.array(log["t"])
    com = np.array(log["com"])
    ref = np.array(log["com_ref"])
    err = np.linalg.norm(com - ref, axis=1) if len(t) else np.zeros(0)
    am = np.array(log["ang_mom"])
    am_ref = np.array(log["ang_mom_ref"])
    fs = np.array(log["force_sim"])
    fp = np.array(log["force_plan"])
    cp = np.array(log["contact_plan"], dtype=bool)
    landings = []
    for l in out["landings"]:
        e = None if l.actual is None else np.asarray(l.actual) - l.planned
        landings.append(
            {
                "cycle": l.cycle,
                "foot": l.foot,
                "t_planned": l.t_planned,
                "t_contact": l.t_contact,
                "planned": l.planned.tolist(),
                "actual": None if l.actual is None else np.asarray(l.actual).tolist(),
                "error": None if e is None else float(np.linalg.norm(e)),
                "error_xy": None if e is None else float(np.linalg.norm(e[:2])),
                "late_s": None if l.t_contact is None else float(l.t_contact - l.t_planned),
            }
        )
    reached = [l for l in landings if l["error"] is not None]
    fall = out["fall"]
    # landings planned before the fall (or the end) that never happened count as missed
    t_end = fall["t"] if fall else out["duration_s"]
    missed = [l for l in landings if l["error"] is None and l["t_planned"] <= t_end]
    force_err = {}
    for j, f in enumerate(FEET):
        if len(t) and cp[:, j].any():
            d = fs[cp[:, j], j] - fp[cp[:, j], j]
            force_err[f] = {
                "rms_n": float(np.sqrt(np.mean(np.sum(d**2, axis=1)))),
                "rms_normal_z_n": float(np.sqrt(np.mean(d[:, 2] ** 2))),
            }
    slip_max = max([s["max_slip"] for s in out["stances"]], default=0.0)
    cons = out["plan_consistency"]
    m = {
        "duration_s": out["duration_s"],
        "simulated_s": float(t[-1]) if len(t) else 0.0,
        "completed": fall is None,
        "fall": fall,
        "com_rms_m": float(np.sqrt(np.mean(err**2))) if len(err) else None,
        "com_max_m": float(err.max()) if len(err) else None,
        "com_rms_axis_m": (np.sqrt(np.mean((com - ref) ** 2, axis=0)).tolist() if len(err) else None),
        "ang_mom_rms": float(np.sqrt(np.mean(np.sum((am - am_ref) ** 2, axis=1)))) if len(t) else None,
        "landings": landings,
        "landing_error_max_m": max([l["error"] for l in reached], default=None),
        "landing_error_mean_m": float(np.mean([l["error"] for l in reached])) if reached else None,
        "missed_landings": len(missed),
        "slip_max_m": slip_max,
        "stances": out["stances"],
        "torque_saturation": out["saturation"],
        "force_error": force_err,
        "plan_consistency": cons,
        "qp": out["qp"],
        "control_hz": out["control_hz"],
        "robot_mass_kg": out["robot_mass"],
        "wall_s": out["wall_s"],
        "criteria": asdict(crit),
    }
    failures = []
    if fall is not None:
        failures.append(f"fell at t = {fall['t']:.2f} s (cycle {fall['cycle']}, {fall['reason']})")
    if m["com_rms_m"] is None or m["com_rms_m"] > crit.com_rms:
        failures.append(f"CoM RMS error {m['com_rms_m'] * 100:.1f} cm > {crit.com_rms * 100:.0f} cm")
    if m["landing_error_max_m"] is not None and m["landing_error_max_m"] > crit.landing_error:
        failures.append(f"landing error {m['landing_error_max_m'] * 100:.1f} cm > {crit.landing_error * 100:.0f} cm")
    if missed:
        failures.append(f"{len(missed)} planned landing(s) never touched down")
    if slip_max > crit.slip:
        failures.append(f"stance slip {slip_max * 100:.1f} cm > {crit.slip * 100:.0f} cm")
    if cons["max_velocity_residual"] > crit.plan_velocity_residual:
        failures.append(
            f"the plan's forces do not explain its CoM velocity (residual {cons['max_velocity_residual']:.3f} m/s)"
        )
    m["failures"] = failures
    m["passed"] = not failures
    # the physics verdict alone (the simulation, not the plan's own algebra)
    m["tracking_failures"] = [f for f in failures if not f.startswith("the plan's forces")]
    return m


def series(out: dict) -> dict:
    """The logged time series (100 Hz), as lists, for the JSON report and the plots."""
    return {k: v for k, v in out["log"].items()}


def write_report(out: dict, m: dict, out_dir: Path, title: str, command: str | None = None, plots: bool = True) -> dict:
    """Write track.json, track.md, replay.json and (with matplotlib and ``plots``) the three PNGs."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {
        "json": out_dir / "track.json",
        "markdown": out_dir / "track.md",
        "replay": out_dir / "replay.json",
        "com": out_dir / "com.png",
        "feet": out_dir / "feet.png",
        "forces": out_dir / "forces.png",
    }
    doc = {"title": title, "command": command, "metrics": m, "series": series(out)}
    paths["json"].write_text(json.dumps(doc, indent=None, separators=(",", ":")))
    paths["replay"].write_text(json.dumps(out["replay_doc"], separators=(",", ":")))
    drawn = plot_all(out, m, paths, title) if plots else False
    if not drawn:
        for k in ("com", "feet", "forces"):
            paths.pop(k)
    paths["markdown"].write_text(markdown(m, title, command, {k: p.name for k, p in paths.items()}))
    return {k: str(p) for k, p in paths.items()}


def _cm(x):
    return "—" if x is None else f"{x * 100:.2f} cm"


def markdown(m: dict, title: str, command: str | None, files: dict) -> str:
    L = [f"# Tracking: {title}", ""]
    if command:
        L += ["```", command, "```", ""]
    verdict = "**passed**" if m["passed"] else "**failed**: " + "; ".join(m["failures"])
    L += [f"Verdict: {verdict}", ""]
    fall = m["fall"]
    L += [
        "| metric | value |",
        "|---|---|",
        f"| simulated / planned | {m['simulated_s']:.2f} s / {m['duration_s']:.2f} s |",
        "| fall | " + ("none" if fall is None else "at {:.2f} s, cycle {} ({})".format(fall["t"], fall["cycle"], fall["reason"])) + " |",
        f"| CoM error RMS / max | {_cm(m['com_rms_m'])} / {_cm(m['com_max_m'])} |",
        f"| CoM error RMS x, y, z | {', '.join(_cm(v) for v in (m['com_rms_axis_m'] or []))} |",
        f"| angular momentum error RMS | {m['ang_mom_rms']:.3f} kg m²/s |" if m["ang_mom_rms"] is not None else "| angular momentum error RMS | — |",
        f"| landing error mean / max | {_cm(m['landing_error_mean_m'])} / {_cm(m['landing_error_max_m'])} |",
        f"| missed landings | {m['missed_landings']} |",
        f"| max stance slip | {_cm(m['slip_max_m'])} |",
        f"| torque saturation | {m['torque_saturation']['fraction'] * 100:.2f} % of control steps |",
        f"| QP | {m['qp']['steps']} solves at {m['control_hz']:.0f} Hz, {m['qp']['mean_ms']:.2f} ms mean, {m['qp']['fallbacks']} fallbacks |",
        f"| plan consistency | velocity residual {m['plan_consistency']['max_velocity_residual']:.2e} m/s, max friction ratio {m['plan_consistency']['max_friction_ratio']:.3f} |",
        f"| wall time | {m['wall_s']:.1f} s |",
        "",
    ]
    if m["torque_saturation"]["by_joint"]:
        L += ["Saturated joints (control steps): " + ", ".join(f"{k} {v}" for k, v in m["torque_saturation"]["by_joint"].items()), ""]
    L += ["| cycle | foot | planned touch-down | actual | error | late |", "|---|---|---|---|---|---|"]
    for l in m["landings"]:
        L.append(
            f"| {l['cycle']} | {l['foot']} | {l['t_planned']:.3f} s | "
            + ("—" if l["t_contact"] is None else f"{l['t_contact']:.3f} s")
            + f" | {_cm(l['error'])} | "
            + ("—" if l["late_s"] is None else f"{l['late_s'] * 1000:.0f} ms")
            + " |"
        )
    L += [""]
    L += ["Stances: sole slip (origin / contact points), largest corner friction ratio of the simulated and the controller's forces.", "",
          "| cycle | foot | from | to | slip | corner slip | friction sim | friction QP |", "|---|---|---|---|---|---|---|---|"]
    for st in m["stances"]:
        L.append(
            f"| {st.get('cycle', '—')} | {st['foot']} | {st['t0']:.2f} s | {st['t1']:.2f} s | {_cm(st['max_slip'])} | "
            f"{_cm(st.get('max_corner_slip'))} | {st.get('max_friction_sim', 0.0):.3f} | {st.get('max_friction_qp', 0.0):.3f} |"
        )
    L += [""]
    if "com" in files:
        for k in ("com", "feet", "forces"):
            L += [f"![{k}]({files[k]})", ""]
    else:
        L += ["(no plots: matplotlib is not installed, or plots were turned off)", ""]
    return "\n".join(L)


def plot_all(out: dict, m: dict, paths: dict, title: str) -> bool:
    """The three figures; False (nothing drawn) without matplotlib or without samples."""
    try:
        import matplotlib
    except ImportError:
        return False

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    log = out["log"]
    t = np.array(log["t"])
    if not len(t):
        return False
    com, ref = np.array(log["com"]), np.array(log["com_ref"])
    fig, ax = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    for i, n in enumerate("xyz"):
        ax[i].plot(t, ref[:, i], "k--", lw=1.2, label="plan")
        ax[i].plot(t, com[:, i], "C0", lw=1.0, label="tracked")
        ax[i].set_ylabel(f"CoM {n} (m)")
    ax[0].legend(loc="best")
    ax[3].plot(t, 100 * np.linalg.norm(com - ref, axis=1), "C3")
    ax[3].set_ylabel("|error| (cm)")
    ax[3].set_xlabel("t (s)")
    if m["fall"]:
        for a in ax:
            a.axvline(m["fall"]["t"], color="r", lw=0.8)
    fig.suptitle(f"{title}: CoM, RMS {m['com_rms_m'] * 100:.2f} cm, max {m['com_max_m'] * 100:.2f} cm")
    fig.tight_layout()
    fig.savefig(paths["com"], dpi=90)
    plt.close(fig)

    feet, fref = np.array(log["feet"]), np.array(log["feet_ref"])
    fig, ax = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    for j, f in enumerate(FEET):
        for r, (i, n) in enumerate(((0, "x"), (2, "z"))):
            a = ax[r, j]
            a.plot(t, fref[:, j, i], "k--", lw=1.2, label="plan")
            a.plot(t, feet[:, j, i], "C%d" % (j + 1), lw=1.0, label="tracked")
            a.set_ylabel(f"{f} sole {n} (m)")
            for l in m["landings"]:
                if l["foot"] == f and l["actual"] is not None:
                    a.plot([l["t_contact"]], [l["actual"][i]], "ko", ms=3)
        ax[1, j].set_xlabel("t (s)")
    ax[0, 0].legend(loc="best")
    fig.suptitle(f"{title}: soles (landing error max {_cm(m['landing_error_max_m'])}, slip max {_cm(m['slip_max_m'])})")
    fig.tight_layout()
    fig.savefig(paths["feet"], dpi=90)
    plt.close(fig)

    fs, fp, fq = np.array(log["force_sim"]), np.array(log["force_plan"]), np.array(log["force_qp"])
    fig, ax = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    for j, f in enumerate(FEET):
        a = ax[0, j]
        a.plot(t, fp[:, j, 2], "k--", lw=1.2, label="plan (scaled to the robot's mass)")
        a.plot(t, fs[:, j, 2], "C0", lw=0.8, label="simulated contact")
        a.plot(t, fq[:, j, 2], "C1", lw=0.6, alpha=0.7, label="controller QP")
        a.set_ylabel(f"{f} f_z (N)")
        a = ax[1, j]
        a.plot(t, np.linalg.norm(fp[:, j, :2], axis=1), "k--", lw=1.2)
        a.plot(t, np.linalg.norm(fs[:, j, :2], axis=1), "C0", lw=0.8)
        a.set_ylabel(f"{f} |f_xy| (N)")
        a.set_xlabel("t (s)")
    ax[0, 0].legend(loc="best", fontsize=7)
    fig.suptitle(f"{title}: contact forces")
    fig.tight_layout()
    fig.savefig(paths["forces"], dpi=90)
    plt.close(fig)
    return True
