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
        TrialGeometry::sample(spec, &assets.robot, &tree, 0)
    };
    let cfg = PlanConfig::from_task(&task).unwrap();
    let world = assets
        .world(&trial.fixed_est, &trial.grasp_nominal, &cfg.world)
        .unwrap();
    let req = PlanRequest {
        start_name: start.into(),
        start_pose: spec.starts[start].pose.to_isometry(),
        trial: trial.clone(),
        t_traj: spec.horizon.t_traj,
        t_final: spec.horizon.t_final,
        dt: spec.horizon.dt,
    };
    let p = plan(&assets, &world, &req, &cfg, tree).unwrap();
    let start_pose = req.start_pose;
    let mut g = GpsConfig::default();
    g.init.initial_variance = var;
    if let Some(k) = std::env::var("KL").ok().and_then(|v| v.parse().ok()) {
        g.kl_step = k;
    }
    let mut t = Trainer::new(
        &assets,
        spec,
        &trial,
        &start_pose,
        &p,
        Method::MpIlqg,
        g,
        tree,
        0,
    )
    .unwrap();
    let mut x0 = vec![0.0; t.cell().layout().dx()];
    t.cell().clone().observe(&mut x0);
    let dq = x0
        .iter()
        .zip(&p.q_start)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    println!("start: max |q0 - q_start| = {dq:.4} rad");
    let e = t.evaluate().unwrap();
    if std::env::var_os("TRACE").is_some() {
        let l = t.cell().layout();
        for k in 0..e.t {
            let x = e.x_row(k);
            let r = &p.reference.ee[k];
            let dev = (0..3)
                .map(|i| (x[l.points() + i] - r[i]).powi(2))
                .sum::<f64>()
                .sqrt()
                * 1e3;
            let dq = (0..l.dof)
                .map(|j| (x[j] - p.reference.q[k][j]).abs())
                .fold(0.0, f64::max);
            let rn = &p.reference.ee[(k + 1).min(e.t - 1)];
            let sp = (0..3).map(|i| (rn[i] - r[i]).powi(2)).sum::<f64>().sqrt() * 1e3;
            print!(
                "ref z {:7.2} step {sp:5.2} mm  qd* {:?} ",
                r[2] * 1e3,
                p.reference.qd[k]
                    .iter()
                    .map(|v| format!("{v:.2}"))
                    .collect::<Vec<_>>()
            );
            println!(
                "t {k:3} dist {:8.2} mm  dev_ref {dev:7.2} mm  max|dq| {dq:.4}  contacts {}  u {:?}",
                e.distance_mm[k],
                e.contacts[k],
                e.u_row(k)
                    .iter()
                    .map(|v| format!("{v:.1}"))
                    .collect::<Vec<_>>()
            );
        }
    }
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
