"""Per-cycle time bars in the style of the paper's Fig. 5.

For every cycle ``r``: the computation time of cycle ``r`` (planned while the motion of cycle
``r - 1`` executes) against its budget, the duration of that motion (times ``budget_scale``);
cycles 0 and 1 are not scored (no motion to hide the computation behind). Over-budget cycles are red
and marked. :func:`timebar_rows` gives the numbers, :func:`timebars_html` an inline-styled HTML chart
(the numbers on hover), :func:`timebars_markdown` a table.
"""

from __future__ import annotations

import html
from dataclasses import dataclass
from typing import Sequence

from .record import Cycle

COMPUTE_COLOUR = "#2b7bd6"
OVER_COLOUR = "#d62b2b"
BUDGET_COLOUR = "#b8b8b8"
FAILED_COLOUR = "#7a3f9d"


@dataclass(frozen=True)
class TimeBar:
    cycle: int
    compute_s: float
    budget_s: float | None
    motion_s: float
    status: str
    over_budget: bool
    executes: bool

    @property
    def ratio(self) -> float | None:
        """compute / budget, None for unscored cycles."""
        return None if not self.budget_s else self.compute_s / self.budget_s

    def tooltip(self) -> str:
        b = "not scored" if self.budget_s is None else f"{self.budget_s:.3f} s"
        mark = " — OVER BUDGET" if self.over_budget else ""
        return (
            f"cycle {self.cycle}: compute {self.compute_s:.3f} s, budget {b}{mark}; "
            f"executed motion {self.motion_s:.3f} s; {self.status}"
        )


def timebar_rows(cycles: Sequence[Cycle]) -> list[TimeBar]:
    return [
        TimeBar(
            cycle=c.index,
            compute_s=c.compute_s,
            budget_s=c.budget_s,
            motion_s=c.motion_s,
            status=c.status,
            over_budget=c.over_budget,
            executes=c.executes,
        )
        for c in cycles
    ]


def _fmt(v: float | None) -> str:
    return "–" if v is None else f"{v:.3f}"


def timebars_html(cycles: Sequence[Cycle], current: int | None = None, height_px: int = 120) -> str:
    """An HTML chart: per cycle a grey bar (the budget) and a blue bar (the computation; red when
    over budget, with a ▲ mark), on a common seconds scale; ``current`` is outlined."""
    rows = timebar_rows(cycles)
    if not rows:
        return "<div style='font-size:12px;color:#666'>no cycle planned yet</div>"
    top = max(max(r.compute_s, r.budget_s or 0.0) for r in rows)
    top = top if top > 0 else 1.0
    n_over = sum(r.over_budget for r in rows)
    bar_w = max(4, min(18, int(260 / max(len(rows), 1)) - 2))
    parts = [
        "<div style='font-family:sans-serif;font-size:11px'>",
        f"<div style='display:flex;align-items:flex-end;gap:2px;height:{height_px}px;border-bottom:1px solid #888;overflow-x:auto'>",
    ]
    for r in rows:
        hc = max(1, round(height_px * r.compute_s / top))
        hb = 0 if r.budget_s is None else max(1, round(height_px * r.budget_s / top))
        colour = OVER_COLOUR if r.over_budget else (COMPUTE_COLOUR if r.executes else FAILED_COLOUR)
        outline = "outline:2px solid #222;" if current == r.cycle else ""
        tip = html.escape(r.tooltip(), quote=True)
        mark = f"<div style='color:{OVER_COLOUR};text-align:center;line-height:10px'>▲</div>" if r.over_budget else ""
        parts.append(
            f"<div title='{tip}' data-cycle='{r.cycle}' data-over='{int(r.over_budget)}' "
            f"style='display:flex;flex-direction:column;justify-content:flex-end;{outline}'>"
            f"{mark}<div style='display:flex;align-items:flex-end;gap:1px'>"
            f"<div class='budget' style='width:{bar_w // 2}px;height:{hb}px;background:{BUDGET_COLOUR}'></div>"
            f"<div class='compute' style='width:{bar_w // 2 + 1}px;height:{hc}px;background:{colour}'></div>"
            "</div></div>"
        )
    parts.append("</div>")
    parts.append(
        f"<div style='margin-top:3px'><span style='color:{BUDGET_COLOUR}'>■</span> budget (previous motion) "
        f"<span style='color:{COMPUTE_COLOUR}'>■</span> compute <span style='color:{OVER_COLOUR}'>■▲</span> over budget "
        f"· scale {top:.2f} s · {len(rows)} cycles, {n_over} over budget</div></div>"
    )
    return "".join(parts)


def timebars_markdown(cycles: Sequence[Cycle]) -> str:
    """The numbers as a markdown table."""
    lines = [
        "| cycle | status | compute (s) | budget (s) | motion (s) | online |",
        "|---:|---|---:|---:|---:|---|",
    ]
    for r in timebar_rows(cycles):
        online = "–" if r.budget_s is None else ("**no**" if r.over_budget else "yes")
        lines.append(f"| {r.cycle} | {r.status} | {r.compute_s:.3f} | {_fmt(r.budget_s)} | {r.motion_s:.3f} | {online} |")
    return "\n".join(lines)
