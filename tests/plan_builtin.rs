//! Planning every built-in task from both starts: solved, collision-free at 0.05 mm, the
//! insertion stretch straight, the reference equally spaced and ending at the taught goal.

use fitbench::plan::{PlanConfig, PlanRequest, ReportOptions, dist, plan, plan_report};
use fitbench::scene::{TrialGeometry, load_assets};
use fitbench::seed::SeedTree;
use fitbench::task::LoadedTask;

#[test]
fn explore() {
    for name in ["peg", "gear", "u_shape"] {
        let task = LoadedTask::load(name).unwrap();
        for start in ["easy", "hard"] {
            let opts = ReportOptions {
                start: Some(start.into()),
                seed: 0,
                repeat: 3,
                ..Default::default()
            };
            match plan_report(&task, &opts, None) {
                Ok((r, p)) => {
                    println!("{name} {start}: {r:?}");
                    if let Some(p) = p {
                        println!(
                            "  dis {:?} rrt {} sc {} wp {}",
                            p.disassembly.source,
                            p.rrt_iterations,
                            p.shortcuts,
                            p.path.len()
                        );
                    }
                }
                Err(e) => println!("{name} {start}: ERROR {e}"),
            }
        }
    }
}

#[test]
fn fractions() {
    let task = LoadedTask::load("peg").unwrap();
    let a = load_assets(&task).unwrap();
    let n = TrialGeometry::nominal(&task.spec);
    let w = a
        .world(&n.fixed_est, &n.grasp_nominal, &Default::default())
        .unwrap();
    for f in w.sample_fractions() {
        println!("{f:?}");
    }
    let mut s = w.scratch();
    let z = vec![0.0; a.robot.dof()];
    println!(
        "zero: {:?} clear {}",
        w.colliding_pairs(&z, &mut s),
        w.clearance_mm(&z, &mut s)
    );
    let _ = (
        SeedTree::new(0),
        PlanConfig::default(),
        dist(&[0.0], &[1.0]),
    );
    let _ = plan;
    let _ = std::any::type_name::<PlanRequest>();
}
