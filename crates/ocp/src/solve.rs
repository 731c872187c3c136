//! Solving one cycle: initial guess (cold or from a plan), the SQP, and the plan read back out.

use std::time::Instant;

use lgrhp_sqp::{Cancel, SqpResult, SqpSettings};
use lgrhp_terrain::{Patch, Vector3, FOOT_HALF_LENGTH, FOOT_HALF_WIDTH};

use crate::cycle::{CycleNlp, ObjectiveTerms};
use crate::io::*;
use crate::layout::{Layout, FORCE_SCALE};
use crate::robot::*;
use crate::spec::{CycleSpec, FrictionModel, ProblemError};

/// Screening margin (N) of the friction rows when a warm start is given.
pub const WARM_FRICTION_MARGIN: f64 = 30.0;

/// How to solve a cycle.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SolveOptions {
    pub friction: FrictionModel,
    pub settings: SqpSettings,
    /// Use the exact (clipped) Hessian model instead of Gauss–Newton (see
    /// [`CycleNlp::with_options`]); for comparisons, slower in practice.
    pub exact_hessian: bool,
    /// Set from another thread to stop the solve (status `cancelled`, within an SQP iteration).
    pub cancel: Option<Cancel>,
    /// The friction coefficient to plan with (`None`: the formulation's [`MU`]); below it, a
    /// safety margin on the terrain's friction ([`CycleNlp::set_mu`]).
    pub mu: Option<f64>,
}

/// A solved cycle with everything the caller may want beyond the JSON result.
#[derive(Clone, Debug)]
pub struct CycleSolution {
    pub result: CycleResultJson,
    pub terms: ObjectiveTerms,
    pub sqp: SqpResult,
}

fn arr(v: &Vector3<f64>) -> Vec3 {
    [v.x, v.y, v.z]
}

/// A feasible-looking landing point on a patch: the patch centre's x, a lateral offset of 0.15 m
/// from the walking line on the foot's side, kept so that the whole foot fits.
fn landing_guess(patch: &Patch, foot: Foot) -> Vector3<f64> {
    let c = patch.centre();
    let y = match foot {
        Foot::Left => 0.15,
        Foot::Right => -0.15,
    };
    let target = Vector3::new(c.x, y, c.z);
    let a = patch.alpha(&target);
    let lx = (patch.vertices()[0] - patch.vertices()[1]).norm().max(1e-9);
    let ly = (patch.vertices()[1] - patch.vertices()[2]).norm().max(1e-9);
    let mx = ((FOOT_HALF_LENGTH + 0.02) / lx).min(0.5);
    let my = ((FOOT_HALF_WIDTH + 0.02) / ly).min(0.5);
    patch.from_alpha([a[0].clamp(mx, 1.0 - mx), a[1].clamp(my, 1.0 - my)])
}

