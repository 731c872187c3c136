//! An independent checker of one planned cycle: the Rust counterpart of `shared/tools/check_plan.py`.
//!
//! [`check_plan`] takes a cycle problem and a plan (durations, landings, knots), rebuilds the contact
//! schedule from the problem alone, evaluates every constraint family of the centroidal multi-contact TO
//! (formulation, section 1) and recomputes the objective. It shares no code with the trajectory
//! optimisation assembly: only the JSON types ([`crate::io`]), the patch geometry
//! ([`lgrhp_terrain::Patch`]) and the robot constants and polytopes ([`crate::robot`]).
//!
//! Conventions (as in `check_plan.py`):
//!
//! * a step is 3 phases (pre-swing DS, swing, landing DS) of 8 knots each; the plan has `24 n + 1` knots,
//!   the last knot belonging to the last phase;
//! * contacts per knot: pre-swing DS, both feet at their current places; swing, the stance foot only;
//!   landing DS, the stance foot and the landed foot (on its horizon patch); the first swing foot is
//!   `problem.swing`, later steps alternate;
//! * corner forces are ordered FL, FR, RL, RR: `p ± 0.11 t_x ± 0.06 t_y` in the frame of the patch the foot
//!   stands on (`t_x = unit(p1 − p2)`, `n = unit(t_x × unit(p2 − p3))`, `t_y = n × t_x`);
//! * the angular-momentum rate bounds and the dynamics are not checked at the last knot (its forces drive
//!   no interval);
//! * without a local objective the phase durations are bounded by the DS/SS limits, with one by
//!   `(1 ± ε)·predicted` (ε = `slack`, default 0.15); in both cases the first step lasts at most
//!   [`TS_MAX_LEVEL1`](crate::robot::TS_MAX_LEVEL1) and no duration is negative;
//! * objective: `Σ_k h_k (|c̈_k|² + |L_k|²)` over the intervals, plus `10 |c_xy(T) − goal|²` (goal default
//!   `[30, 0]`) or, with a local objective, `10⁴` times the squared distance of the final CoM, CoM velocity,
//!   angular momentum and first landing to their targets.
//!
//! Each family's violation is `max(0, worst margin)`, exactly the number `check_plan.py` prints; its
//! location is where the worst margin occurs (the tightest place even when the family is satisfied).
//! Knots are numbered from 0 (`"k12 right"`), steps from 1 (`"step 2"`). Deliberate differences from the
//! script, which would crash or silently ignore them: an empty horizon, an invalid patch and a non-finite
//! number in the plan (or in the problem's state, feet, goal or local objective) are [`CheckError`]s.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::str::FromStr;

use lgrhp_terrain::{Patch, PatchError};
use nalgebra::Vector3;

use crate::io::{CycleProblemJson, LocalObjectiveJson, PlanJson, Vec3};
use crate::robot::{
    lg_duration_bounds, Foot, KinematicModel, COM_HEIGHT_MAX, COM_HEIGHT_MIN, COM_VEL_BOUNDS,
    DS_DURATION, FORCE_MAX, GOAL_WEIGHT, GRAVITY, KNOTS_PER_PHASE, LDOT_MAX,
    LOCAL_OBJECTIVE_WEIGHT, L_MAX, MASS, MU, SS_DURATION, TS_MAX_LEVEL1,
};
use crate::spec::FrictionModel;

/// The constraint families, named as in `check_plan.py` (alphabetical order, as it prints them).
pub const FAMILIES: [&str; 13] = [
    "angular_momentum_bounds",
    "angular_momentum_rate_bounds",
    "com_height",
    "com_kinematics",
    "com_velocity_bounds",
    "dynamics",
    "force_bounds",
    "friction_cone",
    "initial_state",
    "landing_on_patch",
    "phase_durations",
    "relative_foot",
    "swing_foot_force",
];

/// Default goal (x, y) when the problem gives none.
pub const DEFAULT_GOAL: [f64; 2] = [30.0, 0.0];
/// Default duration slack ε of the local objective.
pub const DEFAULT_SLACK: f64 = 0.15;

