//! The evaluation report: `metrics.json`, `report.md` with the paper's tables side by side, and
//! SVG plots (computation time against motion duration per cycle as in the paper's Fig. 5, the
//! computation-time distribution).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::eval::{file_stem, write_json, write_text, EvalOutcome};
use crate::metrics::{quantile, MethodMetrics, SWEEP_SCALES};
use crate::record::EpisodeRecord;
use crate::svg::{Chart, PALETTE};

/// Context printed at the top of the report.
pub struct ReportContext {
    pub title: String,
    /// The command that produced it.
    pub command: String,
    /// Where the terrains came from.
    pub terrains: String,
    /// The commit, date and machine of the run (empty: not printed).
    pub provenance: String,
}

fn f1(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.1}")
    } else {
        "–".into()
    }
}

fn f2(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.2}")
    } else {
        "–".into()
    }
}

fn f3(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.3}")
    } else {
        "–".into()
    }
}

/// The cycle-wise rates (Tables I / IV) and the episodic success (Table V) over the paper's
/// population, the terrains the ground truth crosses (`MethodMetrics::ground_truth_population`),
/// as a section of level `level` (`##`); nothing if no method has it.
pub fn population_section(s: &mut String, metrics: &[MethodMetrics], level: &str) {
    let rows: Vec<(&MethodMetrics, &MethodMetrics)> = metrics
        .iter()
        .filter_map(|m| m.ground_truth_population.as_deref().map(|p| (m, p)))
        .collect();
    if rows.is_empty() {
        return;
    }
    let _ = writeln!(
        s,
        "\n{level} Over the terrains the ground truth crosses (the paper's population)\n"
    );
    let _ = writeln!(
        s,
        "The paper evaluates only terrains with a successful ground-truth rollout; the suite's \
         manifest names the ones here on which the ground truth (n = 4) fails \
         (`ground_truth_fails`), and these rows leave them out. The tables above count every terrain.\n"
    );
    let _ = writeln!(
        s,
        "| method | episodes (of all) | offline % | online % | time out % | fail % | episodic success % | time out % | fail (convergence) % |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for (m, p) in rows {
        let c = if p.episodic_counted == 0 {
            f64::NAN
        } else {
            p.episodic_counted as f64
        };
        let _ = writeln!(
            s,
            "| {} | {} ({}) | {} | {} | {} | {} | {} | {} | {} |",
            m.method,
            p.episodes,
            m.episodes,
            f2(p.offline_pct),
            f2(p.online_pct),
            f2(p.time_out_pct),
            f2(p.fail_pct),
            f1(100.0 * p.episodic_success as f64 / c),
            f1(100.0 * p.episodic_time_out as f64 / c),
            f1(100.0 * p.episodic_fail as f64 / c)
        );
    }
}

/// Title, command, provenance, terrains and episodes.
fn header(ctx: &ReportContext, metrics: &[MethodMetrics]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# {}\n", ctx.title);
    let _ = writeln!(s, "Command: `{}`  ", ctx.command);
    if !ctx.provenance.is_empty() {
        let _ = writeln!(s, "Run: {}  ", ctx.provenance);
    }
    let _ = writeln!(s, "Terrains: {}  ", ctx.terrains);
    let eps: Vec<String> = metrics
        .iter()
        .map(|m| {
            format!(
                "{} × {} cycles ({})",
                m.episodes, m.cycles_per_episode, m.method
            )
        })
        .collect();
    let _ = writeln!(s, "Episodes: {}\n", eps.join(", "));
    s
}