/// A deterministic cold-start guess: plausible landings, a CoM that shifts over the stance foot
/// during swing at a nominal height, static forces shared by the corners in contact.
pub fn cold_guess(nlp: &CycleNlp) -> Vec<f64> {
    let l = &nlp.layout;
    let spec = &nlp.spec;
    let (lob, hib) = nlp_bounds(nlp);
    let mut x = vec![0.0; l.num_vars];
    for i in 0..l.num_steps() {
        let p = match (&spec.local_objective, i) {
            (Some(lo), 0) => lo.landing,
            _ => landing_guess(&l.patches[l.steps[i].landing_patch], l.steps[i].swing),
        };
        x[l.landing(i)..l.landing(i) + 3].copy_from_slice(p.as_slice());
    }
    for j in 0..3 * l.num_steps() {
        let d = l.duration(j);
        // the predicted duration, inside the phase's bounds (with the phase limits a too-short
        // or negative prediction has the limits as its bounds)
        x[d] = match &spec.local_objective {
            Some(obj) => obj.durations[j].clamp(lob[d], hib[d]),
            None => 0.5 * (lob[d] + hib[d]),
        };
    }
    // CoM keyframes at phase boundaries: over the support
    let nk = l.num_knots();
    let mut support = Vec::with_capacity(nk);
    for kn in &l.knots {
        let mut s = Vector3::zeros();
        for ct in &kn.contacts {
            s += l.foot_position(ct.pos, &x);
        }
        s /= kn.contacts.len().max(1) as f64;
        support.push(s);
    }
    let mut com = Vec::with_capacity(nk);
    for (k, s) in support.iter().enumerate() {
        let target = Vector3::new(s.x, 0.6 * s.y, s.z + 0.72);
        let w = if k == 0 { 0.0 } else { 0.7 };
        com.push(spec.com * (1.0 - w) + target * w);
    }
    // smooth
    for _ in 0..8 {
        let prev = com.clone();
        for k in 1..nk - 1 {
            com[k] = (prev[k - 1] + prev[k] * 2.0 + prev[k + 1]) / 4.0;
        }
    }
    let kpp = KNOTS_PER_PHASE as f64;
    for (k, kn) in l.knots.iter().enumerate() {
        x[kn.com..kn.com + 3].copy_from_slice(com[k].as_slice());
        let v = if k == 0 {
            spec.com_vel
        } else if k + 1 < nk {
            let h = x[l.duration(l.phase_of_interval(k))] / kpp;
            (com[k + 1] - com[k]) / h
        } else {
            Vector3::zeros()
        };
        let v = Vector3::new(
            v.x.clamp(0.0, 1.0),
            v.y.clamp(-1.0, 1.0),
            v.z.clamp(-1.0, 1.0),
        );
        x[kn.com_vel..kn.com_vel + 3].copy_from_slice(v.as_slice());
        if k == 0 {
            x[kn.ang_mom..kn.ang_mom + 3].copy_from_slice(spec.ang_mom.as_slice());
        }
        let ncorners = 4 * kn.contacts.len();
        let weight = Vector3::new(0.0, 0.0, MASS * GRAVITY / ncorners.max(1) as f64);
        for ct in &kn.contacts {
            if let Some(f) = ct.force {
                let local = l.patch(ct).to_local(&weight) / FORCE_SCALE;
                for i in 0..4 {
                    x[f + 3 * i..f + 3 * i + 3].copy_from_slice(local.as_slice());
                }
            }
        }
    }
    x[l.knots[0].com..l.knots[0].com + 3].copy_from_slice(spec.com.as_slice());
    x[l.knots[0].com_vel..l.knots[0].com_vel + 3].copy_from_slice(spec.com_vel.as_slice());
    fill_rates(nlp, &mut x);
    x
}

fn nlp_bounds(nlp: &CycleNlp) -> (Vec<f64>, Vec<f64>) {
    use lgrhp_sqp::Nlp;
    let (a, b) = nlp.bounds();
    (a.to_vec(), b.to_vec())
}

/// Sets every L̇_k and ΣF_k to the moment and sum of the forces at x (their rows then hold).
fn fill_rates(nlp: &CycleNlp, x: &mut [f64]) {
    for (k, kn) in nlp.layout.knots.iter().enumerate() {
        let (Some(r), Some(s)) = (kn.ang_mom_rate, kn.force_sum) else {
            continue;
        };
        let (total, moment) = nlp.knot_wrench(k, x);
        for a in 0..3 {
            x[r + a] = moment[a].clamp(-LDOT_MAX, LDOT_MAX);
            x[s + a] = total[a] / FORCE_SCALE;
        }
    }
}

