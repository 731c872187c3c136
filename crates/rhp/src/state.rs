//! The robot's situation at the start of a cycle and the cycle problem it poses.

use lgrhp_ocp::io::{CycleProblemJson, FeetJson, PlanJson, StateJson};
use lgrhp_terrain::file::Terrain;
use lgrhp_terrain::Patch;

fn patch_json(p: &Patch) -> Vec<Vec<f64>> {
    p.vertices_array().iter().map(|v| v.to_vec()).collect()
}

/// Where the robot stands at the start of cycle `cycle`.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotState {
    /// Index of the cycle about to be planned (= the contact patch its first step lands on).
    pub cycle: usize,
    pub state: StateJson,
    pub feet: FeetJson,
    pub left_patch: Patch,
    pub right_patch: Patch,
    pub swing_left: bool,
}

impl RobotState {
    /// The terrain's start: feet on the start patches, its initial CoM state and first swing foot.
    pub fn initial(t: &Terrain) -> Self {
        let v = |x: &nalgebra::Vector3<f64>| [x.x, x.y, x.z];
        RobotState {
            cycle: 0,
            state: StateJson {
                com: v(&t.com),
                com_vel: v(&t.com_vel),
                ang_mom: v(&t.ang_mom),
            },
            feet: FeetJson {
                left: v(&t.foot_left),
                right: v(&t.foot_right),
            },
            left_patch: t.left_start.clone(),
            right_patch: t.right_start.clone(),
            swing_left: t.first_swing_left,
        }
    }

    /// The swing foot's name in the problem format.
    pub fn swing(&self) -> &'static str {
        if self.swing_left {
            "left"
        } else {
            "right"
        }
    }

    /// The problem of this cycle with an `n`-step horizon (contact patches `cycle … cycle+n−1`),
    /// the terrain's goal, no local objective and no warm start. `None` if the terrain is too short.
    pub fn problem(&self, t: &Terrain, n: usize) -> Option<CycleProblemJson> {
        let horizon = t.patches.get(self.cycle..self.cycle + n)?;
        Some(CycleProblemJson {
            left_patch: patch_json(&self.left_patch),
            right_patch: patch_json(&self.right_patch),
            horizon: horizon.iter().map(patch_json).collect(),
            state: self.state.clone(),
            feet: self.feet.clone(),
            swing: self.swing().to_string(),
            goal: Some(t.goal),
            local_objective: None,
            warm_start: None,
        })
    }

    /// Executes the first step of this cycle's plan: the next state is knot 24, the swing foot
    /// stands on its first landing point (contact patch `cycle`), the other foot swings next.
    pub fn advance(&self, t: &Terrain, plan: &PlanJson) -> Self {
        let k = &plan.knots[24];
        let mut next = self.clone();
        next.state = StateJson {
            com: k.com,
            com_vel: k.com_vel,
            ang_mom: k.ang_mom,
        };
        if self.swing_left {
            next.feet.left = plan.landings[0];
            next.left_patch = t.patches[self.cycle].clone();
        } else {
            next.feet.right = plan.landings[0];
            next.right_patch = t.patches[self.cycle].clone();
        }
        next.swing_left = !self.swing_left;
        next.cycle += 1;
        next
    }
}

/// Motion duration (s) of the first step of a plan: its three phase durations.
pub fn step_duration(plan: &PlanJson) -> f64 {
    plan.durations.iter().take(3).sum()
}