const PHASES_PER_STEP: usize = 3;
const KNOTS_PER_STEP: usize = PHASES_PER_STEP * KNOTS_PER_PHASE;
const CORNER_NAMES: [&str; 4] = ["FL", "FR", "RL", "RR"];
const PHASE_NAMES: [&str; 3] = ["pre-swing DS", "swing", "landing DS"];
const AXES: [&str; 3] = ["x", "y", "z"];

/// The outcome of [`check_plan`].
#[derive(Debug, Clone, PartialEq)]
pub struct CheckReport {
    /// worst violation per constraint family (≥ 0), families named exactly as in check_plan.py:
    /// relative_foot, landing_on_patch, phase_durations, initial_state, friction_cone, force_bounds,
    /// com_kinematics, com_height, swing_foot_force, angular_momentum_bounds,
    /// angular_momentum_rate_bounds, com_velocity_bounds, dynamics
    pub violations: BTreeMap<String, f64>,
    /// where the worst violation of each family occurs, e.g. "k12 right" or "step 2"
    pub locations: BTreeMap<String, String>,
    /// The largest of [`CheckReport::violations`].
    pub max_violation: f64,
    /// `Σ h (|c̈|² + |L|²)` over the knot intervals.
    pub running_cost: f64,
    /// The goal term, or the local-objective term when the problem has one.
    pub terminal_cost: f64,
    /// `running_cost + terminal_cost`.
    pub objective: f64,
}

impl CheckReport {
    /// Whether every family is within `tol` (false if any violation is NaN).
    pub fn passes(&self, tol: f64) -> bool {
        self.violations.values().all(|&v| v <= tol)
    }

    /// The family with the largest violation (the first in name order on ties).
    pub fn worst(&self) -> Option<(&str, f64)> {
        self.violations
            .iter()
            .fold(None, |best: Option<(&str, f64)>, (k, &v)| match best {
                Some((_, b)) if v <= b => best,
                _ => Some((k.as_str(), v)),
            })
    }
}

/// Why a plan (or its problem) cannot be checked at all.
#[derive(Debug, thiserror::Error)]
pub enum CheckError {
    /// The problem has no step to plan.
    #[error("the problem's horizon is empty: a cycle needs at least one step")]
    EmptyHorizon,
    /// The plan does not have `24 n + 1` knots.
    #[error("the plan has {got} knots, expected {expected} (24 per step + 1 for {steps} step(s))")]
    KnotCount {
        /// Knots in the plan.
        got: usize,
        /// `24 n + 1`.
        expected: usize,
        /// n, the number of steps of the horizon.
        steps: usize,
    },
    /// The plan does not have `3 n` durations.
    #[error(
        "the plan has {got} phase durations, expected {expected} (3 per step for {steps} step(s))"
    )]
    DurationCount {
        /// Durations in the plan.
        got: usize,
        /// `3 n`.
        expected: usize,
        /// n.
        steps: usize,
    },
    /// The plan does not have one landing per step.
    #[error("the plan has {got} landings, expected {expected} (one per step)")]
    LandingCount {
        /// Landings in the plan.
        got: usize,
        /// n.
        expected: usize,
    },
    /// A foot carries a number of corner forces other than 4 (or none).
    #[error(
        "knot {knot}, {foot} foot: {got} corner forces, expected 4 (front-left, front-right, rear-left, rear-right) or none"
    )]
    CornerCount {
        /// 0-based knot index.
        knot: usize,
        /// "left" or "right".
        foot: &'static str,
        /// Number of forces given.
        got: usize,
    },
    /// A patch of the problem is not a valid contact patch.
    #[error("{which} is not a valid patch: {source}")]
    BadPatch {
        /// Which patch, e.g. "left_patch" or "horizon[2]".
        which: String,
        /// Why.
        #[source]
        source: PatchError,
    },
    /// A local objective is given with a horizon of more than one step.
    #[error("a local objective needs a 1-step horizon, the problem has {steps} steps")]
    LocalObjectiveHorizon {
        /// n.
        steps: usize,
    },
    /// A number of the plan, or of the problem's state, feet, goal or local objective, is NaN or infinite.
    #[error("{what} is not a finite number")]
    NonFinite {
        /// Which number, e.g. "knot 12 com_vel" or "landing 2".
        what: String,
    },
    /// `swing` is neither "left" nor "right".
    #[error("unknown swing foot '{0}': expected \"left\" or \"right\"")]
    UnknownSwing(String),
}