/// The variable vector of a plan of the same horizon (warm start).
pub fn guess_from_plan(nlp: &CycleNlp, plan: &PlanJson) -> Result<Vec<f64>, ProblemError> {
    let l = &nlp.layout;
    let n = l.num_steps();
    let bad = |m: String| ProblemError {
        field: "warm_start".into(),
        message: m,
    };
    if plan.knots.len() != l.num_knots() {
        return Err(bad(format!(
            "has {} knots, this {}-step problem needs {}",
            plan.knots.len(),
            n,
            l.num_knots()
        )));
    }
    if plan.durations.len() != 3 * n || plan.landings.len() != n {
        return Err(bad(format!(
            "has {} durations and {} landings, this problem needs {} and {}",
            plan.durations.len(),
            plan.landings.len(),
            3 * n,
            n
        )));
    }
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    let mut x = vec![0.0; l.num_vars];
    for (j, d) in plan.durations.iter().enumerate() {
        if !d.is_finite() {
            return Err(bad(format!("durations[{j}] is not finite")));
        }
        x[l.duration(j)] = *d;
    }
    for (i, p) in plan.landings.iter().enumerate() {
        if !finite(p) {
            return Err(bad(format!("landings[{i}] is not finite")));
        }
        x[l.landing(i)..l.landing(i) + 3].copy_from_slice(p);
    }
    for (k, (kn, pk)) in l.knots.iter().zip(&plan.knots).enumerate() {
        if !(finite(&pk.com) && finite(&pk.com_vel) && finite(&pk.ang_mom)) {
            return Err(bad(format!("knots[{k}] is not finite")));
        }
        x[kn.com..kn.com + 3].copy_from_slice(&pk.com);
        x[kn.com_vel..kn.com_vel + 3].copy_from_slice(&pk.com_vel);
        x[kn.ang_mom..kn.ang_mom + 3].copy_from_slice(&pk.ang_mom);
        for ct in &kn.contacts {
            let Some(f) = ct.force else { continue };
            let src = match ct.foot {
                Foot::Left => &pk.forces.left,
                Foot::Right => &pk.forces.right,
            };
            let patch = l.patch(ct);
            for i in 0..4 {
                let fw = src.get(i).copied().unwrap_or([0.0; 3]);
                if !finite(&fw) {
                    return Err(bad(format!("knots[{k}].forces is not finite")));
                }
                let loc = patch.to_local(&Vector3::new(fw[0], fw[1], fw[2])) / FORCE_SCALE;
                x[f + 3 * i..f + 3 * i + 3].copy_from_slice(loc.as_slice());
            }
        }
    }
    fill_rates(nlp, &mut x);
    Ok(x)
}

/// The plan at x: world-frame corner forces (zero for a foot in the air); the last knot repeats
/// the forces of the one before (it drives no interval, its forces only need to be admissible).
pub fn plan_from_x(layout: &Layout, x: &[f64]) -> PlanJson {
    let n = layout.num_steps();
    let nk = layout.num_knots();
    let durations = (0..3 * n).map(|j| x[layout.duration(j)]).collect();
    let landings = (0..n)
        .map(|i| {
            let o = layout.landing(i);
            [x[o], x[o + 1], x[o + 2]]
        })
        .collect();
    let mut knots: Vec<KnotJson> = Vec::with_capacity(nk);
    for (k, kn) in layout.knots.iter().enumerate() {
        let src = if k + 1 < nk {
            kn
        } else {
            &layout.knots[nk - 2]
        };
        let mut forces = ForcesJson {
            left: vec![[0.0; 3]; 4],
            right: vec![[0.0; 3]; 4],
        };
        for ct in &src.contacts {
            let Some(f) = ct.force else { continue };
            let rot = layout.patch(ct).rotation();
            let out = match ct.foot {
                Foot::Left => &mut forces.left,
                Foot::Right => &mut forces.right,
            };
            for (i, o) in out.iter_mut().enumerate() {
                let fw = rot
                    * Vector3::new(x[f + 3 * i], x[f + 3 * i + 1], x[f + 3 * i + 2])
                    * FORCE_SCALE;
                *o = arr(&fw);
            }
        }
        let g = |o: usize| [x[o], x[o + 1], x[o + 2]];
        knots.push(KnotJson {
            com: g(kn.com),
            com_vel: g(kn.com_vel),
            ang_mom: g(kn.ang_mom),
            forces,
        });
    }
    PlanJson {
        durations,
        landings,
        knots,
    }
}

/// The NLP of a cycle problem under `opts` (the friction rows' screening margin if it has a
/// warm start), after checking both.
fn build_nlp(problem: &CycleProblemJson, opts: &SolveOptions) -> Result<CycleNlp, ProblemError> {
    let spec = CycleSpec::from_json(problem)?;
    opts.settings.validate().map_err(|e| ProblemError {
        field: "settings".into(),
        message: e.to_string(),
    })?;
    let margin = problem.warm_start.as_ref().map(|_| WARM_FRICTION_MARGIN);
    let mut nlp = CycleNlp::with_options(spec, opts.friction, opts.exact_hessian, margin);
    if let Some(mu) = opts.mu {
        nlp.set_mu(mu).map_err(|e| ProblemError {
            field: "mu".into(),
            message: e,
        })?;
    }
    Ok(nlp)
}