/// The Markdown report.
pub fn markdown(
    ctx: &ReportContext,
    metrics: &[MethodMetrics],
    plots: &[(String, String)],
) -> String {
    let mut s = header(ctx, metrics);
    let _ = writeln!(
        s,
        "Budget of cycle r = motion duration of cycle r−1 (× the budget scale); cycles 0 and 1 are not \
         scored; a cycle that does not converge ends its episode. Definitions: `crates/rhp/src/metrics.rs` \
         and docs/evaluation.md.\n"
    );
    let _ = writeln!(s, "## Cycle-wise success (the paper's Tables I and IV)\n");
    let _ = writeln!(
        s,
        "| method | attempted | offline % | online % | time out % | fail % |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    for m in metrics {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} |",
            m.method,
            m.attempted,
            f2(m.offline_pct),
            f2(m.online_pct),
            f2(m.time_out_pct),
            f2(m.fail_pct)
        );
    }
    let _ = writeln!(
        s,
        "\n## Computation time against budget, online cycles (Table II)\n"
    );
    let _ = writeln!(
        s,
        "| method | online cycles | computation time (s) | budget (s) |"
    );
    let _ = writeln!(s, "|---|---|---|---|");
    for m in metrics {
        let _ = writeln!(
            s,
            "| {} | {} | {} ± {} | {} ± {} |",
            m.method,
            m.online_compute_s.count,
            f3(m.online_compute_s.mean),
            f3(m.online_compute_s.std),
            f3(m.online_budget_s.mean),
            f3(m.online_budget_s.std)
        );
    }
    let _ = writeln!(
        s,
        "\n## Consecutive online cycles from cycle 2, 95 % CI (Table III)\n"
    );
    let _ = writeln!(s, "| method | episodes | mean ± CI | maximum possible |");
    let _ = writeln!(s, "|---|---|---|---|");
    for m in metrics {
        let _ = writeln!(
            s,
            "| {} | {} | {} ± {} | {} |",
            m.method,
            m.consecutive_online_episodes,
            f2(m.consecutive_online_mean),
            f2(m.consecutive_online_ci95),
            m.cycles_per_episode.saturating_sub(2)
        );
    }
    let _ = writeln!(s, "\n## Episodic success (Table V)\n");
    let _ = writeln!(
        s,
        "| method | episodes counted | success % | time out % | fail (convergence) % |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|");
    for m in metrics {
        let c = m.episodic_counted.max(1) as f64;
        let p = |k: usize| {
            if m.episodic_counted == 0 {
                "–".into()
            } else {
                f1(100.0 * k as f64 / c)
            }
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} |",
            m.method,
            m.episodic_counted,
            p(m.episodic_success),
            p(m.episodic_time_out),
            p(m.episodic_fail)
        );
    }
    population_section(&mut s, metrics, "##");
    let _ = writeln!(s, "\n## Beyond the paper\n");
    let _ = writeln!(
        s,
        "| method | cycles converged (all, incl. 0–1) | of which near optimal | episodes completed (no budget) | cold fallbacks | plans checked / failing | computation median / p90 / max (s) | failures by status |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    for m in metrics {
        let st: Vec<String> = m
            .failure_statuses
            .iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect();
        let _ = writeln!(
            s,
            "| {} | {}/{} ({} %) | {} | {}/{} ({} %) | {} | {} / {} | {} / {} / {} | {} |",
            m.method,
            m.cycles_converged,
            m.cycles_planned,
            f2(m.convergence_pct),
            m.near_optimal,
            m.episodes_completed,
            m.episodes,
            f1(m.completed_pct),
            m.cold_fallbacks,
            m.plans_checked,
            m.check_failures,
            f3(m.compute_median_s),
            f3(m.compute_p90_s),
            f3(m.compute_max_s),
            if st.is_empty() {
                "–".into()
            } else {
                st.join(", ")
            }
        );
    }
    s.push_str(&budget_section(metrics));
    if !plots.is_empty() {
        let _ = writeln!(s, "\n## Plots\n");
        for (title, file) in plots {
            let _ = writeln!(s, "### {title}\n\n![{title}]({file})\n");
        }
    }
    s
}

/// The report's budget-sweep section: online % at every scale of [`SWEEP_SCALES`] and the
/// smallest scale with ≥ 95 % online, one row per method.
pub fn budget_section(metrics: &[MethodMetrics]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "\n## Budget sweep (online % of attempted cycles with every budget × s)\n\n\
         Exact from the records (rows marked † excepted): over-budget cycles execute, so a \
         smaller budget changes which cycles are online, not the walk.\n"
    );
    let _ = write!(s, "| method |");
    for sc in SWEEP_SCALES {
        let _ = write!(s, " s = {sc} |");
    }
    let _ = writeln!(s, " smallest s with ≥ 95 % online |");
    let _ = writeln!(s, "|---|{}---|", "---|".repeat(SWEEP_SCALES.len()));
    for m in metrics {
        let _ = write!(s, "| {}{} |", m.method, post_hoc_mark(m));
        for (_, v) in &m.budget_sweep {
            let _ = write!(s, " {} |", f1(*v));
        }
        let min = m
            .min_budget_scale_95
            .map(|v| format!("{v:.3}"))
            .unwrap_or_else(|| "none (too many failures)".into());
        let _ = writeln!(s, " {min} |");
    }
    if metrics.iter().any(|m| m.budget_sweep_post_hoc) {
        let _ = writeln!(s, "\n{POST_HOC_NOTE}");
    }
    s
}

/// The mark of a budget-sweep row that is not exact (see [`POST_HOC_NOTE`]).
pub fn post_hoc_mark(m: &MethodMetrics) -> &'static str {
    if m.budget_sweep_post_hoc {
        " †"
    } else {
        ""
    }
}