/// Worst margin and its location, per family.
struct Tracker {
    worst: BTreeMap<&'static str, (f64, String)>,
}

impl Tracker {
    fn new() -> Self {
        Tracker {
            worst: BTreeMap::new(),
        }
    }

    /// Records margin `v` (positive = violated) of `family`, located by `loc` (formatted only when needed).
    fn note(&mut self, family: &'static str, v: f64, loc: impl FnOnce() -> String) {
        let v = if v.is_nan() { f64::INFINITY } else { v };
        match self.worst.get_mut(family) {
            Some(entry) => {
                if v > entry.0 {
                    *entry = (v, loc());
                }
            }
            None => {
                self.worst.insert(family, (v, loc()));
            }
        }
    }
}

fn v3(a: &Vec3) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

/// `max_i |v_i|` (NaN if any component is NaN).
fn max_abs(v: &Vector3<f64>) -> f64 {
    max_of(v.iter().map(|x| x.abs()))
}

fn max_of(values: impl IntoIterator<Item = f64>) -> f64 {
    values.into_iter().fold(f64::NEG_INFINITY, |m, x| {
        if x.is_nan() || m.is_nan() {
            f64::NAN
        } else {
            m.max(x)
        }
    })
}

fn foot_index(f: Foot) -> usize {
    match f {
        Foot::Left => 0,
        Foot::Right => 1,
    }
}

/// Rejects NaN and infinities in the plan and in the numbers of the problem the checker uses (the patches
/// are validated by [`Patch::from_vecs`]).
fn check_finite(problem: &CycleProblemJson, plan: &PlanJson) -> Result<(), CheckError> {
    let bad = |what: String| Err(CheckError::NonFinite { what });
    let finite = |xs: &[f64]| xs.iter().all(|x| x.is_finite());
    for (j, d) in plan.durations.iter().enumerate() {
        if !d.is_finite() {
            return bad(format!("duration {j}"));
        }
    }
    for (i, p) in plan.landings.iter().enumerate() {
        if !finite(p) {
            return bad(format!("landing {i}"));
        }
    }
    for (k, kn) in plan.knots.iter().enumerate() {
        for (name, x) in [
            ("com", &kn.com),
            ("com_vel", &kn.com_vel),
            ("ang_mom", &kn.ang_mom),
        ] {
            if !finite(x) {
                return bad(format!("knot {k} {name}"));
            }
        }
        for (foot, fl) in [("left", &kn.forces.left), ("right", &kn.forces.right)] {
            if !fl.iter().all(|f| finite(f)) {
                return bad(format!("knot {k} forces.{foot}"));
            }
        }
    }
    let st = &problem.state;
    for (name, x) in [
        ("state.com", &st.com),
        ("state.com_vel", &st.com_vel),
        ("state.ang_mom", &st.ang_mom),
        ("feet.left", &problem.feet.left),
        ("feet.right", &problem.feet.right),
    ] {
        if !finite(x) {
            return bad(format!("problem {name}"));
        }
    }
    if let Some(g) = &problem.goal {
        if !finite(g) {
            return bad("problem goal".to_string());
        }
    }
    if let Some(lo) = &problem.local_objective {
        for (name, x) in [
            ("com", &lo.com),
            ("com_vel", &lo.com_vel),
            ("ang_mom", &lo.ang_mom),
            ("landing", &lo.landing),
            ("durations", &lo.durations),
        ] {
            if !finite(x) {
                return bad(format!("problem local_objective.{name}"));
            }
        }
        if let Some(e) = lo.slack {
            if !e.is_finite() {
                return bad("problem local_objective.slack".to_string());
            }
        }
    }
    Ok(())
}

