//! Warm starts for consecutive cycles: a previous plan moved to where the robot is now.
//!
//! - [`translate_plan`]: the plan of the cycle two before (same swing foot, the authors' choice,
//!   formulation §1.8) translated by how far the robot has moved since; works for any horizon.
//! - [`shift_plan`]: the previous cycle's plan with its executed step dropped and the last step
//!   repeated from the step before it (the same foot swings), for horizons of 2 steps or more.
//! - [`guide_plan`]: for LG-RHP, a 1-step plan bent so that it starts at the current state and
//!   ends at the local objective, with the predicted landing point and phase durations.

use crate::io::{KnotJson, LocalObjectiveJson, PlanJson, StateJson, Vec3};

fn add(a: Vec3, t: Vec3) -> Vec3 {
    [a[0] + t[0], a[1] + t[1], a[2] + t[2]]
}

/// Every position of the plan (CoM, landings) moved by `t`; velocities, momenta, forces and
/// durations unchanged.
pub fn translate_plan(plan: &PlanJson, t: Vec3) -> PlanJson {
    PlanJson {
        durations: plan.durations.clone(),
        landings: plan.landings.iter().map(|p| add(*p, t)).collect(),
        knots: plan
            .knots
            .iter()
            .map(|k| KnotJson {
                com: add(k.com, t),
                ..k.clone()
            })
            .collect(),
    }
}

/// A 1-step plan (e.g. the translated plan of cycle r−2) bent towards what LG-RHP's cycle asks
/// for: CoM, CoM velocity and angular momentum of every knot are moved by a blend of two
/// offsets, `(1 − s)·(start − knot 0) + s·(objective − knot 24)`, with `s` the knot's share of
/// the plan's own step time (0 at knot 0, 1 at knot 24), so that the plan starts at `start` and
/// ends at the local objective's state; the landing point and the phase durations become the
/// objective's. Forces are kept. `None` unless the plan has exactly one step (25 knots, 3
/// durations, 1 landing) with positive durations.
pub fn guide_plan(plan: &PlanJson, start: &StateJson, lo: &LocalObjectiveJson) -> Option<PlanJson> {
    if plan.knots.len() != 25 || plan.durations.len() != 3 || plan.landings.len() != 1 {
        return None;
    }
    let d = &plan.durations;
    if d.iter().any(|&v| !(v.is_finite() && v > 0.0)) {
        return None;
    }
    let total: f64 = d.iter().sum();
    let (first, last) = (&plan.knots[0], &plan.knots[24]);
    let diff = |a: Vec3, b: Vec3| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let offsets = |a: Vec3, b: Vec3, x: Vec3, y: Vec3| (diff(a, x), diff(b, y));
    let (com0, com1) = offsets(start.com, lo.com, first.com, last.com);
    let (vel0, vel1) = offsets(start.com_vel, lo.com_vel, first.com_vel, last.com_vel);
    let (am0, am1) = offsets(start.ang_mom, lo.ang_mom, first.ang_mom, last.ang_mom);
    let blend = |v: Vec3, o0: Vec3, o1: Vec3, s: f64| {
        [
            v[0] + (1.0 - s) * o0[0] + s * o1[0],
            v[1] + (1.0 - s) * o0[1] + s * o1[1],
            v[2] + (1.0 - s) * o0[2] + s * o1[2],
        ]
    };
    let knots = plan
        .knots
        .iter()
        .enumerate()
        .map(|(k, knot)| {
            // time at knot k: whole phases before it, then its share of its own phase (8 knots)
            let phase = (k / 8).min(2);
            let t: f64 = d[..phase].iter().sum::<f64>() + (k - 8 * phase) as f64 / 8.0 * d[phase];
            let s = (t / total).clamp(0.0, 1.0);
            KnotJson {
                com: blend(knot.com, com0, com1, s),
                com_vel: blend(knot.com_vel, vel0, vel1, s),
                ang_mom: blend(knot.ang_mom, am0, am1, s),
                forces: knot.forces.clone(),
            }
        })
        .collect();
    Some(PlanJson {
        durations: lo.durations.to_vec(),
        landings: vec![lo.landing],
        knots,
    })
}

