//! The centroidal TO of one cycle as an [`Nlp`]: every constraint family as a named block per
//! knot or step, analytic Jacobians, and Hessian elements for the SQP's convex model.
//!
//! All constraint rows are written by one routine, [`CycleNlp::assemble`], which runs in three
//! modes: recording the block and Jacobian structure once, filling values, or rows only (line
//! search). Structure and values can therefore never disagree.

use lgrhp_sqp::{Cone, ConeBlock, Evaluation, HessianElement, Nlp};
use lgrhp_terrain::{Matrix3, Vector3};
use nalgebra::DMatrix;

use crate::layout::{Contact, FootPos, Knot, Layout, FORCE_SCALE};
use crate::robot::*;
use crate::spec::{CycleSpec, FrictionModel};

/// Screening margins (row units) below which a row is always in the QP.
const MARGIN_LENGTH: f64 = 0.05;
const MARGIN_FORCE: f64 = 100.0;
const MARGIN_TIME: f64 = 0.2;
/// Clipping scale of the duration coordinate in the interval Hessian elements.
pub const DURATION_CLIP_SCALE: f64 = 0.1;

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

fn v3(x: &[f64], o: usize) -> Vector3<f64> {
    Vector3::new(x[o], x[o + 1], x[o + 2])
}

/// Per contact at a knot: first force variable, patch rotation, corner positions and world
/// corner forces.
type ContactForces = (usize, Matrix3<f64>, [Vector3<f64>; 4], [Vector3<f64>; 4]);

/// Jacobian sink of the assembly routine.
enum Jac<'a> {
    Record(&'a mut Vec<(usize, usize)>),
    Fill(&'a mut [f64], usize),
    Skip,
}

impl Jac<'_> {
    #[inline]
    fn put(&mut self, r: usize, c: usize, v: f64) {
        match self {
            Jac::Record(s) => s.push((r, c)),
            Jac::Fill(vals, i) => {
                vals[*i] = v;
                *i += 1;
            }
            Jac::Skip => {}
        }
    }
    fn on(&self) -> bool {
        !matches!(self, Jac::Skip)
    }
}

/// Row sink: allocates blocks in order and stores values.
struct Rows<'a> {
    blocks: Option<&'a mut Vec<ConeBlock>>,
    values: Option<&'a mut [f64]>,
    next: usize,
}

impl Rows<'_> {
    fn block(
        &mut self,
        name: &str,
        tag: &str,
        cone: Cone,
        len: usize,
        margin: Option<f64>,
    ) -> usize {
        let start = self.next;
        if let Some(b) = self.blocks.as_deref_mut() {
            b.push(ConeBlock {
                name: name.to_string(),
                tag: tag.to_string(),
                cone,
                start,
                len,
                screen_margin: margin,
            });
        }
        self.next += len;
        start
    }
    #[inline]
    fn set(&mut self, r: usize, v: f64) {
        if let Some(vals) = self.values.as_deref_mut() {
            vals[r] = v;
        }
    }
}

/// One interval of forward Euler, `h = d / 8`.
struct EulerStep<'a> {
    h: f64,
    duration: usize,
    x: &'a [f64],
}

impl EulerStep<'_> {
    /// The block `z_{k+1} − z_k − h·r = 0` where the rate `r = coef·y + const` (value given),
    /// for the 3-vectors at variables (`next`, `cur`) and the rate variable `y`.
    #[allow(clippy::too_many_arguments)]
    fn block(
        &self,
        rows: &mut Rows,
        jac: &mut Jac,
        name: &str,
        tag: &str,
        (next, cur): (usize, usize),
        (y, coef): (usize, f64),
        rate: &Vector3<f64>,
    ) {
        let r = rows.block(name, tag, Cone::Zero, 3, None);
        for a in 0..3 {
            rows.set(r + a, self.x[next + a] - self.x[cur + a] - self.h * rate[a]);
            if jac.on() {
                jac.put(r + a, next + a, 1.0);
                jac.put(r + a, cur + a, -1.0);
                jac.put(r + a, y + a, -self.h * coef);
                jac.put(r + a, self.duration, -rate[a] / KNOTS_PER_PHASE as f64);
            }
        }
    }
}

/// What a Hessian element stands for.
#[derive(Clone, Debug)]
enum ElementKind {
    /// Interval k: running cost and the bilinear duration terms of the dynamics.
    Interval { k: usize, rows: usize },
    /// (c_k, Σ F) cross term of the angular-momentum-rate definition.
    ComForce { rate_row: usize },
    /// (p_j, Σ F of one contact) cross term of the rate definition.
    FootForce { rate_row: usize },
    /// Constant diagonal (goal and local-objective costs).
    Constant(f64),
}

/// The cycle TO, ready for the SQP.
pub struct CycleNlp {
    pub spec: CycleSpec,
    pub layout: Layout,
    pub friction: FrictionModel,
    blocks: Vec<ConeBlock>,
    jac: Vec<(usize, usize)>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    elements: Vec<HessianElement>,
    kinds: Vec<ElementKind>,
    num_rows: usize,
    exact_hessian: bool,
    friction_margin: Option<f64>,
    /// the friction coefficient of the friction rows ([`CycleNlp::set_mu`]; default [`MU`])
    mu: f64,
    /// per variable, its weight in the SQP's proximal term (corner forces: [`FORCE_PROXIMAL_WEIGHT`])
    prox: Vec<f64>,
}

