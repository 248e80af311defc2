//! Trace: where the part meets the entry, noise-free and executed again.
use fitbench::control::Noise;
use fitbench::gps::{GpsConfig, Method, Trainer, trial_cell};
use fitbench::plan::{PlanConfig, PlanRequest, plan};
use fitbench::scene::{TrialGeometry, load_assets};
use fitbench::seed::SeedTree;
use fitbench::sim::perturb::{Perturbation, Perturbed};
use fitbench::sim::{SimConfig, rollout};
use fitbench::task::LoadedTask;
use nalgebra::Vector3;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let task = LoadedTask::load(&a[1]).unwrap();
    let start = a[2].as_str();
    let seed: u64 = a[3].parse().unwrap();
    let assets = load_assets(&task).unwrap();
    let spec = &task.spec;
    let tree = SeedTree::new(seed);
    let trial = TrialGeometry::sample(spec, &tree, 0);
    let cfg = PlanConfig::from_task(&task).unwrap();
    let world = assets.world(&trial.fixed_est, &trial.grasp_nominal, &cfg.world).unwrap();
    let req = PlanRequest {
        start_name: start.into(),
        start_pose: spec.starts[start].pose.to_isometry(),
        trial,
        t_traj: spec.horizon.t_traj,
        t_final: spec.horizon.t_final,
        dt: spec.horizon.dt,
    };
    let p = plan(&assets, &world, &req, &cfg, tree.child(0)).unwrap();
    let sp = req.start_pose;
    let mut t = Trainer::new(&assets, spec, &trial, &sp, &p, Method::MpIlqg, GpsConfig::from_task(spec).unwrap(), tree, 0).unwrap();
    let warm = t.controller().clone();
    let iters: usize = std::env::var("ITERS").ok().and_then(|v| v.parse().ok()).unwrap_or(20);
    for _ in 0..iters {
        let r = t.iterate().unwrap();
        if r.success { break; }
    }
    let robot = &assets.robot;
    let gdiag = fitbench::gps::warm_start_g(&assets, spec, t.cell());
    eprintln!("G {:?} effort {:?}", gdiag, robot.joints.iter().map(|j| j.effort).collect::<Vec<_>>());
    let gt = trial.goal_true(spec);
    let axis = gt.rotation * Vector3::from(spec.goal.axis);
    let geo = |q: &[f64]| {
        let part = robot.tip_pose(q) * trial.grasp_true;
        let r = part.translation.vector - gt.translation.vector;
        let along = r.dot(&axis);
        let lat = r - axis * along;
        let tilt = (part.rotation * Vector3::from(spec.goal.axis)).angle(&axis).to_degrees();
        (along * 1e3, lat * 1e3, tilt)
    };
    let h = p.reference.q.len();
    let dof = robot.dof();
    let show = |name: &str, r: &fitbench::sim::Rollout| {
        println!("== {name}: final {:.2} mm success {}", r.final_distance_mm, r.success);
        for k in 0..r.t {
            let q = &r.x_row(k)[..dof];
            let (al, lat, tilt) = geo(q);
            let (ral, rlat, _) = geo(&p.reference.q[k.min(h - 1)]);
            if al < 45.0 {
                println!("t {k:3} along {al:7.2} lat [{:6.2} {:6.2} {:6.2}] |{:5.2}| tilt {tilt:5.2}  ref along {ral:7.2} lat |{:5.2}| contacts {}",
                    lat.x, lat.y, lat.z, lat.norm(), rlat.norm(), r.contacts[k]);
            }
        }
    };
    let e = t.evaluate().unwrap();
    let quiet = std::env::var_os("QUIET").is_some();
    if !quiet { show("noise-free", &e); }
    let base = SimConfig::from_task(spec).unwrap();
    let effort: Vec<f64> = robot.joints.iter().map(|j| j.effort).collect();
    let n: usize = a.get(4).and_then(|v| v.parse().ok()).unwrap_or(3);
    for k in 0..n as u64 {
        let pz = Perturbation::draw(1.0, &spec.noise, &effort, (h, 50), &tree, 0, k);
        let mut pz = pz;
        let m = std::env::var("MASK").unwrap_or_else(|_| "fgte".into());
        if !m.contains('f') { pz.friction_factor = 1.0; }
        if !m.contains('g') { pz.grasp_slip = nalgebra::Isometry3::identity(); }
        if !m.contains('t') { pz.torque.iter_mut().for_each(|v| *v = 0.0); }
        if !m.contains('e') { pz.resolution = 0.0; }
        if let Some(j) = std::env::var("JOINT").ok().and_then(|v| v.parse::<usize>().ok()) {
            for (i, v) in pz.torque.iter_mut().enumerate() { if i % dof != j { *v = 0.0; } }
        }
        let mut g = trial;
        g.grasp_true *= pz.grasp_slip;
        let mut c = base.clone();
        c.friction *= pz.friction_factor;
        let cell = trial_cell(&assets, spec, &g, &sp, &p, &c, &tree, 0).unwrap();
        for (name, ctl) in [("final", t.controller()), ("warm", &warm)] {
            let pol = Perturbed { policy: ctl, perturbation: &pz, dof };
            let r = rollout(&cell, &pol, &Noise::zeros(h, dof), h).unwrap();
            let nf = rollout(&cell, ctl, &Noise::zeros(h, dof), h).unwrap();
            let mut worst: f64 = 0.0;
            for s in 20..57 {
                let (_, l1, _) = geo(&r.x_row(s)[..dof]);
                let (_, l0, _) = geo(&nf.x_row(s)[..dof]);
                worst = worst.max((l1 - l0).norm());
            }
            println!("{name} execution {k}: max lateral deviation from its noise-free run (t 20-56) {worst:.2} mm, final {:.1} mm", r.final_distance_mm);
            if !quiet { show(&format!("execution {k}"), &r); }
        }
    }
}
