//! iLQG hot paths on synthetic samples (dX = 32, dU = 7, T = 100, N = 5): the fit (prior EM
//! warm start + per-step dynamics + cost quadratisation), the KL-constrained optimisation
//! (eta search), and one backward pass as the in-run baseline the others are read against.

use criterion::{Criterion, criterion_group, criterion_main};
use fitbench::gps::traj_opt::lqr_backward;
use fitbench::gps::{
    Cost, GpsConfig, IlqgState, SyntheticSystem, TrajOptWorkspace, init_pd, optimise,
    zero_controller,
};
use fitbench::seed::SeedTree;

fn bench(c: &mut Criterion) {
    let tree = SeedTree::new(1);
    let sys = SyntheticSystem::new(7, 0.05, 1e-3, tree);
    let horizon = 100;
    let cfg = GpsConfig::default();
    let goal: Vec<f64> = sys
        .x0
        .rows(sys.layout.points(), 9)
        .iter()
        .map(|v| v + 0.05)
        .collect();
    let cost = Cost::standard(sys.layout, &cfg.cost, &goal, horizon).unwrap();
    let mut state = IlqgState::new(cfg.clone(), tree).unwrap();
    let mut ctrl = init_pd(sys.x0.as_slice(), 7, horizon, &cfg.init).unwrap();
    // Four iterations: the prior pool is full (20 trajectories) and EM warm-started.
    for i in 0..4 {
        let s = sys.rollouts(&ctrl, 5, tree, i).unwrap();
        ctrl = state.iterate(&s, &cost, &ctrl).unwrap().0;
    }
    let samples = sys.rollouts(&ctrl, 5, tree, 4).unwrap();
    let fitted = state.clone().fit(&samples, &cost, &ctrl).unwrap();
    let mut ws = TrajOptWorkspace::new(horizon, 32, 7);
    let mut out = zero_controller(horizon, 32, 7);
    let mut g = c.benchmark_group("ilqg");
    g.sample_size(10);
    g.bench_function("backward_pass (baseline)", |b| {
        b.iter(|| {
            lqr_backward(
                &fitted.quad,
                &fitted.dynamics,
                Some((&ctrl, 1.0)),
                &mut out,
                &mut ws,
            )
            .unwrap()
        })
    });
    g.bench_function("fit", |b| {
        b.iter_batched(
            || state.clone(),
            |mut s| s.fit(&samples, &cost, &ctrl).unwrap(),
            criterion::BatchSize::LargeInput,
        )
    });
    g.bench_function("optimise", |b| {
        b.iter(|| {
            let mut eta = state.eta;
            optimise(
                &fitted.quad,
                &fitted.dynamics,
                &ctrl,
                &mut eta,
                0.2 * horizon as f64,
                &cfg,
                &mut ws,
            )
            .unwrap()
        })
    });
    g.bench_function("iteration", |b| {
        b.iter_batched(
            || state.clone(),
            |mut s| s.iterate(&samples, &cost, &ctrl).unwrap(),
            criterion::BatchSize::LargeInput,
        )
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