/// The number of steps of a plan whose knots (24 per step, plus the first) and durations (3 per
/// step) match its landings; `None` for one whose counts do not.
fn steps(plan: &PlanJson) -> Option<usize> {
    let n = plan.landings.len();
    (plan.knots.len() == 24 * n + 1 && plan.durations.len() == 3 * n).then_some(n)
}

/// Plan `a` followed by plan `b`, which starts where `a` ends (its first knot replaces `a`'s
/// last): the warm start of a horizon that spans both. `None` unless both are whole plans.
pub fn concat_plans(a: &PlanJson, b: &PlanJson) -> Option<PlanJson> {
    if !matches!(steps(a), Some(1..)) || !matches!(steps(b), Some(1..)) {
        return None;
    }
    let mut knots = a.knots[..a.knots.len() - 1].to_vec();
    knots.extend_from_slice(&b.knots);
    Some(PlanJson {
        durations: a.durations.iter().chain(&b.durations).copied().collect(),
        landings: a.landings.iter().chain(&b.landings).copied().collect(),
        knots,
    })
}

/// The first `k` steps of a plan (all of it if it has no more): how a plan of a longer horizon
/// (a rescue's) serves as the warm start of a `k`-step problem later.
pub fn first_steps(plan: &PlanJson, k: usize) -> PlanJson {
    if steps(plan).is_none_or(|n| k >= n) {
        return plan.clone();
    }
    PlanJson {
        durations: plan.durations[..3 * k].to_vec(),
        landings: plan.landings[..k].to_vec(),
        knots: plan.knots[..=24 * k].to_vec(),
    }
}

/// Step `i` of a plan alone (from its knot 24 i to 24 (i + 1)), as a 1-step plan: how a
/// rescue's second step guides the cycle after it. `None` if the plan has no step `i` or its
/// knot count does not match its landings.
pub fn step_of(plan: &PlanJson, i: usize) -> Option<PlanJson> {
    if steps(plan).is_none_or(|n| i >= n) {
        return None;
    }
    Some(PlanJson {
        durations: plan.durations[3 * i..3 * i + 3].to_vec(),
        landings: vec![plan.landings[i]],
        knots: plan.knots[24 * i..=24 * (i + 1)].to_vec(),
    })
}