/// The weight of the corner forces in the SQP's proximal term, relative to the other variables'.
/// The cost sees the forces only through their sum per knot (its curvature on ΣF), so the
/// redistribution of a foot's load over its four corners is flat in the QP's objective: each
/// interior-point QP lands somewhere on that flat face, the active set of its friction rows
/// changes from one SQP iteration to the next by hundreds of rows, and the next iteration's
/// active-set step (docs/solver.md), which follows a direction the set leaves free and flat,
/// overshoots. A proximal term on the corner forces makes that step unique (the least change
/// of the forces). Measured on the CS1/CS2 LG-RHP evaluations, docs/solver.md.
pub const FORCE_PROXIMAL_WEIGHT: f64 = 5.0;

/// Objective split into its terms.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ObjectiveTerms {
    pub running: f64,
    pub goal: f64,
    pub local_objective: f64,
}

impl ObjectiveTerms {
    pub fn total(&self) -> f64 {
        self.running + self.goal + self.local_objective
    }
}

impl CycleNlp {
    /// The problem with the default, Gauss–Newton Hessian model and every friction row in
    /// the QP (see [`CycleNlp::with_options`]).
    pub fn new(spec: CycleSpec, friction: FrictionModel) -> Self {
        Self::with_options(spec, friction, false, None)
    }

    /// Sets the corner forces' weight in the SQP's proximal term (default
    /// [`FORCE_PROXIMAL_WEIGHT`]; 1 weighs them as every other variable). A weight that is not
    /// a finite positive number is refused, and the weights stay as they were.
    pub fn set_force_proximal_weight(&mut self, w: f64) -> Result<(), String> {
        if !(w.is_finite() && w > 0.0) {
            return Err(format!(
                "force proximal weight: {w} is not a finite positive number"
            ));
        }
        for kn in &self.layout.knots {
            for c in &kn.contacts {
                if let Some(f) = c.force {
                    self.prox[f..f + 12].fill(w);
                }
            }
        }
        Ok(())
    }

    /// Plans with friction coefficient `mu` instead of the formulation's [`MU`]: below it, a
    /// safety margin on the terrain's friction (the plan's corner forces then keep
    /// `mu / MU` of the friction the terrain offers). Refused unless `0 < mu ≤ 1`.
    pub fn set_mu(&mut self, mu: f64) -> Result<(), String> {
        if !(mu.is_finite() && mu > 0.0 && mu <= 1.0) {
            return Err(format!("mu: {mu} is not a friction coefficient in (0, 1]"));
        }
        self.mu = mu;
        Ok(())
    }

    /// The friction coefficient the rows use.
    pub fn mu(&self) -> f64 {
        self.mu
    }

    /// [`CycleNlp::with_options`] without friction screening.
    pub fn with_hessian_model(spec: CycleSpec, friction: FrictionModel, exact: bool) -> Self {
        Self::with_options(spec, friction, exact, None)
    }

    /// `exact`: the Hessian elements carry the whole Lagrangian Hessian (the bilinear duration
    /// terms of the dynamics and the cross products `(P_i − c) × F_i` of the moment), which
    /// the SQP clips to PSD. By default (`false`) they carry only the cost curvature
    /// (`d/4` on ΣF/m and on L per interval, the goal or local-objective weights), which is
    /// PSD as it stands. Clipping the indefinite terms overestimates the curvature along
    /// time-scaling and centre-of-pressure directions and needed several times more SQP
    /// iterations on the reference cases when this was chosen (docs/solver.md). The derivative
    /// tests use `exact = true` to check that the elements are the exact Hessian.
    ///
    /// `friction_margin`: make the pyramid friction rows screenable, rows whose value (in N)
    /// exceeds the margin staying out of the QP until a step would violate them. Worth it from
    /// a warm start; from a cold start it costs more screening rounds than it saves.
    pub fn with_options(
        spec: CycleSpec,
        friction: FrictionModel,
        exact: bool,
        friction_margin: Option<f64>,
    ) -> Self {
        let layout = Layout::new(&spec);
        let n = layout.num_vars;
        let mut nlp = CycleNlp {
            spec,
            layout,
            friction,
            blocks: Vec::new(),
            jac: Vec::new(),
            lo: vec![f64::NEG_INFINITY; n],
            hi: vec![f64::INFINITY; n],
            elements: Vec::new(),
            kinds: Vec::new(),
            num_rows: 0,
            exact_hessian: exact,
            friction_margin,
            mu: MU,
            prox: vec![1.0; n],
        };
        nlp.set_force_proximal_weight(FORCE_PROXIMAL_WEIGHT)
            .expect("the default weight is positive");
        nlp.set_bounds();
        let x = vec![0.5; n];
        let mut blocks = Vec::new();
        let mut jac = Vec::new();
        let rows = nlp.assemble(&x, Some(&mut blocks), None, Jac::Record(&mut jac));
        nlp.blocks = blocks;
        nlp.jac = jac;
        nlp.num_rows = rows;
        nlp.build_elements(exact);
        nlp
    }