/// How far a corner force (tangential components `ft`, `fb`, normal `fnorm`) is outside the
/// friction model (≤ 0 inside; in N).
fn friction_violation(friction: FrictionModel, mu: f64, ft: f64, fb: f64, fnorm: f64) -> f64 {
    let tangential = match friction.pyramid_mu(mu) {
        Some(m) => (ft.abs() - m * fnorm).max(fb.abs() - m * fnorm),
        None => ft.hypot(fb) - mu * fnorm,
    };
    tangential.max(-fnorm)
}

/// Where a foot bears force: contact point and index of its patch.
type Contact = (Vector3<f64>, usize);

/// Checks `plan` against `problem` with the authors' friction pyramid (which the plans of every
/// friction model satisfy): [`check_plan_with`] for the plan's own model.
pub fn check_plan(problem: &CycleProblemJson, plan: &PlanJson) -> Result<CheckReport, CheckError> {
    check_plan_with(problem, plan, FrictionModel::Pyramid)
}

/// Checks `plan` against `problem` with the friction model it was planned with: the worst
/// violation of every constraint family and the objective recomputed with the formulation's
/// weights. Errors only for a malformed plan or problem.
pub fn check_plan_with(
    problem: &CycleProblemJson,
    plan: &PlanJson,
    friction: FrictionModel,
) -> Result<CheckReport, CheckError> {
    check_plan_with_mu(problem, plan, friction, MU)
}

/// [`check_plan_with`] for a plan made with friction coefficient `mu` (`lgrhp episode --mu`).
pub fn check_plan_with_mu(
    problem: &CycleProblemJson,
    plan: &PlanJson,
    friction: FrictionModel,
    mu: f64,
) -> Result<CheckReport, CheckError> {
    let swing0 = check_shapes(problem, plan)?;
    check_finite(problem, plan)?;
    let patches = problem_patches(problem)?;
    let lo = problem.local_objective.as_ref();
    let mut t = Tracker::new();
    let sched = check_steps(problem, plan, swing0, &patches, &mut t);
    check_timing(&plan.durations, lo, &mut t);
    check_initial_state(problem, plan, &mut t);
    let knots = KnotCheck {
        plan,
        sched: &sched,
        patches: &patches,
        terminal_viability: lo.and_then(|lo| lo.terminal_viability),
        friction,
        mu,
    };
    let running = (0..plan.knots.len())
        .map(|k| knots.check(k, &mut t))
        .sum::<f64>();
    let terminal = terminal_cost(problem, plan);

    let mut violations = BTreeMap::new();
    let mut locations = BTreeMap::new();
    for (name, (v, loc)) in t.worst {
        violations.insert(name.to_string(), v.max(0.0));
        locations.insert(name.to_string(), loc);
    }
    let max_violation = violations.values().fold(0.0_f64, |m, &v| m.max(v));
    Ok(CheckReport {
        violations,
        locations,
        max_violation,
        running_cost: running,
        terminal_cost: terminal,
        objective: running + terminal,
    })
}

/// The plan's sizes against the problem's horizon; returns the first swing foot.
fn check_shapes(problem: &CycleProblemJson, plan: &PlanJson) -> Result<Foot, CheckError> {
    let n = problem.horizon.len();
    if n == 0 {
        return Err(CheckError::EmptyHorizon);
    }
    if plan.knots.len() != KNOTS_PER_STEP * n + 1 {
        return Err(CheckError::KnotCount {
            got: plan.knots.len(),
            expected: KNOTS_PER_STEP * n + 1,
            steps: n,
        });
    }
    if plan.durations.len() != PHASES_PER_STEP * n {
        return Err(CheckError::DurationCount {
            got: plan.durations.len(),
            expected: PHASES_PER_STEP * n,
            steps: n,
        });
    }
    if plan.landings.len() != n {
        return Err(CheckError::LandingCount {
            got: plan.landings.len(),
            expected: n,
        });
    }
    let swing0 = Foot::from_str(&problem.swing)
        .map_err(|_| CheckError::UnknownSwing(problem.swing.clone()))?;
    if problem.local_objective.is_some() && n != 1 {
        return Err(CheckError::LocalObjectiveHorizon { steps: n });
    }
    for (k, kn) in plan.knots.iter().enumerate() {
        for (foot, fl) in [("left", &kn.forces.left), ("right", &kn.forces.right)] {
            if !fl.is_empty() && fl.len() != 4 {
                return Err(CheckError::CornerCount {
                    knot: k,
                    foot,
                    got: fl.len(),
                });
            }
        }
    }
    Ok(swing0)
}

