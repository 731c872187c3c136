//! How the warm solve time grows with the horizon n, on two families of neighbouring problems.
//!
//! - *at rest*: the start of `examples/seed0_n4.problem.json` (the robot at rest, terrain seed 0)
//!   planned with n = 1…4 steps;
//! - *mid-walk*: `examples/cs1-14-cycle5-horizon8.problem.json`, the state a long-n4 walk on the
//!   CS1 test terrain 14 reaches at cycle 5 (both feet on tilted patches, walking at speed), with
//!   the next 8 patches of the terrain, planned with n = 1…8 steps.
//!
//! Both with the goal cost, no local objective. Each n is solved cold once (the `data` preset, so
//! that the long horizons are not cut by the wall-clock limit); then five neighbouring problems
//! (the initial CoM velocity moved by ±3 cm/s sideways or +3 cm/s forwards, the CoM moved by 1 cm
//! forwards or sideways) are solved from that plan with the default (`realtime`) settings, each
//! `REPEATS` times. A backward velocity is not among them: the formulation bounds ẋ to [0, 1.5]
//! m/s, so it has no plan at rest. The table gives, per n, the median over the five problems of
//! their median times, that time per step, the median SQP and interior-point iterations and the
//! time per interior-point iteration. Single thread, wall clock.
//!
//!     cargo bench -p lgrhp-ocp --bench scaling
//!     cargo bench -p lgrhp-ocp --bench scaling -- mid-walk         (one family)
//!     LGRHP_BENCH_FULL_QP=1 cargo bench -p lgrhp-ocp --bench scaling    (corrections as full QPs)

use std::time::Instant;

use lgrhp_ocp::io::CycleProblemJson;
use lgrhp_ocp::{solve_problem, SolveOptions};
use lgrhp_sqp::{SqpSettings, SqpStatus};

#[path = "../tests/common/mod.rs"]
mod common;
use common::example;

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

/// A family of problems: a name, the example file, and the largest horizon planned from it.
struct Family {
    name: &'static str,
    file: &'static str,
    max_n: usize,
}

const FAMILIES: [Family; 2] = [
    Family {
        name: "at-rest",
        file: "seed0_n4.problem.json",
        max_n: 4,
    },
    Family {
        name: "mid-walk",
        file: "cs1-14-cycle5-horizon8.problem.json",
        max_n: 8,
    },
];

fn main() {
    // `cargo bench` passes `--bench`; any other argument selects families by name
    let filters: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let mut opts = SolveOptions::default();
    let full_qp = std::env::var_os("LGRHP_BENCH_FULL_QP").is_some();
    if full_qp {
        opts.settings.active_set_corrections = false;
    }
    // the cold solves without the wall-clock limit (the `data` preset's), else as the warm ones
    let mut cold_opts = opts.clone();
    cold_opts.settings.time_limit_s = SqpSettings::data().time_limit_s;
    println!(
        "warm solves, corrections {}; {} repeats per problem",
        if full_qp {
            "as full QPs"
        } else {
            "on the active set first"
        },
        REPEATS
    );
    for family in &FAMILIES {
        if !filters.is_empty() && !filters.iter().any(|f| family.name.contains(f.as_str())) {
            continue;
        }
        run_family(family, &example(family.file), &opts, &cold_opts);
    }
}

fn run_family(
    family: &Family,
    base: &CycleProblemJson,
    opts: &SolveOptions,
    cold_opts: &SolveOptions,
) {
    let perturbations: [Perturbation; 5] = [
        ("com_vel.x + 0.03", |p| p.state.com_vel[0] += 0.03),
        ("com_vel.y + 0.03", |p| p.state.com_vel[1] += 0.03),
        ("com_vel.y - 0.03", |p| p.state.com_vel[1] -= 0.03),
        ("com.x + 0.01", |p| p.state.com[0] += 0.01),
        ("com.y + 0.01", |p| p.state.com[1] += 0.01),
    ];
    println!("\nfamily {} ({})", family.name, family.file);
    println!(
        "{:>2} {:>8} {:>8} {:>12} {:>10} {:>12} {:>9} {:>9} {:>10}",
        "n",
        "qp vars",
        "problems",
        "median ms",
        "× n = 1",
        "ms / step",
        "sqp its",
        "ip its",
        "ms / ip it"
    );
    let mut first = None;
    for n in 1..=family.max_n.min(base.horizon.len()) {
        let mut cold = base.clone();
        cold.horizon.truncate(n);
        cold.warm_start = None;
        let sol = solve_problem(&cold, cold_opts).expect("solvable");
        assert!(
            sol.result.status == SqpStatus::Converged,
            "{} n = {n}, cold: {}",
            family.name,
            sol.result.status
        );
        let mut times = Vec::new();
        let mut ip = Vec::new();
        let mut sqp = Vec::new();
        let mut per_it = Vec::new();
        let mut vars = 0;
        for (name, perturb) in &perturbations {
            let mut warm = cold.clone();
            perturb(&mut warm);
            warm.warm_start = Some(sol.result.plan.clone());
            let mut t = Vec::new();
            let mut its = 0;
            let mut sqp_its = 0;
            for _ in 0..REPEATS {
                let t0 = Instant::now();
                let s = solve_problem(&warm, opts).expect("solvable");
                t.push(t0.elapsed().as_secs_f64() * 1e3);
                assert!(
                    s.result.status == SqpStatus::Converged,
                    "{} n = {n}, {name}: {}",
                    family.name,
                    s.result.status
                );
                let info = s.result.solver.as_ref().expect("solver info");
                its = info.qp_iterations;
                vars = info.qp_vars;
                sqp_its = s.result.iterations;
            }
            let m = median(t);
            times.push(m);
            ip.push(its as f64);
            sqp.push(sqp_its as f64);
            per_it.push(m / its.max(1) as f64);
        }
        let m = median(times);
        let f = *first.get_or_insert(m);
        println!(
            "{:>2} {:>8} {:>8} {:>12.1} {:>10.2} {:>12.1} {:>9.0} {:>9.0} {:>10.2}",
            n,
            vars,
            perturbations.len(),
            m,
            m / f,
            m / n as f64,
            median(sqp),
            median(ip),
            median(per_it)
        );
    }
}