    fn set_bounds(&mut self) {
        let l = &self.layout;
        let fmax = FORCE_MAX * 3f64.sqrt() / FORCE_SCALE;
        for (k, kn) in l.knots.iter().enumerate() {
            if k > 0 {
                for a in 0..3 {
                    (self.lo[kn.com + a], self.hi[kn.com + a]) = COM_POS_BOUNDS[a];
                    (self.lo[kn.com_vel + a], self.hi[kn.com_vel + a]) = COM_VEL_BOUNDS[a];
                    (self.lo[kn.ang_mom + a], self.hi[kn.ang_mom + a]) = (-L_MAX, L_MAX);
                }
            }
            if let Some(r) = kn.ang_mom_rate {
                for a in 0..3 {
                    (self.lo[r + a], self.hi[r + a]) = (-LDOT_MAX, LDOT_MAX);
                }
            }
            if let Some(r) = kn.force_sum {
                // implied by the corner bounds: 8 corners × 400 N per component
                let smax = 8.0 * FORCE_MAX / FORCE_SCALE;
                for a in 0..3 {
                    (self.lo[r + a], self.hi[r + a]) = (-smax, smax);
                }
            }
            for c in &kn.contacts {
                if let Some(f) = c.force {
                    for corner in 0..4 {
                        let o = f + 3 * corner;
                        // tangential components: implied by the world-frame box bound
                        (self.lo[o], self.hi[o]) = (-fmax, fmax);
                        (self.lo[o + 1], self.hi[o + 1]) = (-fmax, fmax);
                        // unilateral contact f·n ≥ 0 is implied by the friction rows
                        // (pyramid: the sum of a ± pair; cone: h_0 ≥ ‖…‖ ≥ 0), so the
                        // normal component gets only the implied box
                        (self.lo[o + 2], self.hi[o + 2]) = (-fmax, fmax);
                    }
                }
            }
        }
        for j in 0..3 * l.num_steps() {
            let (a, b) = match &self.spec.local_objective {
                Some(lo) => lg_duration_bounds(j, lo.durations[j], lo.slack, lo.phase_limits),
                None => {
                    if j % 3 == 1 {
                        SS_DURATION
                    } else {
                        DS_DURATION
                    }
                }
            };
            (self.lo[l.duration(j)], self.hi[l.duration(j)]) = (a, b);
        }
        for i in 0..l.num_steps() {
            for a in 0..3 {
                (self.lo[l.landing(i) + a], self.hi[l.landing(i) + a]) = CONTACT_BOUNDS[a];
            }
        }
    }