/// The problem's patches: 0 = left_patch, 1 = right_patch, 2 + i = horizon[i].
fn problem_patches(problem: &CycleProblemJson) -> Result<Vec<Patch>, CheckError> {
    [
        ("left_patch".to_string(), &problem.left_patch),
        ("right_patch".to_string(), &problem.right_patch),
    ]
    .into_iter()
    .chain(
        problem
            .horizon
            .iter()
            .enumerate()
            .map(|(i, p)| (format!("horizon[{i}]"), p)),
    )
    .map(|(which, verts)| {
        Patch::from_vecs(verts).map_err(|source| CheckError::BadPatch { which, source })
    })
    .collect()
}

/// The step constraints (reachability both ways, the landed foot on its patch); returns the
/// contact schedule per knot (left, right).
fn check_steps(
    problem: &CycleProblemJson,
    plan: &PlanJson,
    swing0: Foot,
    patches: &[Patch],
    t: &mut Tracker,
) -> Vec<[Option<Contact>; 2]> {
    let model = KinematicModel::talos();
    let mut sched: Vec<[Option<Contact>; 2]> = Vec::with_capacity(plan.knots.len());
    let mut current: [Contact; 2] = [(v3(&problem.feet.left), 0), (v3(&problem.feet.right), 1)];
    for i in 0..problem.horizon.len() {
        let w = if i % 2 == 0 { swing0 } else { swing0.other() };
        let s = w.other();
        let (wi, si) = (foot_index(w), foot_index(s));
        let before = current;
        let mut after = current;
        after[wi] = (v3(&plan.landings[i]), 2 + i);
        let mut stance_only = [None, None];
        stance_only[si] = Some(before[si]);
        for k in 0..KNOTS_PER_STEP {
            sched.push(match k / KNOTS_PER_PHASE {
                0 => before.map(Some),
                1 => stance_only,
                _ => after.map(Some),
            });
        }
        let (ps, rs) = (after[si].0, &patches[after[si].1]);
        let (pw, rw) = (after[wi].0, &patches[after[wi].1]);
        let step = i + 1;
        let x = rs.to_local(&(pw - ps));
        t.note(
            "relative_foot",
            model.foot_polytope(w, s).violation(&[x.x, x.y, x.z]),
            || format!("step {step} ({w} in {s})"),
        );
        let x = rw.to_local(&(ps - pw));
        t.note(
            "relative_foot",
            model.foot_polytope(s, w).violation(&[x.x, x.y, x.z]),
            || format!("step {step} ({s} in {w})"),
        );
        let landing_patch = &patches[2 + i];
        for (c, name) in landing_patch.foot_corners(&pw).iter().zip(CORNER_NAMES) {
            t.note(
                "landing_on_patch",
                landing_patch.outside_distance(c),
                || format!("step {step} {name}"),
            );
        }
        current = after;
    }
    // the last knot belongs to the last phase
    if let Some(&last) = sched.last() {
        sched.push(last);
    }
    sched
}

/// Phase durations within their bounds (the local objective's around its predictions), the first
/// step within Ts3 and every duration nonnegative.
fn check_timing(d: &[f64], lo: Option<&LocalObjectiveJson>, t: &mut Tracker) {
    match lo {
        None => {
            for (j, &dj) in d.iter().enumerate() {
                let (lo_b, hi_b) = if j % 3 == 1 { SS_DURATION } else { DS_DURATION };
                t.note("phase_durations", max_of([lo_b - dj, dj - hi_b]), || {
                    format!("step {} {}", j / 3 + 1, PHASE_NAMES[j % 3])
                });
            }
        }
        Some(lo) => {
            let eps = lo.slack.unwrap_or(DEFAULT_SLACK);
            let limits = lo.phase_limits.unwrap_or(false);
            for (j, (&dj, &ds)) in d.iter().zip(lo.durations.iter()).enumerate() {
                let (lo_b, hi_b) = lg_duration_bounds(j, ds, eps, limits);
                t.note("phase_durations", max_of([lo_b - dj, dj - hi_b]), || {
                    format!("step 1 {} (predicted {ds:.4} s)", PHASE_NAMES[j])
                });
            }
        }
    }
    let first_step: f64 = d[..3].iter().sum();
    t.note("phase_durations", first_step - TS_MAX_LEVEL1, || {
        "step 1 total".to_string()
    });
    for (j, &dj) in d.iter().enumerate() {
        t.note("phase_durations", -dj, || {
            format!("step {} {} (sign)", j / 3 + 1, PHASE_NAMES[j % 3])
        });
    }
}

