//! Warm starts for consecutive cycles: a previous plan moved to where the robot is now.
//!
//! - [`translate_plan`]: the plan of the cycle two before (same swing foot, the authors' choice,
//!   formulation §1.8) translated by how far the robot has moved since; works for any horizon.
//! - [`shift_plan`]: the previous cycle's plan with its executed step dropped and the last step
//!   repeated from the step before it (the same foot swings), for horizons of 2 steps or more.

use crate::io::{KnotJson, PlanJson, Vec3};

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

/// The previous plan advanced by one step. `None` for a 1-step plan (nothing would be left)
/// or a plan whose knot count does not match its landings.
pub fn shift_plan(plan: &PlanJson) -> Option<PlanJson> {
    let n = plan.landings.len();
    if n < 2 || plan.knots.len() != 24 * n + 1 || plan.durations.len() != 3 * n {
        return None;
    }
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
