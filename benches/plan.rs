//! Planning hot paths: one collision check (`is_free`), one clearance query, one edge check,
//! and whole plans of the peg task. The baseline measured in the same run is the brute-force
//! edge check (`motion_free_discrete`, a plain check every 0.25 mm of the motion bound) of the
//! same edge as conservative advancement (`motion_free`), to quote the latter as a ratio.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use fitbench::plan::{PlanConfig, PlanRequest, plan};
use fitbench::scene::{Pairs, TrialGeometry, load_assets};
use fitbench::seed::{Purpose, SeedTree};
use fitbench::task::LoadedTask;

fn bench(c: &mut Criterion) {
    let task = LoadedTask::load("peg").expect("peg task");
    let a = load_assets(&task).expect("peg assets");
    let cfg = PlanConfig::default();
    let n = TrialGeometry::nominal(&task.spec);
    let world = a
        .world(&task.spec, &n.fixed_est, &n.grasp_nominal, &cfg.world)
        .expect("world");
    let robot = world.robot();
    let mut rng = SeedTree::new(42).rng(Purpose::Misc, &[0]);
    // Seeded configurations: random ones, and ones near the goal (the part in the hole).
    let mut qs: Vec<Vec<f64>> = (0..64).map(|_| robot.random_config(&mut rng)).collect();
    let req = |start: &str| PlanRequest {
        start_name: start.into(),
        start_pose: task.start(start).expect("start").pose.to_isometry(),
        trial: n.clone(),
        t_traj: task.spec.horizon.t_traj,
        t_final: task.spec.horizon.t_final,
        dt: task.spec.horizon.dt,
        noise: task.spec.noise.clone(),
    };
    let p =
        plan(&a, &task.spec, &world, &req("easy"), &cfg, SeedTree::new(0)).expect("peg easy plan");
    let near: Vec<Vec<f64>> = p.path[p.insertion_start..].to_vec();
    qs.truncate(32);
    qs.extend(near.iter().take(32).cloned());
    let mut s = world.scratch();
    let mut buf = Vec::new();
    let mut k = 0usize;
    c.bench_function("is_free", |b| {
        b.iter(|| {
            k = (k + 1) % qs.len();
            black_box(world.is_free(black_box(&qs[k]), &mut s))
        })
    });
    c.bench_function("is_free_near_goal", |b| {
        b.iter(|| {
            k = (k + 1) % near.len();
            black_box(world.is_free(black_box(&near[k]), &mut s))
        })
    });
    c.bench_function("clearance_mm", |b| {
        b.iter(|| {
            k = (k + 1) % qs.len();
            black_box(world.clearance_mm(black_box(&qs[k]), &mut s))
        })
    });
    c.bench_function("motion_free_retreat_to_start", |b| {
        b.iter(|| {
            black_box(world.motion_free(
                &p.path[0],
                &p.path[p.insertion_start],
                cfg.resolution,
                Pairs::All,
                &mut s,
                &mut buf,
            ))
        })
    });
    c.bench_function("motion_free_discrete_baseline", |b| {
        b.iter(|| {
            black_box(world.motion_free_discrete(
                &p.path[0],
                &p.path[p.insertion_start],
                cfg.resolution,
                &mut s,
                &mut buf,
            ))
        })
    });
    let mut g = c.benchmark_group("plan");
    g.sample_size(10);
    for start in ["easy", "hard"] {
        let r = req(start);
        let mut seed = 0u64;
        g.bench_function(format!("peg_{start}"), |b| {
            b.iter(|| {
                seed += 1;
                black_box(plan(&a, &task.spec, &world, &r, &cfg, SeedTree::new(seed)).is_ok())
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
