//! Network hot paths on seeded synthetic inputs (7 DoF, T = 100): one action through the
//! rollout policy (plain Rust) against one row through candle (the in-run baseline), a batch
//! of 256 through candle, and one training step (forward, backward, Adam) on 64 rows.

use criterion::{Criterion, criterion_group, criterion_main};
use fitbench::nn::NetKind;
use fitbench::nn::bench::{Setup, TrainStep};
use fitbench::seed::SeedTree;

fn bench(c: &mut Criterion) {
    for kind in [NetKind::Attention, NetKind::Mlp] {
        let s = Setup::new(kind, SeedTree::new(1)).unwrap();
        let name = kind.name();
        let mut u = [0.0; 7];
        let mut j = 0;
        c.bench_function(&format!("nn/{name}/act (policy path)"), |b| {
            b.iter(|| {
                s.act(j, &mut u);
                j += 1;
                std::hint::black_box(&u);
            })
        });
        c.bench_function(&format!("nn/{name}/one row through candle"), |b| {
            b.iter(|| {
                j += 1;
                s.forward_one_candle(j).unwrap()
            })
        });
        c.bench_function(&format!("nn/{name}/batch 256 through candle"), |b| {
            b.iter(|| s.forward_batch().unwrap())
        });
        let mut step = TrainStep::new(&s).unwrap();
        c.bench_function(&format!("nn/{name}/training step of 64"), |b| {
            b.iter(|| step.step().unwrap())
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
