//! Criterion bench of the simulation: a 5 s rollout of the PD warm start pushing the part into
//! contact (the `fitbench bench sim` scenario), per built-in task, against the arm moving in free
//! space for the same 5 s (the baseline measured in the same run), and the cost of cloning a cell.

use criterion::{Criterion, criterion_group, criterion_main};
use fitbench::control::{Noise, pd_warm_start};
use fitbench::sim::bench::setup;
use fitbench::sim::rollout;
use fitbench::task::LoadedTask;

fn bench_sim(c: &mut Criterion) {
    let mut g = c.benchmark_group("sim");
    g.sample_size(10);
    for name in ["peg", "gear", "u_shape"] {
        let task = LoadedTask::load(name).expect("built-in task");
        let s = setup(&task).expect("bench setup");
        g.bench_function(format!("{name}/rollout_5s_contact"), |b| {
            b.iter(|| rollout(&s.cell, &s.policy, &s.noise, s.t).expect("rollout"))
        });
        if name == "peg" {
            // Baseline: hold the start configuration (no contact) for the same 5 s.
            let n = s.cell.dof();
            let q = vec![s.cell.q().to_vec(); s.t];
            let qd = vec![vec![0.0; n]; s.t];
            let hold = pd_warm_start(&q, &qd, 50.0, 9.0, &vec![0.1; n], s.cell.layout(), 1e-8)
                .expect("hold policy");
            let noise = Noise::zeros(s.t, n);
            g.bench_function("peg/rollout_5s_free", |b| {
                b.iter(|| rollout(&s.cell, &hold, &noise, s.t).expect("rollout"))
            });
            g.bench_function("peg/clone_cell", |b| b.iter(|| s.cell.clone()));
        }
    }
    g.finish();
}

criterion_group!(benches, bench_sim);
criterion_main!(benches);
