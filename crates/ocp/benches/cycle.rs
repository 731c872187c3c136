//! Solve time of one cycle: n = 1 with a local objective, n = 2 and n = 4, cold and warm.
//!
//! Warm: the problem's initial CoM velocity is raised by 0.03 m/s and the solve starts from the
//! plan of the unperturbed problem (a neighbouring problem, as in consecutive RHP cycles).
//! Before timing, one line per case gives SQP iterations and the QP size.
//!
//!     cargo bench -p lgrhp-ocp --bench cycle

use criterion::{criterion_group, criterion_main, Criterion};
use lgrhp_ocp::io::CycleProblemJson;
use lgrhp_ocp::{solve_problem, SolveOptions};

#[path = "../tests/common/mod.rs"]
mod common;
use common::example as load;

fn cases() -> Vec<(String, CycleProblemJson)> {
    let opts = SolveOptions::default();
    let mut out = Vec::new();
    for (label, file) in [
        ("n1_local_objective", "seed0_n1.problem.json"),
        ("n2", "seed0_n2.problem.json"),
        ("n4", "seed0_n4.problem.json"),
    ] {
        let cold = load(file);
        let sol = solve_problem(&cold, &opts).expect("solvable");
        let mut warm = cold.clone();
        warm.state.com_vel[0] += 0.03;
        warm.warm_start = Some(sol.result.plan.clone());
        out.push((format!("{label}/cold"), cold));
        out.push((format!("{label}/warm"), warm));
    }
    out
}

fn bench(c: &mut Criterion) {
    let opts = SolveOptions::default();
    let cases = cases();
    println!(
        "{:<26} {:>10} {:>6} {:>8} {:>8} {:>10}",
        "case", "status", "iters", "qp vars", "qp rows", "solve ms"
    );
    for (name, p) in &cases {
        let s = solve_problem(p, &opts).expect("solvable");
        let info = s.result.solver.as_ref().expect("solver info");
        println!(
            "{:<26} {:>10} {:>6} {:>8} {:>8} {:>10.1}",
            name,
            s.result.status,
            s.result.iterations,
            info.qp_vars,
            info.qp_rows,
            s.result.solve_ms
        );
    }
    let mut g = c.benchmark_group("cycle");
    g.sample_size(10);
    for (name, p) in &cases {
        g.bench_function(name.as_str(), |b| {
            b.iter(|| solve_problem(p, &opts).expect("solvable"))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