/// The first knot's c, ċ and L equal the problem's state.
fn check_initial_state(problem: &CycleProblemJson, plan: &PlanJson, t: &mut Tracker) {
    let k0 = &plan.knots[0];
    let st = &problem.state;
    for (name, a, b) in [
        ("com", &k0.com, &st.com),
        ("com_vel", &k0.com_vel, &st.com_vel),
        ("ang_mom", &k0.ang_mom, &st.ang_mom),
    ] {
        for ax in 0..3 {
            t.note("initial_state", (a[ax] - b[ax]).abs(), || {
                format!("k0 {name}.{}", AXES[ax])
            });
        }
    }
}

/// What the per-knot checks read: the plan, its contact schedule and the friction model.
struct KnotCheck<'a> {
    plan: &'a PlanJson,
    sched: &'a [[Option<Contact>; 2]],
    patches: &'a [Patch],
    terminal_viability: Option<f64>,
    friction: FrictionModel,
    mu: f64,
}

impl KnotCheck<'_> {
    /// The contact, bound and dynamics families of knot k; returns its running cost.
    fn check(&self, k: usize, t: &mut Tracker) -> f64 {
        let knots = &self.plan.knots;
        let last_k = knots.len() - 1;
        let kn = &knots[k];
        let cd = v3(&kn.com_vel);
        let l = v3(&kn.ang_mom);
        let mut ftot = Vector3::zeros();
        let mut ldot = Vector3::zeros();
        for foot in Foot::BOTH {
            self.check_foot(k, foot, (&mut ftot, &mut ldot), t);
        }
        t.note("angular_momentum_bounds", max_abs(&l) - L_MAX, || {
            format!("k{k}")
        });
        for ax in 0..3 {
            let (lo_b, hi_b) = COM_VEL_BOUNDS[ax];
            t.note(
                "com_velocity_bounds",
                max_of([lo_b - cd[ax], cd[ax] - hi_b]),
                || format!("k{k} com_vel.{}", AXES[ax]),
            );
        }
        if k == last_k {
            return 0.0;
        }
        t.note(
            "angular_momentum_rate_bounds",
            max_abs(&ldot) - LDOT_MAX,
            || format!("k{k}"),
        );
        let c = v3(&kn.com);
        let h = self.plan.durations[k / KNOTS_PER_PHASE] / KNOTS_PER_PHASE as f64;
        let acc = Vector3::new(ftot.x / MASS, ftot.y / MASS, ftot.z / MASS - GRAVITY);
        let nx = &knots[k + 1];
        t.note("dynamics", max_abs(&(v3(&nx.com) - (c + cd * h))), || {
            format!("k{k} com")
        });
        t.note(
            "dynamics",
            max_abs(&(v3(&nx.com_vel) - (cd + acc * h))),
            || format!("k{k} com_vel"),
        );
        t.note(
            "dynamics",
            max_abs(&(v3(&nx.ang_mom) - (l + ldot * h))),
            || format!("k{k} ang_mom"),
        );
        h * (acc.dot(&acc) + l.dot(&l))
    }

    /// One foot at knot k: friction, force bounds, CoM kinematics and height (and the terminal
    /// viability at the last knot) in contact, no force in swing. Adds the foot's forces and their
    /// moments about the CoM to `ftot` and `moment`.
    fn check_foot(
        &self,
        k: usize,
        foot: Foot,
        (ftot, moment): (&mut Vector3<f64>, &mut Vector3<f64>),
        t: &mut Tracker,
    ) {
        let model = KinematicModel::talos();
        let kn = &self.plan.knots[k];
        let zero4 = [[0.0; 3]; 4];
        let given = match foot {
            Foot::Left => &kn.forces.left,
            Foot::Right => &kn.forces.right,
        };
        let fl: &[Vec3] = if given.is_empty() { &zero4 } else { given };
        let Some((pos, pi)) = self.sched[k][foot_index(foot)] else {
            let m = max_of(fl.iter().map(|f| max_abs(&v3(f))));
            t.note("swing_foot_force", m, || format!("k{k} {foot}"));
            return;
        };
        let c = v3(&kn.com);
        let patch = &self.patches[pi];
        let (tx, ty, nn) = (patch.tx(), patch.ty(), patch.normal());
        for ((corner, f), name) in patch.foot_corners(&pos).iter().zip(fl).zip(CORNER_NAMES) {
            let f = v3(f);
            let fnorm = f.dot(&nn);
            t.note(
                "friction_cone",
                friction_violation(self.friction, self.mu, f.dot(&tx), f.dot(&ty), fnorm),
                || format!("k{k} {foot} {name}"),
            );
            t.note("force_bounds", max_abs(&f) - FORCE_MAX, || {
                format!("k{k} {foot} {name}")
            });
            *ftot += f;
            *moment += (corner - c).cross(&f);
        }
        let rel = patch.to_local(&(c - pos));
        t.note(
            "com_kinematics",
            model.com_polytope(foot).violation(&[rel.x, rel.y, rel.z]),
            || format!("k{k} {foot}"),
        );
        t.note(
            "com_height",
            max_of([COM_HEIGHT_MIN - rel.z, rel.z - COM_HEIGHT_MAX]),
            || format!("k{k} {foot}"),
        );
        // LG-RHP's terminal viability: the same sets for c + τ ċ at the last knot
        if let (true, Some(tau)) = (k + 1 == self.plan.knots.len(), self.terminal_viability) {
            let ahead = patch.to_local(&(c + v3(&kn.com_vel) * tau - pos));
            t.note(
                "terminal_viability",
                max_of([
                    model
                        .com_polytope(foot)
                        .violation(&[ahead.x, ahead.y, ahead.z]),
                    COM_HEIGHT_MIN - ahead.z,
                    ahead.z - COM_HEIGHT_MAX,
                ]),
                || format!("k{k} {foot} (tau {tau} s)"),
            );
        }
    }
}