    /// The CoM-in-polytope and CoM-height rows of one contact at knot `kn`, on the point
    /// `c + τ ċ` of that knot (τ = 0: the knot's CoM itself; τ > 0 also depends on ċ).
    #[allow(clippy::too_many_arguments)]
    fn com_contact_rows(
        &self,
        rows: &mut Rows<'_>,
        jac: &mut Jac<'_>,
        x: &[f64],
        kn: &Knot,
        ct: &Contact,
        (kin_name, height_name): (&str, &str),
        tag: &str,
        tau: f64,
    ) {
        let l = &self.layout;
        let kin = KinematicModel::talos();
        let mut c = v3(x, kn.com);
        if tau > 0.0 {
            c += v3(x, kn.com_vel) * tau;
        }
        let patch = l.patch(ct);
        let rot = patch.rotation();
        let p = l.foot_position(ct.pos, x);
        let rel = rot.transpose() * (c - p);
        // ∂/∂c of a row linear in c, and the same through c + τ ċ for ċ and the landing
        let put_point = |jac: &mut Jac<'_>, r: usize, w: &Vector3<f64>| {
            for d in 0..3 {
                jac.put(r, kn.com + d, w[d]);
            }
            if tau > 0.0 {
                for d in 0..3 {
                    jac.put(r, kn.com_vel + d, tau * w[d]);
                }
            }
            if let FootPos::Landing(j) = ct.pos {
                for d in 0..3 {
                    jac.put(r, l.landing(j) + d, -w[d]);
                }
            }
        };
        let poly = kin.com_polytope(ct.foot);
        let r = rows.block(
            kin_name,
            tag,
            Cone::Nonnegative,
            poly.rows(),
            Some(MARGIN_LENGTH),
        );
        for (q, (a, b)) in poly.a.iter().zip(poly.b.iter()).enumerate() {
            let av = Vector3::new(a[0], a[1], a[2]);
            rows.set(r + q, b - av.dot(&rel));
            if jac.on() {
                put_point(jac, r + q, &-(rot * av)); // ∂(b − a·Rᵀ(c−p))/∂c
            }
        }
        let r = rows.block(height_name, tag, Cone::Nonnegative, 2, Some(MARGIN_LENGTH));
        let nrm = patch.normal();
        rows.set(r, rel.z - COM_HEIGHT_MIN);
        rows.set(r + 1, COM_HEIGHT_MAX - rel.z);
        if jac.on() {
            put_point(jac, r, &nrm);
            put_point(jac, r + 1, &-nrm);
        }
    }

    /// Positions of the 4 corners of a contact and the patch rotation.
    fn corners(&self, c: &Contact, x: &[f64]) -> ([Vector3<f64>; 4], Matrix3<f64>) {
        let patch = self.layout.patch(c);
        let p = self.layout.foot_position(c.pos, x);
        (patch.foot_corners(&p), patch.rotation())
    }

    /// World force of one corner.
    fn world_force(rot: &Matrix3<f64>, x: &[f64], o: usize) -> Vector3<f64> {
        rot * v3(x, o) * FORCE_SCALE
    }

    /// Writes all constraint rows at x, family by family in the formulation's order. Returns the
    /// number of rows.
    fn assemble(
        &self,
        x: &[f64],
        blocks: Option<&mut Vec<ConeBlock>>,
        values: Option<&mut [f64]>,
        mut jac: Jac,
    ) -> usize {
        let l = &self.layout;
        let mut rows = Rows {
            blocks,
            values,
            next: 0,
        };
        self.initial_state_rows(&mut rows, &mut jac, x);
        for (k, kn) in l.knots.iter().enumerate() {
            let tag = format!("k{k}");
            if let Some(next) = l.knots.get(k + 1) {
                let forces = self.contact_forces(kn, x);
                self.force_sum_rows(&mut rows, &mut jac, x, kn, &forces, &tag);
                self.dynamics_rows(&mut rows, &mut jac, x, k, kn, next, &tag);
                self.ang_mom_rate_rows(&mut rows, &mut jac, x, kn, &forces, &tag);
                for (ct, cf) in kn.contacts.iter().zip(forces.iter()) {
                    self.friction_rows(&mut rows, &mut jac, x, ct, cf.0, &tag);
                    Self::force_bound_rows(&mut rows, &mut jac, ct, cf, &tag);
                }
            }
            // CoM kinematics and height relative to every foot in contact (every knot)
            for ct in &kn.contacts {
                let names = match ct.foot {
                    Foot::Left => ("com_kinematics_left", "com_height_left"),
                    Foot::Right => ("com_kinematics_right", "com_height_right"),
                };
                self.com_contact_rows(&mut rows, &mut jac, x, kn, ct, names, &tag, 0.0);
            }
        }
        self.terminal_viability_rows(&mut rows, &mut jac, x);
        for i in 0..l.steps.len() {
            self.step_rows(&mut rows, &mut jac, x, i);
        }
        self.duration_rows(&mut rows, &mut jac, x);
        rows.next
    }

    /// c, ċ and L at the first knot equal the cycle's initial state.
    fn initial_state_rows(&self, rows: &mut Rows<'_>, jac: &mut Jac<'_>, x: &[f64]) {
        let spec = &self.spec;
        let k0 = &self.layout.knots[0];
        let r = rows.block("initial_state", "k0", Cone::Zero, 9, None);
        let init = [spec.com, spec.com_vel, spec.ang_mom];
        let offs = [k0.com, k0.com_vel, k0.ang_mom];
        for (q, (&o, target)) in offs.iter().zip(init.iter()).enumerate() {
            for a in 0..3 {
                rows.set(r + 3 * q + a, x[o + a] - target[a]);
                jac.put(r + 3 * q + a, o + a, 1.0);
            }
        }
    }

    /// The corners and world corner forces of every contact at knot `kn`.
    fn contact_forces(&self, kn: &Knot, x: &[f64]) -> Vec<ContactForces> {
        kn.contacts
            .iter()
            .map(|ct| {
                let (pts, rot) = self.corners(ct, x);
                let f = ct.force.expect("a contact of an interval knot has forces");
                let fw = [0, 1, 2, 3].map(|i| Self::world_force(&rot, x, f + 3 * i));
                (f, rot, pts, fw)
            })
            .collect()
    }

    /// The ΣF variable of knot `kn` equals Σ R f over its contacts' corners.
    fn force_sum_rows(
        &self,
        rows: &mut Rows<'_>,
        jac: &mut Jac<'_>,
        x: &[f64],
        kn: &Knot,
        forces: &[ContactForces],
        tag: &str,
    ) {
        let sum_var = kn.force_sum.expect("an interval knot has a force sum");
        let sum = v3(x, sum_var);
        let total: Vector3<f64> = forces.iter().flat_map(|cf| cf.3.iter()).sum();
        let r = rows.block("force_sum", tag, Cone::Zero, 3, None);
        for a in 0..3 {
            rows.set(r + a, sum[a] - total[a] / FORCE_SCALE);
            if jac.on() {
                jac.put(r + a, sum_var + a, 1.0);
                for (f, rot, _, _) in forces {
                    for i in 0..4 {
                        for b in 0..3 {
                            jac.put(r + a, f + 3 * i + b, -rot[(a, b)]);
                        }
                    }
                }
            }
        }
    }

    /// Explicit Euler over interval k: c_{k+1} = c_k + h ċ_k; ċ_{k+1} = ċ_k + h (ΣF/m − g);
    /// L_{k+1} = L_k + h L̇_k, with h the phase duration over the knots per phase.
    fn dynamics_rows(
        &self,
        rows: &mut Rows<'_>,
        jac: &mut Jac<'_>,
        x: &[f64],
        k: usize,
        kn: &Knot,
        next: &Knot,
        tag: &str,
    ) {
        let l = &self.layout;
        let dj = l.duration(l.phase_of_interval(k));
        let h = x[dj] / KNOTS_PER_PHASE as f64;
        let sum_var = kn.force_sum.expect("an interval knot has a force sum");
        let rate_var = kn
            .ang_mom_rate
            .expect("an interval knot has an angular momentum rate");
        let acc = v3(x, sum_var) * (FORCE_SCALE / MASS) - Vector3::new(0.0, 0.0, GRAVITY);
        let step = EulerStep { h, duration: dj, x };
        let families = [
            (
                "dynamics_com",
                (next.com, kn.com),
                (kn.com_vel, 1.0),
                v3(x, kn.com_vel),
            ),
            (
                "dynamics_com_vel",
                (next.com_vel, kn.com_vel),
                (sum_var, FORCE_SCALE / MASS),
                acc,
            ),
            (
                "dynamics_ang_mom",
                (next.ang_mom, kn.ang_mom),
                (rate_var, 1.0),
                v3(x, rate_var),
            ),
        ];
        for (name, states, rate, value) in families {
            step.block(rows, jac, name, tag, states, rate, &value);
        }
    }

    /// L̇_k = Σ P_i × F_i − c_k × ΣF over the corners of the contacts at knot `kn`.
    fn ang_mom_rate_rows(
        &self,
        rows: &mut Rows<'_>,
        jac: &mut Jac<'_>,
        x: &[f64],
        kn: &Knot,
        forces: &[ContactForces],
        tag: &str,
    ) {
        let l = &self.layout;
        let c = v3(x, kn.com);
        let sum_var = kn.force_sum.expect("an interval knot has a force sum");
        let rate_var = kn
            .ang_mom_rate
            .expect("an interval knot has an angular momentum rate");
        let rate = v3(x, rate_var);
        let r = rows.block("ang_mom_rate", tag, Cone::Zero, 3, None);
        let sum_w = v3(x, sum_var) * FORCE_SCALE;
        let mut moment = -c.cross(&sum_w);
        for (_, _, pts, fw) in forces {
            for i in 0..4 {
                moment += pts[i].cross(&fw[i]);
            }
        }
        for a in 0..3 {
            rows.set(r + a, rate[a] - moment[a]);
        }
        if !jac.on() {
            return;
        }
        let dc = -skew(&sum_w); // ∂(c × S)/∂c
        let ds = skew(&c) * FORCE_SCALE; // ∂(c × S)/∂S_var
        for a in 0..3 {
            jac.put(r + a, rate_var + a, 1.0);
            for b in 0..3 {
                jac.put(r + a, kn.com + b, dc[(a, b)]);
                jac.put(r + a, sum_var + b, ds[(a, b)]);
            }
        }
        for (ct, (f, rot, pts, fw)) in kn.contacts.iter().zip(forces.iter()) {
            for i in 0..4 {
                let m = -skew(&pts[i]) * rot * FORCE_SCALE;
                for a in 0..3 {
                    for b in 0..3 {
                        jac.put(r + a, f + 3 * i + b, m[(a, b)]);
                    }
                }
            }
            if let FootPos::Landing(j) = ct.pos {
                let m = skew(&fw.iter().sum());
                for a in 0..3 {
                    for b in 0..3 {
                        jac.put(r + a, l.landing(j) + b, m[(a, b)]);
                    }
                }
            }
        }
    }

    /// Friction of each corner force of one contact (first force variable `f`), in the patch
    /// frame: the pyramid |f_t|, |f_b| ≤ μ f_n (outer or inscribed) or the cone ‖(f_t, f_b)‖ ≤ μ f_n.
    fn friction_rows(
        &self,
        rows: &mut Rows<'_>,
        jac: &mut Jac<'_>,
        x: &[f64],
        ct: &Contact,
        f: usize,
        tag: &str,
    ) {
        let foot = ct.foot.name();
        let Some(mu) = self.friction.pyramid_mu(self.mu) else {
            for i in 0..4 {
                let o = f + 3 * i;
                let r = rows.block(
                    &format!("friction_cone_{foot}"),
                    &format!("{tag}c{i}"),
                    Cone::SecondOrder,
                    3,
                    None,
                );
                rows.set(r, self.mu * x[o + 2] * FORCE_SCALE);
                rows.set(r + 1, x[o] * FORCE_SCALE);
                rows.set(r + 2, x[o + 1] * FORCE_SCALE);
                jac.put(r, o + 2, self.mu * FORCE_SCALE);
                jac.put(r + 1, o, FORCE_SCALE);
                jac.put(r + 2, o + 1, FORCE_SCALE);
            }
            return;
        };
        let r = rows.block(
            &format!("friction_{foot}"),
            tag,
            Cone::Nonnegative,
            16,
            self.friction_margin,
        );
        let coef = [(-1.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0)];
        for i in 0..4 {
            let o = f + 3 * i;
            let (ft, fb, fn_) = (x[o], x[o + 1], x[o + 2]);
            let vals = [mu * fn_ - ft, mu * fn_ + ft, mu * fn_ - fb, mu * fn_ + fb];
            for q in 0..4 {
                let row = r + 4 * i + q;
                rows.set(row, vals[q] * FORCE_SCALE);
                if coef[q].0 != 0.0 {
                    jac.put(row, o, coef[q].0 * FORCE_SCALE);
                }
                if coef[q].1 != 0.0 {
                    jac.put(row, o + 1, coef[q].1 * FORCE_SCALE);
                }
                jac.put(row, o + 2, mu * FORCE_SCALE);
            }
        }
    }

    /// |F_a| ≤ FORCE_MAX for every world component of every corner force of one contact.
    fn force_bound_rows(
        rows: &mut Rows<'_>,
        jac: &mut Jac<'_>,
        ct: &Contact,
        (f, rot, _, fw): &ContactForces,
        tag: &str,
    ) {
        let r = rows.block(
            &format!("force_bounds_{}", ct.foot.name()),
            tag,
            Cone::Nonnegative,
            24,
            Some(MARGIN_FORCE),
        );
        for i in 0..4 {
            for a in 0..3 {
                let row = r + 6 * i + 2 * a;
                rows.set(row, FORCE_MAX - fw[i][a]);
                rows.set(row + 1, FORCE_MAX + fw[i][a]);
                for b in 0..3 {
                    let dv = rot[(a, b)] * FORCE_SCALE;
                    jac.put(row, f + 3 * i + b, -dv);
                    jac.put(row + 1, f + 3 * i + b, dv);
                }
            }
        }
    }

    /// LG-RHP's terminal viability: the CoM one interval of the next cycle ahead, c_N + τ ċ_N,
    /// also satisfies the kinematic and height rows of the feet in contact (the next cycle's first
    /// knots are c_N + h ċ_N with h ≤ τ, fixed by the state alone).
    fn terminal_viability_rows(&self, rows: &mut Rows<'_>, jac: &mut Jac<'_>, x: &[f64]) {
        let lo = self.spec.local_objective.as_ref();
        let Some(tau) = lo.and_then(|lo| lo.terminal_viability) else {
            return;
        };
        let l = &self.layout;
        let nk = l.num_knots();
        let kn = &l.knots[nk - 1];
        let tag = format!("k{}", nk - 1);
        for ct in &kn.contacts {
            let names = match ct.foot {
                Foot::Left => ("terminal_kinematics_left", "terminal_height_left"),
                Foot::Right => ("terminal_kinematics_right", "terminal_height_right"),
            };
            self.com_contact_rows(rows, jac, x, kn, ct, names, &tag, tau);
        }
    }

    /// Step i: reachability between the feet (each in the other's frame), the landing foot's
    /// corners inside its patch and its sole on the patch plane.
    fn step_rows(&self, rows: &mut Rows<'_>, jac: &mut Jac<'_>, x: &[f64], i: usize) {
        let l = &self.layout;
        let kin = KinematicModel::talos();
        let st = &l.steps[i];
        let tag = format!("s{i}");
        let pw = l.foot_position(FootPos::Landing(i), x);
        let ps = l.foot_position(st.stance, x);
        let rs = l.patches[st.stance_patch].rotation();
        let rw = l.patches[st.landing_patch].rotation();
        let (w, s) = (st.swing, st.swing.other());
        let r = rows.block(
            "relative_foot",
            &tag,
            Cone::Nonnegative,
            88,
            Some(MARGIN_LENGTH),
        );
        // swing foot in the stance foot's frame, then stance foot in the landed foot's frame
        let dirs = [
            (kin.foot_polytope(w, s), rs, pw - ps, 1.0),
            (kin.foot_polytope(s, w), rw, ps - pw, -1.0),
        ];
        let mut row = r;
        for (poly, rot, rel_w, sign) in dirs.iter() {
            let rel = rot.transpose() * rel_w;
            for (a, b) in poly.a.iter().zip(poly.b.iter()) {
                let av = Vector3::new(a[0], a[1], a[2]);
                rows.set(row, b - av.dot(&rel));
                if jac.on() {
                    let g = rot * av * *sign; // ∂(a·Rᵀ(±(p_w − p_s)))/∂p_w
                    for d in 0..3 {
                        jac.put(row, l.landing(i) + d, -g[d]);
                    }
                    if let FootPos::Landing(j) = st.stance {
                        for d in 0..3 {
                            jac.put(row, l.landing(j) + d, g[d]);
                        }
                    }
                }
                row += 1;
            }
        }
        let patch = &l.patches[st.landing_patch];
        let r = rows.block(
            "landing_on_patch",
            &tag,
            Cone::Nonnegative,
            16,
            Some(MARGIN_LENGTH),
        );
        let offs = patch.foot_corner_offsets();
        let hs = patch.edge_halfspaces();
        for (ci, o) in offs.iter().enumerate() {
            for (e, (a, b)) in hs.iter().enumerate() {
                let row = r + 4 * ci + e;
                rows.set(row, b - a.dot(&(pw + o)));
                for d in 0..3 {
                    jac.put(row, l.landing(i) + d, -a[d]);
                }
            }
        }
        let r = rows.block("landing_plane", &tag, Cone::Zero, 1, None);
        let nrm = patch.normal();
        rows.set(r, nrm.dot(&pw) - patch.plane_offset());
        for d in 0..3 {
            jac.put(r, l.landing(i) + d, nrm[d]);
        }
    }

    /// The level-1 cycle duration Ts3 ≤ 3.3 s and the level-2 total time bound.
    fn duration_rows(&self, rows: &mut Rows<'_>, jac: &mut Jac<'_>, x: &[f64]) {
        let l = &self.layout;
        let r = rows.block(
            "cycle_duration",
            "s0",
            Cone::Nonnegative,
            1,
            Some(MARGIN_TIME),
        );
        let t1: f64 = (0..3).map(|j| x[l.duration(j)]).sum();
        rows.set(r, TS_MAX_LEVEL1 - t1);
        for j in 0..3 {
            jac.put(r, l.duration(j), -1.0);
        }
        if l.num_steps() > 1 {
            let phases2 = 3 * (l.num_steps() - 1);
            let tmax = 2.2 * (phases2 + 1) as f64;
            let r = rows.block(
                "level2_duration",
                "s1",
                Cone::Nonnegative,
                1,
                Some(MARGIN_TIME),
            );
            let t2: f64 = (3..3 + phases2).map(|j| x[l.duration(j)]).sum();
            rows.set(r, tmax - t2);
            for j in 3..3 + phases2 {
                jac.put(r, l.duration(j), -1.0);
            }
        }
    }

    /// Objective terms and (optionally) the gradient.
    pub fn objective(&self, x: &[f64], grad: Option<&mut [f64]>) -> ObjectiveTerms {
        let l = &self.layout;
        let nk = l.num_knots();
        let g = Vector3::new(0.0, 0.0, GRAVITY);
        let mut grad = grad;
        if let Some(gr) = grad.as_deref_mut() {
            gr.fill(0.0);
        }
        let mut t = ObjectiveTerms::default();
        let kpp = KNOTS_PER_PHASE as f64;
        for (k, kn) in l.knots.iter().enumerate().take(nk - 1) {
            let dj = l.duration(l.phase_of_interval(k));
            let h = x[dj] / kpp;
            let sv = kn.force_sum.unwrap_or(0);
            let a = v3(x, sv) * (FORCE_SCALE / MASS) - g;
            let lm = v3(x, kn.ang_mom);
            let q = a.norm_squared() + lm.norm_squared();
            t.running += h * q;
            if let Some(gr) = grad.as_deref_mut() {
                gr[dj] += q / kpp;
                for d in 0..3 {
                    gr[kn.ang_mom + d] += 2.0 * h * lm[d];
                    gr[sv + d] += 2.0 * h * a[d] * FORCE_SCALE / MASS;
                }
            }
        }
        let last = &l.knots[nk - 1];
        match &self.spec.local_objective {
            None => {
                let (gx, gy) = (self.spec.goal[0], self.spec.goal[1]);
                let (ex, ey) = (x[last.com] - gx, x[last.com + 1] - gy);
                t.goal = GOAL_WEIGHT * (ex * ex + ey * ey);
                if let Some(gr) = grad.as_deref_mut() {
                    gr[last.com] += 2.0 * GOAL_WEIGHT * ex;
                    gr[last.com + 1] += 2.0 * GOAL_WEIGHT * ey;
                }
            }
            Some(lo) => {
                let pairs = [
                    (last.com, lo.com),
                    (last.com_vel, lo.com_vel),
                    (last.ang_mom, lo.ang_mom),
                    (l.landing(0), lo.landing),
                ];
                for (o, target) in pairs {
                    for d in 0..3 {
                        let e = x[o + d] - target[d];
                        t.local_objective += LOCAL_OBJECTIVE_WEIGHT * e * e;
                        if let Some(gr) = grad.as_deref_mut() {
                            gr[o + d] += 2.0 * LOCAL_OBJECTIVE_WEIGHT * e;
                        }
                    }
                }
            }
        }
        t
    }

    fn build_elements(&mut self, moment_curvature: bool) {
        let l = &self.layout;
        let nk = l.num_knots();
        let mut elements = Vec::new();
        let mut kinds = Vec::new();
        // rows of each knot's dynamics blocks
        let row_of = |name: &str, tag: &str| {
            self.blocks
                .iter()
                .find(|b| b.name == name && b.tag == tag)
                .map(|b| b.start)
        };
        for (k, kn) in l.knots.iter().enumerate().take(nk - 1) {
            let tag = format!("k{k}");
            let Some(rows) = row_of("dynamics_com", &tag) else {
                continue;
            };
            let rate_row = row_of("ang_mom_rate", &tag).unwrap_or(0);
            let dj = l.duration(l.phase_of_interval(k));
            let rate = kn.ang_mom_rate.unwrap_or(0);
            let sv = kn.force_sum.unwrap_or(0);
            // local coordinates: d, ċ, A = ΣF/m, L̇, L
            let mut vars = vec![dj];
            vars.extend(kn.com_vel..kn.com_vel + 3);
            vars.extend(sv..sv + 3);
            vars.extend(rate..rate + 3);
            vars.extend(kn.ang_mom..kn.ang_mom + 3);
            let mut m = DMatrix::identity(13, 13);
            for d in 0..3 {
                m[(4 + d, 4 + d)] = FORCE_SCALE / MASS;
            }
            // durations usually sit on a bound: let them take the clipped curvature
            let mut scale = vec![1.0; 13];
            scale[0] = DURATION_CLIP_SCALE;
            elements.push(HessianElement {
                vars,
                map: Some(m),
                psd: !moment_curvature,
                clip_scale: Some(scale),
            });
            kinds.push(ElementKind::Interval { k, rows });
            if !moment_curvature {
                continue;
            }
            // (c, S) of the rate definition
            let mut cvars: Vec<usize> = (kn.com..kn.com + 3).collect();
            cvars.extend(sv..sv + 3);
            let mut cm = DMatrix::identity(6, 6);
            for d in 3..6 {
                cm[(d, d)] = FORCE_SCALE;
            }
            elements.push(HessianElement {
                vars: cvars,
                map: Some(cm),
                psd: false,
                clip_scale: None,
            });
            kinds.push(ElementKind::ComForce { rate_row });
            // (p, S_contact) for contacts standing on a landing variable
            for ct in &kn.contacts {
                if let (FootPos::Landing(j), Some(f)) = (ct.pos, ct.force) {
                    let rot = l.patch(ct).rotation();
                    let mut pv: Vec<usize> = (l.landing(j)..l.landing(j) + 3).collect();
                    pv.extend(f..f + 12);
                    let mut pm = DMatrix::zeros(6, 15);
                    for d in 0..3 {
                        pm[(d, d)] = 1.0;
                    }
                    for i in 0..4 {
                        for a in 0..3 {
                            for b in 0..3 {
                                pm[(3 + a, 3 + 3 * i + b)] = rot[(a, b)] * FORCE_SCALE;
                            }
                        }
                    }
                    elements.push(HessianElement {
                        vars: pv,
                        map: Some(pm),
                        psd: false,
                        clip_scale: None,
                    });
                    kinds.push(ElementKind::FootForce { rate_row });
                }
            }
        }
        let last = &l.knots[nk - 1];
        match &self.spec.local_objective {
            None => {
                elements.push(HessianElement {
                    vars: vec![last.com, last.com + 1],
                    map: None,
                    psd: true,
                    clip_scale: None,
                });
                kinds.push(ElementKind::Constant(2.0 * GOAL_WEIGHT));
            }
            Some(_) => {
                let mut vars: Vec<usize> = Vec::new();
                for o in [last.com, last.com_vel, last.ang_mom, l.landing(0)] {
                    vars.extend(o..o + 3);
                }
                elements.push(HessianElement {
                    vars,
                    map: None,
                    psd: true,
                    clip_scale: None,
                });
                kinds.push(ElementKind::Constant(2.0 * LOCAL_OBJECTIVE_WEIGHT));
            }
        }
        self.elements = elements;
        self.kinds = kinds;
    }

    /// Sum of the world-frame corner forces at knot k and their moment about the CoM there.
    pub fn knot_wrench(&self, k: usize, x: &[f64]) -> (Vector3<f64>, Vector3<f64>) {
        let kn = &self.layout.knots[k];
        let c = v3(x, kn.com);
        let mut total = Vector3::zeros();
        let mut moment = Vector3::zeros();
        for ct in &kn.contacts {
            let Some(f) = ct.force else { continue };
            let (pts, rot) = self.corners(ct, x);
            for (i, pt) in pts.iter().enumerate() {
                let fw = Self::world_force(&rot, x, f + 3 * i);
                total += fw;
                moment += (pt - c).cross(&fw);
            }
        }
        (total, moment)
    }

    /// Re-integrates the dynamics from the given initial state with the forces, durations and
    /// landings of x, and sets every ΣF and L̇ to the sum and moment of the forces: all
    /// equality rows then hold exactly (inequalities on the states may move slightly).
    pub fn rollout(&self, x: &mut [f64]) {
        let l = &self.layout;
        let nk = l.num_knots();
        let g = Vector3::new(0.0, 0.0, GRAVITY);
        let k0 = &l.knots[0];
        for a in 0..3 {
            x[k0.com + a] = self.spec.com[a];
            x[k0.com_vel + a] = self.spec.com_vel[a];
            x[k0.ang_mom + a] = self.spec.ang_mom[a];
        }
        for k in 0..nk - 1 {
            let kn = &l.knots[k];
            let nx = &l.knots[k + 1];
            let c = v3(x, kn.com);
            let v = v3(x, kn.com_vel);
            let lm = v3(x, kn.ang_mom);
            let (total, moment) = self.knot_wrench(k, x);
            let h = x[l.duration(l.phase_of_interval(k))] / KNOTS_PER_PHASE as f64;
            if let Some(sv) = kn.force_sum {
                for a in 0..3 {
                    x[sv + a] = total[a] / FORCE_SCALE;
                }
            }
            if let Some(rv) = kn.ang_mom_rate {
                for a in 0..3 {
                    x[rv + a] = moment[a];
                }
            }
            let acc = total / MASS - g;
            for a in 0..3 {
                x[nx.com + a] = c[a] + h * v[a];
                x[nx.com_vel + a] = v[a] + h * acc[a];
                x[nx.ang_mom + a] = lm[a] + h * moment[a];
            }
        }
    }

    /// Human name of a row block family at a row, e.g. `com_kinematics_left@k12[3]`.
    pub fn row_label(&self, row: usize) -> String {
        match self
            .blocks
            .iter()
            .find(|b| row >= b.start && row < b.start + b.len)
        {
            Some(b) if b.len == 1 => format!("{}@{}", b.name, b.tag),
            Some(b) => format!("{}@{}[{}]", b.name, b.tag, row - b.start),
            None => format!("row {row}"),
        }
    }
}