/// What a row marked by [`post_hoc_mark`] is.
pub const POST_HOC_NOTE: &str = "† With the anytime stop at the budget (`--deadline`) or the \
rescue (`--rescue`, whose look-aheads and rescues begun ahead take shares of the budget): a \
smaller budget stops these solves earlier and changes the plans, so the row reads the recorded \
times at each scale and is exact only at s = 1; `lgrhp eval --budget-scale s` with the same \
options measures a scale.";

/// Points of a line chart.
type Series = Vec<(f64, f64)>;

/// Online % against the budget scale, one line per method, with the 95 % line.
pub fn budget_sweep_chart(metrics: &[MethodMetrics]) -> String {
    let mut c = Chart::new(
        "Budget sweep: online cycles when every budget is scaled by s",
        "budget scale s",
        "online cycles (%)",
        (0.0, 1.0),
        (0.0, 100.0),
    );
    c.line(&[(0.0, 95.0), (1.0, 95.0)], "#999999", true);
    for (k, m) in metrics.iter().enumerate() {
        let colour = PALETTE[k % PALETTE.len()];
        let pts: Series = m
            .budget_sweep
            .iter()
            .filter(|(_, v)| v.is_finite())
            .copied()
            .collect();
        c.line(&pts, colour, false);
        for (x, y) in &pts {
            c.marker(
                *x,
                *y,
                colour,
                &format!("{}: s = {x}, {y:.1} % online", m.method),
            );
        }
        c.legend(&format!("{}{}", m.method, post_hoc_mark(m)), colour);
    }
    c.render()
}

/// Median over episodes of the computation time and of the budget at each cycle index.
fn per_cycle_medians(records: &[EpisodeRecord], cycles: usize) -> (Series, Series) {
    let mut t = Vec::new();
    let mut b = Vec::new();
    for r in 0..cycles {
        let ts: Vec<f64> = records
            .iter()
            .filter_map(|e| e.cycles.get(r))
            .filter(|c| c.converged())
            .map(|c| c.compute_s)
            .collect();
        let bs: Vec<f64> = records
            .iter()
            .filter_map(|e| e.cycles.get(r))
            .filter_map(|c| c.budget_s)
            .collect();
        if !ts.is_empty() {
            t.push((r as f64, quantile(&ts, 0.5)));
        }
        if !bs.is_empty() {
            b.push((r as f64, quantile(&bs, 0.5)));
        }
    }
    (t, b)
}

fn y_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return (0.01, 10.0);
    }
    (
        10f64.powf((lo * 0.8).log10().floor()),
        10f64.powf((hi * 1.25).log10().ceil()),
    )
}

/// Fig. 5 of the paper for one episode: computation time of each cycle against its budget (the
/// previous cycle's motion duration), over-budget cycles in red.
pub fn time_bars(rec: &EpisodeRecord) -> String {
    let n = rec.cycles.len().max(1);
    let yr = y_range(
        rec.cycles
            .iter()
            .map(|c| c.compute_s)
            .chain(rec.cycles.iter().filter_map(|c| c.budget_s)),
    );
    let mut c = Chart::new(
        &format!(
            "{} on {}: computation time against motion duration",
            rec.method, rec.terrain.name
        ),
        "cycle",
        "time (s)",
        (-0.8, n as f64 - 0.2),
        yr,
    )
    .log_y();
    for cy in &rec.cycles {
        let x = cy.index as f64;
        let colour = match (cy.converged(), cy.online) {
            (false, _) => "#000000",
            (true, Some(false)) => "#d62728",
            (true, Some(true)) => "#1f77b4",
            (true, None) => "#9e9e9e",
        };
        let tip = format!(
            "cycle {}: computation {:.3} s, budget {}, {}",
            cy.index,
            cy.compute_s,
            cy.budget_s
                .map_or("not scored".into(), |b| format!("{b:.3} s")),
            cy.result.status
        );
        c.bar(x - 0.18, 0.34, cy.compute_s, colour, &tip);
        if let Some(b) = cy.budget_s {
            c.bar(
                x + 0.18,
                0.34,
                b,
                "#2ca02c",
                &format!("cycle {}: budget {b:.3} s", cy.index),
            );
        }
    }
    c.legend("computation (online)", "#1f77b4");
    c.legend("computation (over budget)", "#d62728");
    c.legend("computation (not scored)", "#9e9e9e");
    c.legend("not converged", "#000000");
    c.legend("budget = motion of r−1", "#2ca02c");
    c.render()
}

