//! Developer tool: roll out the long-horizon planner (cold starts) on a generated moderate
//! terrain and write every cycle problem (and result) to a folder, to study the solver.
//!
//!     cargo run --release -p lgrhp-ocp --example rollout -- SEED CYCLES LOOKAHEAD OUT_DIR

use lgrhp_ocp::io::*;
use lgrhp_ocp::{solve_problem, SolveOptions};
use lgrhp_terrain::Patch;

fn verts(p: &Patch) -> Vec<Vec<f64>> {
    p.vertices_array().iter().map(|v| v.to_vec()).collect()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let seed: u64 = args.first().and_then(|v| v.parse().ok()).unwrap_or(0);
    let cycles: usize = args.get(1).and_then(|v| v.parse().ok()).unwrap_or(6);
    let n: usize = args.get(2).and_then(|v| v.parse().ok()).unwrap_or(4);
    let out = args
        .get(3)
        .cloned()
        .unwrap_or_else(|| "/tmp/rollout".into());
    std::fs::create_dir_all(&out).expect("output folder");
    let terrain = lgrhp_terrain::generate::moderate(seed, cycles + n + 2);
    let mut left_patch = terrain.left_start.clone();
    let mut right_patch = terrain.right_start.clone();
    let mut feet = FeetJson {
        left: [0.0, 0.1, 0.0],
        right: [0.0, -0.1, 0.0],
    };
    let mut state = StateJson {
        com: [0.0, 0.0, 0.75],
        com_vel: [0.0; 3],
        ang_mom: [0.0; 3],
    };
    let mut swing = "left".to_string();
    let opts = SolveOptions::default();
    for r in 0..cycles {
        let problem = CycleProblemJson {
            left_patch: verts(&left_patch),
            right_patch: verts(&right_patch),
            horizon: terrain.patches[r..r + n].iter().map(verts).collect(),
            state: state.clone(),
            feet: feet.clone(),
            swing: swing.clone(),
            goal: None,
            local_objective: None,
            warm_start: None,
        };
        let path = format!("{out}/s{seed}_r{r}_n{n}.problem.json");
        std::fs::write(&path, serde_json::to_string_pretty(&problem).expect("json"))
            .expect("write");
        let sol = solve_problem(&problem, &opts).expect("valid problem");
        let res = &sol.result;
        println!(
            "cycle {r}: {} in {} it, {:.0} ms, objective {:.3}, worst {:?}",
            res.status,
            res.iterations,
            res.solve_ms,
            res.objective,
            res.worst_constraint
                .as_ref()
                .map(|w| (&w.name, w.violation))
        );
        std::fs::write(
            format!("{out}/s{seed}_r{r}_n{n}.result.json"),
            serde_json::to_string(res).expect("json"),
        )
        .expect("write");
        if res.status != "converged" {
            break;
        }
        let k = &res.plan.knots[24];
        state = StateJson {
            com: k.com,
            com_vel: k.com_vel,
            ang_mom: k.ang_mom,
        };
        let landing = res.plan.landings[0];
        if swing == "left" {
            feet.left = landing;
            left_patch = terrain.patches[r].clone();
            swing = "right".into();
        } else {
            feet.right = landing;
            right_patch = terrain.patches[r].clone();
            swing = "left".into();
        }
    }
}
