//! How the warm solve time grows with the horizon n, on one family of neighbouring problems.
//!
//! The start of `examples/seed0_n4.problem.json` (the robot at rest, terrain seed 0) planned with
//! n = 1, 2, 3 and 4 steps (the goal cost, no local objective). Each n is solved cold once; then
//! five neighbouring problems (the initial CoM velocity moved by ±3 cm/s sideways or +3 cm/s
//! forwards, the CoM moved by 1 cm forwards or sideways) are solved from that plan, each
//! `REPEATS` times. A backward velocity is not among them: the formulation bounds ẋ to
//! [0, 1.5] m/s, so it has no plan. The table gives, per n, the median over the five problems of
//! their median times, the median interior-point iterations and the time per interior-point
//! iteration. Single thread, wall clock.
//!
//!     cargo bench -p lgrhp-ocp --bench scaling
//!     LGRHP_BENCH_FULL_QP=1 cargo bench -p lgrhp-ocp --bench scaling    (corrections as full QPs)

use std::time::Instant;

use lgrhp_ocp::io::CycleProblemJson;
use lgrhp_ocp::{solve_problem, SolveOptions};

const REPEATS: usize = 5;

/// A named change of a problem's initial state.
type Perturbation = (&'static str, fn(&mut CycleProblemJson));

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn main() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/seed0_n4.problem.json");
    let text = std::fs::read_to_string(&path).expect("example problem");
    let base: CycleProblemJson = serde_json::from_str(&text).expect("valid problem");
    let mut opts = SolveOptions::default();
    let full_qp = std::env::var_os("LGRHP_BENCH_FULL_QP").is_some();
    if full_qp {
        opts.settings.active_set_corrections = false;
    }
    let perturbations: [Perturbation; 5] = [
        ("com_vel.x + 0.03", |p| p.state.com_vel[0] += 0.03),
        ("com_vel.y + 0.03", |p| p.state.com_vel[1] += 0.03),
        ("com_vel.y - 0.03", |p| p.state.com_vel[1] -= 0.03),
        ("com.x + 0.01", |p| p.state.com[0] += 0.01),
        ("com.y + 0.01", |p| p.state.com[1] += 0.01),
    ];
    println!(
        "warm solves, corrections {}; {} repeats per problem",
        if full_qp {
            "as full QPs"
        } else {
            "on the active set first"
        },
        REPEATS
    );
    println!(
        "{:>2} {:>8} {:>8} {:>12} {:>10} {:>12} {:>10}",
        "n", "qp vars", "problems", "median ms", "× n = 1", "ip iters", "ms / ip it"
    );
    let mut first = None;
    for n in 1..=4 {
        let mut cold = base.clone();
        cold.horizon.truncate(n);
        let sol = solve_problem(&cold, &opts).expect("solvable");
        let mut times = Vec::new();
        let mut ip = Vec::new();
        let mut per_it = Vec::new();
        let mut vars = 0;
        for (name, perturb) in &perturbations {
            let mut warm = cold.clone();
            perturb(&mut warm);
            warm.warm_start = Some(sol.result.plan.clone());
            let mut t = Vec::new();
            let mut its = 0;
            for _ in 0..REPEATS {
                let t0 = Instant::now();
                let s = solve_problem(&warm, &opts).expect("solvable");
                t.push(t0.elapsed().as_secs_f64() * 1e3);
                assert!(
                    s.result.status == "converged",
                    "n = {n}, {name}: {}",
                    s.result.status
                );
                let info = s.result.solver.as_ref().expect("solver info");
                its = info.qp_iterations;
                vars = info.qp_vars;
            }
            let m = median(t);
            times.push(m);
            ip.push(its as f64);
            per_it.push(m / its.max(1) as f64);
        }
        let m = median(times);
        let f = *first.get_or_insert(m);
        println!(
            "{:>2} {:>8} {:>8} {:>12.1} {:>10.2} {:>12.0} {:>10.2}",
            n,
            vars,
            perturbations.len(),
            m,
            m / f,
            median(ip),
            median(per_it)
        );
    }
}
