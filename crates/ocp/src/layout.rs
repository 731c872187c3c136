//! The packed variable vector and the contact schedule: typed views, nobody computes offsets
//! by hand.
//!
//! Order (knot-major, so the QP is banded before any reordering): for each knot k < K−1
//! `[c, ċ, L, L̇, ΣF, forces of the contacts active at k]`, then `[c, ċ, L]` of the last knot, then
//! the 3n phase durations, then the n landing points. Forces are stored per corner in the frame
//! of the patch the foot stands on, `(f·t_x, f·t_y, f·n) / FORCE_SCALE`.

use lgrhp_terrain::{Patch, Vector3};

use crate::robot::{Foot, KNOTS_PER_PHASE};
use crate::spec::CycleSpec;

/// Force variables are in units of this many newtons (keeps the QP well scaled).
pub const FORCE_SCALE: f64 = 100.0;

/// Where a foot is: a given point, or the landing variable of a step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FootPos {
    Fixed(Vector3<f64>),
    Landing(usize),
}

/// One foot in contact at a knot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact {
    pub foot: Foot,
    pub pos: FootPos,
    /// Index into [`Layout::patches`].
    pub patch: usize,
    /// First of its 12 force variables (4 corners × 3), if the knot carries forces.
    pub force: Option<usize>,
}

#[derive(Clone, Debug)]
pub struct Knot {
    pub step: usize,
    /// 0 pre-swing double support, 1 swing, 2 landing double support.
    pub phase: usize,
    pub com: usize,
    pub com_vel: usize,
    pub ang_mom: usize,
    pub ang_mom_rate: Option<usize>,
    /// Σ of the world-frame corner forces at k, in units of FORCE_SCALE (knots with forces).
    pub force_sum: Option<usize>,
    /// Active contacts, left before right.
    pub contacts: Vec<Contact>,
}

/// One step: who swings, from where, to which patch.
#[derive(Clone, Debug)]
pub struct Step {
    pub swing: Foot,
    pub stance: FootPos,
    pub stance_patch: usize,
    pub landing_patch: usize,
}

#[derive(Clone, Debug)]
pub struct Layout {
    pub knots: Vec<Knot>,
    pub steps: Vec<Step>,
    /// 0: left initial patch, 1: right initial patch, 2 + i: landing patch of step i.
    pub patches: Vec<Patch>,
    durations: usize,
    landings: usize,
    pub num_vars: usize,
}

impl Layout {
    pub fn new(spec: &CycleSpec) -> Self {
        let n = spec.steps();
        let nk = spec.knots();
        let mut patches = vec![spec.left_patch.clone(), spec.right_patch.clone()];
        patches.extend(spec.horizon.iter().cloned());
        // where each foot is at the start of each step
        let mut cur: [(FootPos, usize); 2] = [
            (FootPos::Fixed(spec.left_foot), 0),
            (FootPos::Fixed(spec.right_foot), 1),
        ];
        let idx = |f: Foot| match f {
            Foot::Left => 0,
            Foot::Right => 1,
        };
        let mut steps = Vec::with_capacity(n);
        // per knot: step, phase, feet in contact (foot, position, patch)
        type KnotContacts = (usize, usize, Vec<(Foot, FootPos, usize)>);
        let mut schedule: Vec<KnotContacts> = Vec::new();
        for i in 0..n {
            let w = spec.swing_of_step(i);
            let s = w.other();
            let (spos, spatch) = cur[idx(s)];
            steps.push(Step {
                swing: w,
                stance: spos,
                stance_patch: spatch,
                landing_patch: 2 + i,
            });
            let before = cur;
            let mut after = cur;
            after[idx(w)] = (FootPos::Landing(i), 2 + i);
            for kk in 0..3 * KNOTS_PER_PHASE {
                let phase = kk / KNOTS_PER_PHASE;
                let feet = match phase {
                    0 => vec![
                        (Foot::Left, before[0].0, before[0].1),
                        (Foot::Right, before[1].0, before[1].1),
                    ],
                    1 => vec![(s, before[idx(s)].0, before[idx(s)].1)],
                    _ => vec![
                        (Foot::Left, after[0].0, after[0].1),
                        (Foot::Right, after[1].0, after[1].1),
                    ],
                };
                schedule.push((i, phase, feet));
            }
            cur = after;
        }
        // the last knot belongs to the last phase
        let last = schedule.last().cloned().unwrap_or((0, 2, Vec::new()));
        schedule.push(last);

        let mut next = 0;
        let mut knots = Vec::with_capacity(nk);
        for (k, (step, phase, feet)) in schedule.into_iter().enumerate() {
            let com = next;
            let com_vel = next + 3;
            let ang_mom = next + 6;
            next += 9;
            let with_forces = k + 1 < nk;
            let (ang_mom_rate, force_sum) = if with_forces {
                next += 6;
                (Some(next - 6), Some(next - 3))
            } else {
                (None, None)
            };
            let contacts = feet
                .into_iter()
                .map(|(foot, pos, patch)| {
                    let force = if with_forces {
                        next += 12;
                        Some(next - 12)
                    } else {
                        None
                    };
                    Contact {
                        foot,
                        pos,
                        patch,
                        force,
                    }
                })
                .collect();
            knots.push(Knot {
                step,
                phase,
                com,
                com_vel,
                ang_mom,
                ang_mom_rate,
                force_sum,
                contacts,
            });
        }
        let durations = next;
        next += 3 * n;
        let landings = next;
        next += 3 * n;
        Layout {
            knots,
            steps,
            patches,
            durations,
            landings,
            num_vars: next,
        }
    }