impl Nlp for CycleNlp {
    fn num_vars(&self) -> usize {
        self.layout.num_vars
    }
    fn num_rows(&self) -> usize {
        self.num_rows
    }
    fn blocks(&self) -> &[ConeBlock] {
        &self.blocks
    }
    fn bounds(&self) -> (&[f64], &[f64]) {
        (&self.lo, &self.hi)
    }
    fn jacobian_structure(&self) -> &[(usize, usize)] {
        &self.jac
    }
    fn hessian_elements(&self) -> &[HessianElement] {
        &self.elements
    }
    fn evaluate(&self, x: &[f64], jacobian: bool, out: &mut Evaluation) {
        let t = self.objective(x, Some(&mut out.gradient));
        out.objective = t.total();
        let jac = if jacobian {
            Jac::Fill(&mut out.jacobian, 0)
        } else {
            Jac::Skip
        };
        self.assemble(x, None, Some(&mut out.rows), jac);
    }
    fn objective_and_rows(&self, x: &[f64], out: &mut Evaluation) {
        out.objective = self.objective(x, None).total();
        self.assemble(x, None, Some(&mut out.rows), Jac::Skip);
    }
    fn hessian_blocks(&self, x: &[f64], z: &[f64], out: &mut [DMatrix<f64>]) {
        let l = &self.layout;
        let g = Vector3::new(0.0, 0.0, GRAVITY);
        let kpp = KNOTS_PER_PHASE as f64;
        for ((kind, el), b) in self.kinds.iter().zip(&self.elements).zip(out.iter_mut()) {
            match kind {
                ElementKind::Interval { k, rows } => {
                    let kn = &l.knots[*k];
                    let d = x[el.vars[0]];
                    let acc = v3(x, el.vars[4]) * (FORCE_SCALE / MASS);
                    let a = acc - g;
                    let lm = v3(x, kn.ang_mom);
                    // rows: com (3), com_vel (3), ang_mom (3), in this order
                    let (zc, zv, zl) = (v3(z, *rows), v3(z, rows + 3), v3(z, rows + 6));
                    for i in 0..3 {
                        b[(4 + i, 4 + i)] = d / 4.0; // ∂²(h‖a‖²)/∂A²
                        b[(10 + i, 10 + i)] = d / 4.0; // ∂²(h‖L‖²)/∂L²
                        let dv = zc[i] / kpp;
                        let da = a[i] / 4.0 + zv[i] / kpp;
                        let dr = zl[i] / kpp;
                        let dl = lm[i] / 4.0;
                        if self.exact_hessian {
                            for (col, val) in [(1 + i, dv), (4 + i, da), (7 + i, dr), (10 + i, dl)]
                            {
                                b[(0, col)] = val;
                                b[(col, 0)] = val;
                            }
                        }
                    }
                }
                ElementKind::ComForce { rate_row } => {
                    // −z·(c × S): cross block +[z]×
                    let zr = v3(z, *rate_row);
                    let s = skew(&zr);
                    for a in 0..3 {
                        for c in 0..3 {
                            b[(a, 3 + c)] = s[(a, c)];
                            b[(3 + c, a)] = s[(a, c)];
                        }
                    }
                }
                ElementKind::FootForce { rate_row } => {
                    // +z·(p × S_c): cross block −[z]×
                    let zr = v3(z, *rate_row);
                    let s = -skew(&zr);
                    for a in 0..3 {
                        for c in 0..3 {
                            b[(a, 3 + c)] = s[(a, c)];
                            b[(3 + c, a)] = s[(a, c)];
                        }
                    }
                }
                ElementKind::Constant(w) => {
                    b.fill_with_identity();
                    *b *= *w;
                }
            }
        }
    }
    fn variable_label(&self, j: usize) -> String {
        self.layout.label(j)
    }
    fn proximal_weight(&self, j: usize) -> f64 {
        self.prox[j]
    }
    fn correct(&self, x: &mut [f64]) -> bool {
        self.rollout(x);
        true
    }
}