/// Median computation time per cycle index for every method, with the median budget.
pub fn time_per_cycle(names: &[String], records: &[Vec<EpisodeRecord>]) -> String {
    let cycles = records
        .iter()
        .flat_map(|v| v.iter().map(|r| r.config.cycles))
        .max()
        .unwrap_or(1);
    let all: Vec<f64> = records
        .iter()
        .flatten()
        .flat_map(|r| {
            r.cycles
                .iter()
                .map(|c| c.compute_s)
                .chain(r.cycles.iter().filter_map(|c| c.budget_s))
        })
        .collect();
    let mut c = Chart::new(
        "median computation time per cycle (solid) against the median budget (dashed)",
        "cycle",
        "time (s)",
        (-0.5, cycles as f64 - 0.5),
        y_range(all.into_iter()),
    )
    .log_y();
    for (i, (name, recs)) in names.iter().zip(records).enumerate() {
        let col = PALETTE[i % PALETTE.len()];
        let (t, b) = per_cycle_medians(recs, cycles);
        c.line(&t, col, false);
        for &(x, y) in &t {
            c.marker(x, y, col, &format!("{name}, cycle {x}: median {y:.3} s"));
        }
        c.line(&b, col, true);
        c.legend(name, col);
    }
    c.render()
}

/// Histogram of the scored cycles' computation times (log bins) per method.
pub fn time_histogram(names: &[String], records: &[Vec<EpisodeRecord>]) -> String {
    let times: Vec<Vec<f64>> = records
        .iter()
        .map(|recs| {
            recs.iter()
                .flat_map(|r| {
                    r.cycles
                        .iter()
                        .filter(|c| c.budget_s.is_some())
                        .map(|c| c.compute_s)
                })
                .collect()
        })
        .collect();
    let (lo, hi) = y_range(times.iter().flatten().copied());
    let (a, b) = (lo.log10(), hi.log10());
    let bins = 30usize;
    let w = (b - a) / bins as f64;
    let mut counts = vec![vec![0usize; bins]; names.len()];
    for (i, ts) in times.iter().enumerate() {
        for &t in ts {
            let k = (((t.max(lo)).log10() - a) / w).floor() as isize;
            counts[i][k.clamp(0, bins as isize - 1) as usize] += 1;
        }
    }
    let top = counts.iter().flatten().copied().max().unwrap_or(1).max(1) as f64;
    let mut c = Chart::new(
        "computation time of the scored cycles",
        "log10 computation time (s)",
        "cycles",
        (a, b),
        (0.0, top * 1.1),
    );
    let nm = names.len().max(1) as f64;
    for (i, name) in names.iter().enumerate() {
        let col = PALETTE[i % PALETTE.len()];
        for (k, &n) in counts[i].iter().enumerate() {
            if n == 0 {
                continue;
            }
            let x0 = a + w * k as f64;
            let x = x0 + w * (i as f64 + 0.5) / nm;
            let tip = format!(
                "{name}: {n} cycles in {:.3}–{:.3} s",
                10f64.powf(x0),
                10f64.powf(x0 + w)
            );
            c.bar(x, w / nm, n as f64, col, &tip);
        }
        c.legend(name, col);
    }
    c.render()
}

/// Writes `metrics.json`, the plots and `report.md` into `dir`; returns the report's path.
pub fn write_report(dir: &Path, ctx: &ReportContext, out: &EvalOutcome) -> Result<PathBuf, String> {
    let names: Vec<String> = out.metrics.iter().map(|m| m.method.clone()).collect();
    write_json(&dir.join("metrics.json"), &out.metrics)?;
    let mut plots = Vec::new();
    write_text(
        &dir.join("time_per_cycle.svg"),
        &time_per_cycle(&names, &out.records),
    )?;
    plots.push((
        "Computation time per cycle".to_string(),
        "time_per_cycle.svg".to_string(),
    ));
    write_text(
        &dir.join("compute_time_histogram.svg"),
        &time_histogram(&names, &out.records),
    )?;
    plots.push((
        "Computation-time distribution".to_string(),
        "compute_time_histogram.svg".to_string(),
    ));
    write_text(
        &dir.join("budget_sweep.svg"),
        &budget_sweep_chart(&out.metrics),
    )?;
    plots.push(("Budget sweep".to_string(), "budget_sweep.svg".to_string()));
    for (name, recs) in names.iter().zip(&out.records) {
        if let Some(first) = recs.first() {
            let f = format!("time_bars_{}.svg", file_stem(name));
            write_text(&dir.join(&f), &time_bars(first))?;
            plots.push((
                format!(
                    "{name}: one episode ({}), as in the paper's Fig. 5",
                    first.terrain.name
                ),
                f,
            ));
        }
    }
    let md = markdown(ctx, &out.metrics, &plots);
    let p = dir.join("report.md");
    write_text(&p, &md)?;
    Ok(p)
}