    pub fn num_knots(&self) -> usize {
        self.knots.len()
    }

    pub fn num_steps(&self) -> usize {
        self.steps.len()
    }

    /// Variable of phase j's duration (j = 3·step + phase).
    pub fn duration(&self, j: usize) -> usize {
        self.durations + j
    }

    /// Phase index (0 … 3n−1) of the interval that starts at knot k.
    pub fn phase_of_interval(&self, k: usize) -> usize {
        k / KNOTS_PER_PHASE
    }

    /// First of the 3 variables of step i's landing point.
    pub fn landing(&self, i: usize) -> usize {
        self.landings + 3 * i
    }

    /// First variable of corner `corner` of a contact's forces.
    pub fn corner(contact: &Contact, corner: usize) -> Option<usize> {
        contact.force.map(|f| f + 3 * corner)
    }

    pub fn patch(&self, contact: &Contact) -> &Patch {
        &self.patches[contact.patch]
    }

    /// Position of a foot at x.
    pub fn foot_position(&self, pos: FootPos, x: &[f64]) -> Vector3<f64> {
        match pos {
            FootPos::Fixed(p) => p,
            FootPos::Landing(i) => {
                let o = self.landing(i);
                Vector3::new(x[o], x[o + 1], x[o + 2])
            }
        }
    }

    /// Human name of variable j.
    pub fn label(&self, j: usize) -> String {
        if j >= self.landings {
            let i = (j - self.landings) / 3;
            return format!("landing[{i}].{}", ["x", "y", "z"][(j - self.landings) % 3]);
        }
        if j >= self.durations {
            return format!("duration[{}]", j - self.durations);
        }
        for (k, kn) in self.knots.iter().enumerate() {
            let xyz = |o: usize| ["x", "y", "z"][(j - o) % 3];
            if j >= kn.com && j < kn.com + 3 {
                return format!("com.{}@k{k}", xyz(kn.com));
            }
            if j >= kn.com_vel && j < kn.com_vel + 3 {
                return format!("com_vel.{}@k{k}", xyz(kn.com_vel));
            }
            if j >= kn.ang_mom && j < kn.ang_mom + 3 {
                return format!("ang_mom.{}@k{k}", xyz(kn.ang_mom));
            }
            if let Some(r) = kn.ang_mom_rate {
                if j >= r && j < r + 3 {
                    return format!("ang_mom_rate.{}@k{k}", xyz(r));
                }
            }
            if let Some(r) = kn.force_sum {
                if j >= r && j < r + 3 {
                    return format!("force_sum.{}@k{k}", xyz(r));
                }
            }
            for c in &kn.contacts {
                if let Some(f) = c.force {
                    if j >= f && j < f + 12 {
                        let corner = ["fl", "fr", "rl", "rr"][(j - f) / 3];
                        let comp = ["tx", "ty", "n"][(j - f) % 3];
                        return format!("force_{}_{corner}.{comp}@k{k}", c.foot.name());
                    }
                }
            }
        }
        format!("x[{j}]")
    }
}
