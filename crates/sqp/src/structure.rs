//! The problem's structure as the solver uses it: rows by cone, screen margins, SOC blocks, the
//! solve's deadline and cancel flag, and the residual helpers over it.

use std::cell::{Cell, RefCell};
use std::time::Instant;

use crate::qp::EqualityOrdering;
use crate::{Cancel, Cone, Evaluation, Nlp, SqpError};

pub(crate) struct Structure {
    pub n: usize,
    pub m: usize,
    /// per row: its cone kind, screen margin, block index
    pub row_cone: Vec<Cone>,
    pub row_margin: Vec<Option<f64>>,
    pub row_block: Vec<usize>,
    /// per SOC block: (start, len)
    pub soc_blocks: Vec<(usize, usize)>,
    /// the elimination order of the last equality QP, for the next one
    pub ordering: RefCell<EqualityOrdering>,
    /// the solve's wall-clock limit: inner loops (screening rounds, active-set step rounds)
    /// stop at it, so that one iteration cannot run far past `time_limit_s`
    pub deadline: Option<Instant>,
    /// set by the caller to stop the solve: checked where the deadline is
    pub cancel: Option<Cancel>,
    /// set when an inner loop stopped at the deadline: the iteration was cut short
    pub cut: Cell<bool>,
}

impl Structure {
    pub fn past_deadline(&self) -> bool {
        self.deadline.is_some_and(|d| Instant::now() > d)
    }
    pub fn cancelled(&self) -> bool {
        self.cancel.as_ref().is_some_and(Cancel::is_set)
    }
    /// For an inner loop: past the deadline or cancelled, which then cuts its iteration short.
    pub fn cut_at_deadline(&self) -> bool {
        let stop = self.past_deadline() || self.cancelled();
        if stop {
            self.cut.set(true);
        }
        stop
    }
}

pub(crate) fn structure<P: Nlp>(p: &P) -> Result<Structure, SqpError> {
    let n = p.num_vars();
    let m = p.num_rows();
    let mut row_cone = Vec::with_capacity(m);
    let mut row_margin = Vec::with_capacity(m);
    let mut row_block = Vec::with_capacity(m);
    let mut soc_blocks = Vec::new();
    let mut next = 0;
    for (bi, b) in p.blocks().iter().enumerate() {
        if b.start != next {
            return Err(SqpError::Problem(format!(
                "block {}@{} starts at row {} but the previous block ends at {}",
                b.name, b.tag, b.start, next
            )));
        }
        if b.cone == Cone::SecondOrder {
            if b.len < 2 {
                return Err(SqpError::Problem(format!(
                    "second-order cone block {}@{} has dimension {}",
                    b.name, b.tag, b.len
                )));
            }
            soc_blocks.push((b.start, b.len));
        }
        for _ in 0..b.len {
            row_cone.push(b.cone);
            row_margin.push(if b.cone == Cone::Nonnegative {
                b.screen_margin
            } else {
                None
            });
            row_block.push(bi);
        }
        next += b.len;
    }
    if next != m {
        return Err(SqpError::Problem(format!(
            "blocks cover {next} rows, problem has {m}"
        )));
    }
    let (lo, hi) = p.bounds();
    if lo.len() != n || hi.len() != n {
        return Err(SqpError::Problem("bounds have the wrong length".into()));
    }
    for j in 0..n {
        if lo[j].is_nan() || hi[j].is_nan() || lo[j] > hi[j] {
            return Err(SqpError::Problem(format!(
                "bounds of {} are inconsistent: [{}, {}]",
                p.variable_label(j),
                lo[j],
                hi[j]
            )));
        }
    }
    for &(r, c) in p.jacobian_structure() {
        if r >= m || c >= n {
            return Err(SqpError::Problem(format!(
                "Jacobian entry ({r}, {c}) out of range"
            )));
        }
    }
    for e in p.hessian_elements() {
        if e.vars.iter().any(|&v| v >= n) {
            return Err(SqpError::Problem(
                "Hessian element variable out of range".into(),
            ));
        }
        if let Some(mp) = &e.map {
            if mp.ncols() != e.vars.len() {
                return Err(SqpError::Problem(
                    "Hessian element map has the wrong width".into(),
                ));
            }
        }
    }
    Ok(Structure {
        n,
        m,
        row_cone,
        row_margin,
        row_block,
        soc_blocks,
        ordering: Default::default(),
        deadline: None,
        cancel: None,
        cut: Cell::new(false),
    })
}

/// Row label `family@tag[i]`.
pub(crate) fn row_label<P: Nlp>(p: &P, st: &Structure, row: usize) -> String {
    let b = &p.blocks()[st.row_block[row]];
    if b.len == 1 {
        format!("{}@{}", b.name, b.tag)
    } else {
        format!("{}@{}[{}]", b.name, b.tag, row - b.start)
    }
}

/// Violation of each row (≥ 0), the SOC blocks' violation stored in their first row.
pub(crate) fn violations(st: &Structure, h: &[f64], out: &mut Vec<f64>) {
    out.clear();
    out.resize(st.m, 0.0);
    for i in 0..st.m {
        out[i] = match st.row_cone[i] {
            Cone::Zero => h[i].abs(),
            Cone::Nonnegative => (-h[i]).max(0.0),
            Cone::SecondOrder => 0.0,
        };
    }
    for &(s, l) in &st.soc_blocks {
        let tail: f64 = h[s + 1..s + l].iter().map(|v| v * v).sum::<f64>().sqrt();
        out[s] = (tail - h[s]).max(0.0);
    }
}

pub(crate) fn bound_violation(lo: &[f64], hi: &[f64], x: &[f64]) -> (f64, f64, usize) {
    let (mut sum, mut worst, mut arg) = (0.0, 0.0, usize::MAX);
    for j in 0..x.len() {
        let v = (lo[j] - x[j]).max(x[j] - hi[j]).max(0.0);
        sum += v;
        if v > worst {
            worst = v;
            arg = j;
        }
    }
    (sum, worst, arg)
}

pub(crate) fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |a, b| a.max(b.abs()))
}

/// The Jacobian values of `ev` regrouped by row, as (column, value) pairs.
pub(crate) fn jacobian_by_rows<P: Nlp>(p: &P, ev: &Evaluation, rows: &mut [Vec<(usize, f64)>]) {
    for r in rows.iter_mut() {
        r.clear();
    }
    for (kk, &(r, c)) in p.jacobian_structure().iter().enumerate() {
        rows[r].push((c, ev.jacobian[kk]));
    }
}
