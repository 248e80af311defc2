//! Probe: the generalisation run's pipeline step by step, then a trace of the network's
//! noise-free rollout against its reference (and, on a training placement, against its
//! iLQG teacher) around the entry, to see where and how it misses.
//! `cargo run --release --example gen_probe -- TASK SEED [NET.safetensors]` (env `W_TRACK`,
//! `W_TRACK_L2`: the cost's tracking weights, the workbench's `w_track_log`, `w_track_l2`):
//! with a network file, pre-training and cloning are skipped and that network is traced;
//! without, the trained network is written to /tmp/gen_probe_SEED.safetensors.
use std::sync::atomic::AtomicBool;

use fitbench::control::Noise;
use fitbench::experiment::TrialContext;
use fitbench::experiment::generalize::{
    AuxGoals, GeneralizeOptions, PlacementRect, cloning_data, sample_placements,
};
use fitbench::gps::trial_cell;
use fitbench::nn::{Net, NetConfig, NetDType, NetKind, NnSettings, train_bc};
use fitbench::plan::PlanConfig;
use fitbench::scene::load_assets;
use fitbench::seed::SeedTree;
use fitbench::sim::{SimConfig, StateLayout, rollout};
use fitbench::task::LoadedTask;
use fitbench::workbench::{Params, gps_config};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let task = LoadedTask::load(&a[1]).unwrap();
    let seed: u64 = a[2].parse().unwrap();
    let assets = load_assets(&task).unwrap();
    let spec = &task.spec;
    let plan_cfg = PlanConfig::from_task(&task).unwrap();
    let mut params = Params::default();
    if let Some(w) = std::env::var("W_TRACK").ok().and_then(|v| v.parse().ok()) {
        params.w_track_log = w;
    }
    if let Some(w) = std::env::var("W_TRACK_L2")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        params.w_track_l2 = w;
    }
    let gps = gps_config(&params, spec).unwrap();
    let opts = GeneralizeOptions::default();
    let ctx = TrialContext {
        assets: &assets,
        spec,
        plan_cfg: &plan_cfg,
        gps: &gps,
        max_iterations: opts.max_iterations,
        repeat: fitbench::gps::Repeat::NONE,
    };
    let tree = SeedTree::new(seed);
    let cancel = AtomicBool::new(false);
    let rect = PlacementRect::around_hard(spec, opts.half_width_m).unwrap();
    let split = sample_placements(&ctx, 30, &rect, AuxGoals::default(), &tree.child(0)).unwrap();
    let layout = StateLayout::new(assets.robot.dof());
    let nn = NnSettings::from_task(spec).unwrap();
    let train_p = &split.placements[..10];
    let (train_data, outcomes, teachers) =
        cloning_data(&ctx, train_p, layout, &nn.data, &cancel, &mut |_| {}).unwrap();
    eprintln!(
        "teachers: {:?}",
        outcomes
            .iter()
            .map(|o| (o.success, o.rollouts.successes))
            .collect::<Vec<_>>()
    );
    let net = if let Some(f) = a.get(3) {
        Net::from_safetensors(&std::fs::read(f).unwrap()).unwrap()
    } else {
        // The run's default auxiliary placements (GeneralizeOptions::default()).
        let goals = AuxGoals {
            fixed: opts.pretrain_fixed.as_ref(),
            goal: opts.pretrain_goals.as_ref(),
        };
        let aux = sample_placements(&ctx, 16, &rect, goals, &tree.child(3)).unwrap();
        let (aux_data, _, _) = cloning_data(
            &ctx,
            &aux.placements,
            layout,
            &nn.data,
            &cancel,
            &mut |_| {},
        )
        .unwrap();
        let mut net = Net::new(
            &NetConfig {
                kind: NetKind::Attention,
                ..nn.net.clone()
            },
            layout,
            NetDType::F32,
            &tree.child(4),
        )
        .unwrap();
        train_bc(&mut net, &aux_data, &nn.bc, &tree.child(1), &mut |_| true).unwrap();
        let r = train_bc(&mut net, &train_data, &nn.bc, &tree.child(2), &mut |_| true).unwrap();
        eprintln!("cloning: {r:?}");
        std::fs::write(
            format!("/tmp/gen_probe_{seed}.safetensors"),
            net.to_safetensors().unwrap(),
        )
        .unwrap();
        net
    };
    let sim_cfg = SimConfig::from_task(spec).unwrap();
    let pts = layout.points();
    for (i, p) in split.placements.iter().enumerate() {
        let cell = trial_cell(
            &assets,
            spec,
            &p.geometry,
            &p.pose,
            &p.plan,
            &sim_cfg,
            &p.tree,
            p.trial,
        )
        .unwrap();
        let policy = net.policy(p.plan.reference.ee.clone()).unwrap();
        let t = p.plan.reference.q.len();
        let du = cell.layout().du();
        let r = rollout(&cell, &policy, &Noise::zeros(t, du), t).unwrap();
        let teacher = teachers.get(i).map(|tr| {
            let c = tr.cell().clone();
            rollout(&c, tr.controller(), &Noise::zeros(t, du), t).unwrap()
        });
        println!(
            "placement {i} ({}) yaw {:.2}: net {:.1} mm {}, teacher {:?}",
            if i < 10 { "train" } else { "test" },
            p.yaw,
            r.final_distance_mm,
            r.success,
            teacher.as_ref().map(|t| (t.final_distance_mm, t.success))
        );
        let dx = r.dx;
        let ins = p.plan.reference.insertion_start;
        for k in (ins.saturating_sub(4)..t).step_by(2) {
            let x = &r.x[k * dx..(k + 1) * dx];
            let refp = &p.plan.reference.ee[k];
            let lat = ((x[pts] - refp[0]).powi(2) + (x[pts + 1] - refp[1]).powi(2)).sqrt() * 1e3;
            let dz = (x[pts + 2] - refp[2]) * 1e3;
            let vs_t = teacher.as_ref().map(|tt| {
                let y = &tt.x[k * dx..(k + 1) * dx];
                let l = ((x[pts] - y[pts]).powi(2) + (x[pts + 1] - y[pts + 1]).powi(2)).sqrt();
                let tl = ((y[pts] - refp[0]).powi(2) + (y[pts + 1] - refp[1]).powi(2)).sqrt();
                (l * 1e3, (x[pts + 2] - y[pts + 2]) * 1e3, tl * 1e3)
            });
            if std::env::var("XY").is_ok() {
                // Every end-effector point's x, y, z offset from the reference (mm).
                let offsets = |st: &[f64]| {
                    (0..refp.len() / 3)
                        .map(|j| {
                            let o = |c: usize| (st[pts + 3 * j + c] - refp[3 * j + c]) * 1e3;
                            format!(" [{:5.2} {:5.2} {:6.2}]", o(0), o(1), o(2))
                        })
                        .collect::<String>()
                };
                let mut line = format!("  t {k:3} c{:2} net{}", r.contacts[k], offsets(x));
                if let Some(tt) = teacher.as_ref() {
                    line += " | teacher";
                    line += &offsets(&tt.x[k * dx..(k + 1) * dx]);
                }
                println!("{line}");
                continue;
            }
            println!(
                "  t {k:3} ref z {:6.1} | net lat {lat:5.2} dz {dz:6.2} contacts {:2} dist {:6.1} | vs teacher {}",
                refp[2] * 1e3,
                r.contacts[k],
                r.distance_mm[k],
                vs_t.map(|(l, z, tl)| format!(
                    "lat {l:5.2} dz {z:6.2} (teacher lat to ref {tl:5.2})"
                ))
                .unwrap_or_default()
            );
        }
    }
}