/// The previous plan advanced by one step. `None` for a 1-step plan (nothing would be left)
/// or a plan whose knot count does not match its landings.
pub fn shift_plan(plan: &PlanJson) -> Option<PlanJson> {
    let n = steps(plan).filter(|&n| n >= 2)?;
    // the new last step repeats old step n−2 (same swing foot), moved by two steps' progress
    let progress = |a: usize, b: usize| -> Vec3 {
        let (ka, kb) = (&plan.knots[24 * a], &plan.knots[24 * b]);
        [
            kb.com[0] - ka.com[0],
            kb.com[1] - ka.com[1],
            kb.com[2] - ka.com[2],
        ]
    };
    let two = progress(n - 2, n);
    let mut knots: Vec<KnotJson> = plan.knots[24..].to_vec();
    knots.pop(); // the old last knot is replaced by the repeated step's end
    for k in &plan.knots[24 * (n - 2)..=24 * (n - 1)] {
        knots.push(KnotJson {
            com: add(k.com, two),
            ..k.clone()
        });
    }
    let mut durations: Vec<f64> = plan.durations[3..].to_vec();
    durations.extend_from_slice(&plan.durations[3 * (n - 2)..3 * (n - 1)]);
    let mut landings: Vec<Vec3> = plan.landings[1..].to_vec();
    let l = &plan.landings;
    let stride = if n >= 3 {
        [l[n - 1][0] - l[n - 3][0], 0.0, 0.0]
    } else {
        [2.0 * (l[1][0] - l[0][0]).abs(), 0.0, 0.0]
    };
    landings.push(add(l[n - 2], stride));
    Some(PlanJson {
        durations,
        landings,
        knots,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::ForcesJson;

    fn plan(n: usize) -> PlanJson {
        let knots = (0..=24 * n)
            .map(|k| KnotJson {
                com: [0.01 * k as f64, 0.0, 0.75],
                com_vel: [0.1, 0.0, 0.0],
                ang_mom: [0.0; 3],
                forces: ForcesJson {
                    left: vec![[0.0, 0.0, k as f64]; 4],
                    right: vec![[0.0; 3]; 4],
                },
            })
            .collect();
        PlanJson {
            durations: (0..3 * n).map(|j| 0.1 * (j + 1) as f64).collect(),
            landings: (0..n).map(|i| [0.3 * (i + 1) as f64, 0.1, 0.0]).collect(),
            knots,
        }
    }

    #[test]
    fn translation_moves_positions_only() {
        let p = plan(2);
        let t = translate_plan(&p, [0.5, -0.1, 0.02]);
        assert_eq!(t.knots.len(), p.knots.len());
        assert!((t.knots[3].com[0] - p.knots[3].com[0] - 0.5).abs() < 1e-12);
        assert!((t.landings[1][1] - p.landings[1][1] + 0.1).abs() < 1e-12);
        assert_eq!(t.knots[3].com_vel, p.knots[3].com_vel);
        assert_eq!(t.knots[3].forces, p.knots[3].forces);
        assert_eq!(t.durations, p.durations);
    }

    #[test]
    fn a_guided_plan_starts_at_the_state_and_ends_at_the_objective() {
        let p = plan(1);
        let start = StateJson {
            com: [0.02, 0.01, 0.76],
            com_vel: [0.15, 0.0, 0.0],
            ang_mom: [0.0, 0.1, 0.0],
        };
        let lo = LocalObjectiveJson {
            com: [0.5, 0.05, 0.8],
            com_vel: [0.3, -0.1, 0.05],
            ang_mom: [0.0, -0.2, 0.0],
            landing: [0.6, 0.2, 0.05],
            durations: [0.3, 0.8, 0.2],
            slack: None,
            phase_limits: None,
            terminal_viability: None,
        };
        let g = guide_plan(&p, &start, &lo).unwrap();
        let close = |a: Vec3, b: Vec3| (0..3).all(|i| (a[i] - b[i]).abs() < 1e-12);
        assert!(close(g.knots[0].com, start.com) && close(g.knots[0].com_vel, start.com_vel));
        assert!(close(g.knots[0].ang_mom, start.ang_mom));
        assert!(close(g.knots[24].com, lo.com) && close(g.knots[24].com_vel, lo.com_vel));
        assert!(close(g.knots[24].ang_mom, lo.ang_mom));
        assert_eq!(g.durations, lo.durations.to_vec());
        assert_eq!(g.landings, vec![lo.landing]);
        assert_eq!(g.knots[7].forces, p.knots[7].forces);
        // knot 12 lies halfway through the plan's own time (0.1 + 0.2·4/8 of 0.6 s): the blend
        // there is (1 − s)·offset₀ + s·offset₁ with s = 0.2 / 0.6
        let s = 0.2 / 0.6;
        let expect = p.knots[12].com[0]
            + (1.0 - s) * (start.com[0] - p.knots[0].com[0])
            + s * (lo.com[0] - p.knots[24].com[0]);
        assert!((g.knots[12].com[0] - expect).abs() < 1e-12);
        assert!(guide_plan(&plan(2), &start, &lo).is_none());
    }

    #[test]
    fn shift_keeps_sizes_and_drops_the_executed_step() {
        for n in 2..=4 {
            let p = plan(n);
            let s = shift_plan(&p).unwrap();
            assert_eq!(s.knots.len(), 24 * n + 1);
            assert_eq!(s.durations.len(), 3 * n);
            assert_eq!(s.landings.len(), n);
            // new knot 0 is old knot 24; new landing 0 is old landing 1
            assert_eq!(s.knots[0].com, p.knots[24].com);
            assert_eq!(s.landings[0], p.landings[1]);
            assert_eq!(&s.durations[..3 * (n - 1)], &p.durations[3..]);
            // the repeated step carries old step n−2's forces
            assert_eq!(
                s.knots[24 * (n - 1) + 5].forces,
                p.knots[24 * (n - 2) + 5].forces
            );
            // and lies ahead of the old horizon's end
            assert!(s.knots[24 * n].com[0] > p.knots[24 * n].com[0]);
        }
        assert!(shift_plan(&plan(1)).is_none());
    }
}