/// The terminal cost: the goal distance, or the local objective's weighted squared distances.
fn terminal_cost(problem: &CycleProblemJson, plan: &PlanJson) -> f64 {
    let last = &plan.knots[plan.knots.len() - 1];
    let sq = |a: &Vec3, b: &Vec3| -> f64 { (0..3).map(|i| (a[i] - b[i]).powi(2)).sum() };
    match &problem.local_objective {
        None => {
            let goal = problem.goal.unwrap_or(DEFAULT_GOAL);
            GOAL_WEIGHT * ((last.com[0] - goal[0]).powi(2) + (last.com[1] - goal[1]).powi(2))
        }
        Some(lo) => {
            LOCAL_OBJECTIVE_WEIGHT
                * (sq(&last.com, &lo.com)
                    + sq(&last.com_vel, &lo.com_vel)
                    + sq(&last.ang_mom, &lo.ang_mom)
                    + sq(&plan.landings[0], &lo.landing))
        }
    }
}

/// A human-readable report: one line per family (name, violation, location), then the costs.
pub fn format_report(r: &CheckReport) -> String {
    let mut s = String::new();
    for (name, v) in &r.violations {
        let loc = r.locations.get(name).map(String::as_str).unwrap_or("");
        let _ = writeln!(s, "{name:<30} {v:.3e}  {loc}");
    }
    let _ = writeln!(s, "{:<30} {:.3e}", "max_violation", r.max_violation);
    for (name, v) in [
        ("running_cost", r.running_cost),
        ("terminal_cost", r.terminal_cost),
        ("objective", r.objective),
    ] {
        let _ = writeln!(s, "{name:<30} {v:.9}");
    }
    s
}