/// Solves one cycle problem. `Err` only for bad input; every solver outcome is a result.
pub fn solve_problem(
    problem: &CycleProblemJson,
    opts: &SolveOptions,
) -> Result<CycleSolution, ProblemError> {
    let t0 = Instant::now();
    let nlp = build_nlp(problem, opts)?;
    let (x0, warm) = match &problem.warm_start {
        Some(plan) => (guess_from_plan(&nlp, plan)?, true),
        None => (cold_guess(&nlp), false),
    };
    solve_nlp(&nlp, &x0, warm, opts, t0)
}

/// Goes on with a solve of `problem` that stopped at a limit (`stopped`, the `sqp` of the
/// [`CycleSolution`] [`solve_problem`] or this function returned for the same problem, with its
/// [`SqpResult::state`]), on the same NLP (the problem's warm start, if any, only shapes the
/// NLP as it did then), as the solve would have gone on without the limit
/// ([`lgrhp_sqp::resume`]). Its `solve_ms` is that of the continuation alone; `iterations`
/// counts the whole solve.
pub fn resume_problem(
    problem: &CycleProblemJson,
    opts: &SolveOptions,
    stopped: &SqpResult,
) -> Result<CycleSolution, ProblemError> {
    let bad = |message: String| ProblemError {
        field: "resume".into(),
        message,
    };
    let state = stopped.state.as_deref().ok_or_else(|| {
        bad(format!(
            "a solve that ended `{}` cannot be resumed (only one stopped by its iteration or time limit)",
            stopped.status.as_str()
        ))
    })?;
    let t0 = Instant::now();
    let nlp = build_nlp(problem, opts)?;
    use lgrhp_sqp::Nlp;
    if state.x().len() != nlp.num_vars() {
        return Err(bad(format!(
            "the stopped solve has {} variables, the problem {}",
            state.x().len(),
            nlp.num_vars()
        )));
    }
    let sqp = lgrhp_sqp::resume_cancellable(&nlp, state, &opts.settings, opts.cancel.as_ref())
        .map_err(|e| bad(e.to_string()))?;
    finish(&nlp, sqp, problem.warm_start.is_some(), opts, t0)
}

/// Runs the SQP on a built problem from x0.
pub fn solve_nlp(
    nlp: &CycleNlp,
    x0: &[f64],
    warm: bool,
    opts: &SolveOptions,
    t0: Instant,
) -> Result<CycleSolution, ProblemError> {
    let sqp = lgrhp_sqp::solve_cancellable(nlp, x0, None, &opts.settings, opts.cancel.as_ref())
        .map_err(|e| ProblemError {
            field: "problem".into(),
            message: e.to_string(),
        })?;
    finish(nlp, sqp, warm, opts, t0)
}

/// The cycle's result read off the SQP's.
fn finish(
    nlp: &CycleNlp,
    sqp: SqpResult,
    warm: bool,
    opts: &SolveOptions,
    t0: Instant,
) -> Result<CycleSolution, ProblemError> {
    use lgrhp_sqp::Nlp;
    let solve_ms = t0.elapsed().as_secs_f64() * 1e3;
    let terms = nlp.objective(&sqp.x, None);
    let plan = plan_from_x(&nlp.layout, &sqp.x);
    let result = CycleResultJson {
        status: sqp.status.into(),
        objective: terms.total(),
        iterations: sqp.iterations,
        solve_ms,
        plan,
        objective_terms: Some(ObjectiveTermsJson {
            running: terms.running,
            goal: terms.goal,
            local_objective: terms.local_objective,
        }),
        kkt: Some(KktJson {
            primal: sqp.kkt.primal,
            dual: sqp.kkt.dual,
            complementarity: sqp.kkt.complementarity,
        }),
        worst_constraint: sqp.worst_row.as_ref().map(|w| WorstConstraintJson {
            name: w.label.clone(),
            violation: w.violation,
        }),
        solver: Some(SolverInfoJson {
            name: "lgrhp-sqp/clarabel".into(),
            friction: opts.friction.name().into(),
            mu: opts.mu,
            qp_iterations: sqp.qp_iterations,
            qp_vars: sqp.qp_vars,
            qp_rows: sqp.qp_rows,
            nlp_vars: nlp.num_vars(),
            nlp_rows: nlp.num_rows(),
            warm_started: warm,
        }),
    };
    Ok(CycleSolution { result, terms, sqp })
}
