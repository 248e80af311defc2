//! Probe: iLQG iterations on a built-in task with a chosen initial exploration variance.
//! `cargo run --release --example ilqg_probe -- TASK START VARIANCE ITERATIONS SEED`
use fitbench::gps::{GpsConfig, Method, Trainer};
use fitbench::plan::{PlanConfig, PlanRequest, plan};
use fitbench::scene::{TrialGeometry, load_assets};
use fitbench::seed::SeedTree;
use fitbench::task::LoadedTask;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let task = LoadedTask::load(&a[1]).unwrap();
    let start = a[2].as_str();
    let var: f64 = a[3].parse().unwrap();
    let iters: usize = a[4].parse().unwrap();
    let seed: u64 = a[5].parse().unwrap();
    let assets = load_assets(&task).unwrap();
    let spec = &task.spec;
    let tree = SeedTree::new(seed);
    let trial = if std::env::var_os("NOISELESS").is_some() {
        TrialGeometry::nominal(spec)
    } else {
        TrialGeometry::sample(spec, &tree, 0)
    };
    let cfg = PlanConfig::from_task(&task).unwrap();
    let world = assets
        .world(&trial.fixed_est, &trial.grasp_nominal, &cfg.world)
        .unwrap();
    let req = PlanRequest {
        start_name: start.into(),
        start_pose: spec.starts[start].pose.to_isometry(),
        trial,
        t_traj: spec.horizon.t_traj,
        t_final: spec.horizon.t_final,
        dt: spec.horizon.dt,
    };
    let p = plan(&assets, &world, &req, &cfg, tree).unwrap();
    let mut g = GpsConfig::default();
    g.init.initial_variance = var;
    let mut t = Trainer::new(&assets, spec, &trial, start, &p, Method::MpIlqg, g, tree, 0).unwrap();
    let e = t.evaluate().unwrap();
    println!(
        "init: final {:.2} mm depth {:.2}",
        e.final_distance_mm, e.depth_mm
    );
    for _ in 0..iters {
        let r = t.iterate().unwrap();
        println!(
            "it {} cost {:.3} kl {:.2} eta {:.3} mult {:.2} final {:.2} mm depth {:.2} samples {:.2} mm {}",
            r.iteration,
            r.cost,
            r.kl,
            r.eta,
            r.step_mult,
            r.final_distance_mm,
            r.depth_mm,
            r.samples_final_distance_mm,
            r.success
        );
    }
}
