//! Planning the built-in tasks: solved from both starts, collision-free at 0.05 mm, the
//! insertion stretch straight, the reference timed (equal chords, or at rest at the top of the
//! approach line) and ending at the taught goal,
//! bit-for-bit determinism, and errors that name what is wrong.

use fitbench::plan::{
    GoalSeed, PlanConfig, PlanError, PlanRequest, ReportOptions, arclength_of, cumulative, plan,
    plan_report,
};
use fitbench::scene::{Pairs, TrialGeometry, load_assets};
use fitbench::seed::SeedTree;
use fitbench::task::LoadedTask;
use nalgebra::{Isometry3, Point3, Translation3, Vector3};

fn request(task: &LoadedTask, start: &str, trial: &TrialGeometry) -> PlanRequest {
    let h = &task.spec.horizon;
    PlanRequest {
        start_name: start.into(),
        start_pose: task.start(start).unwrap().pose.to_isometry(),
        trial: trial.clone(),
        t_traj: h.t_traj,
        t_final: h.t_final,
        dt: h.dt,
        noise: task.spec.noise.clone(),
    }
}

/// Everything the plan must satisfy, for `seeds` seeds from `start`.
fn check_task(task: &LoadedTask, start: &str, seeds: u64, verify_seed: u64) {
    let name = task.spec.name.as_str();
    let task = task.clone();
    let a = load_assets(&task).unwrap();
    let cfg = PlanConfig::default();
    let nominal = TrialGeometry::nominal(&task.spec);
    let mut world = a
        .world(
            &task.spec,
            &nominal.fixed_est,
            &nominal.grasp_nominal,
            &cfg.world,
        )
        .unwrap();
    for seed in 0..seeds {
        let tree = SeedTree::new(seed);
        let trial = TrialGeometry::sample(&task.spec, &a.robot, &tree, 0);
        world.set_fixed_pose(&trial.fixed_est);
        let req = request(&task, start, &trial);
        let p = plan(&a, &task.spec, &world, &req, &cfg, tree)
            .unwrap_or_else(|e| panic!("{name} {start} seed {seed}: {e}"));
        let robot = world.robot();
        let mut s = world.scratch();
        let mut buf = Vec::new();

        // The insertion stretch is the straight disassembly line through the estimated goal.
        let goal = trial.goal_est(&task.spec);
        let d = Vector3::from(p.disassembly.direction);
        assert!((d.norm() - 1.0).abs() < 1e-12);
        let line = &p.path[p.insertion_start..];
        assert!(
            line.len() >= 2,
            "insertion stretch has {} points",
            line.len()
        );
        for q in line {
            let part = world.part_pose(q);
            let r = part.translation.vector - goal.translation.vector;
            let off = (r - d * r.dot(&d)).norm();
            assert!(
                off < 2e-5,
                "{name}: insertion point {:.4} mm off the line",
                off * 1e3
            );
            let ang = (part.rotation.inverse() * goal.rotation).angle();
            assert!(ang < 2e-4, "{name}: insertion stretch turns by {ang} rad");
            let along = r.dot(&d);
            assert!(along > -2e-5 && along < p.disassembly.length + 2e-5);
        }
        let end = world.part_pose(line.last().unwrap());
        assert!((end.translation.vector - goal.translation.vector).norm() < 2e-5);
        let free_end = world.part_pose(&line[0]);
        assert!(
            world.part_fixed_distance(&free_end, 1.0).unwrap() >= cfg.retreat_margin - 1e-9,
            "the free end is not {} mm clear",
            cfg.retreat_margin * 1e3
        );

        // The reference: T_traj points along the path (at rest at the line's top for
        // plan.rest_steps points, with the entry search's points when there is one), T_final
        // on the taught goal.
        let rf = &p.reference;
        let h = &task.spec.horizon;
        check_timing(
            &p,
            h,
            cfg.rest_steps,
            &format!("{name} {start} seed {seed}"),
        );
        for q in &rf.q[rf.t_traj - 1..] {
            assert_eq!(q, &p.q_taught);
        }
        for qd in &rf.qd[rf.t_traj..] {
            assert!(qd.iter().all(|v| *v == 0.0));
        }
        assert_eq!(rf.q[0], p.q_start);
        // The taught goal is where the part, held with the TRUE grasp, sits at its TRUE goal
        // displaced by the trial's taught-goal error.
        let truth = robot.tip_pose(rf.q.last().unwrap()) * trial.grasp_true;
        let gt = trial.goal_taught(&task.spec);
        assert!((truth.translation.vector - gt.translation.vector).norm() < 2e-5);
        assert!((truth.rotation.inverse() * gt.rotation).angle() < 2e-4);
        // End-effector points are FK with the nominal grasp.
        let e0 = robot.tip_pose(&rf.q[5]) * trial.grasp_nominal;
        let pt = task.spec.grasped.ee_points[1];
        let w = e0 * Point3::new(pt[0], pt[1], pt[2]);
        assert!((w.coords - Vector3::new(rf.ee[5][3], rf.ee[5][4], rf.ee[5][5])).norm() < 1e-12);

        // Same seed, same plan, bit for bit.
        let again = plan(&a, &task.spec, &world, &req, &cfg, tree).unwrap();
        assert_eq!(
            serde_json::to_string(&again).unwrap(),
            serde_json::to_string(&p).unwrap()
        );

        // Re-check the whole path at 0.05 mm against the estimated geometry: the free-space
        // part with conservative advancement at 0.05 mm, the insertion stretch with plain
        // discrete checks every 0.05 mm of the motion bound.
        if seed == verify_seed {
            let r = cfg.verify_resolution;
            for w in p.path[..=p.insertion_start].windows(2) {
                assert!(world.motion_free(&w[0], &w[1], r, Pairs::All, &mut s, &mut buf));
            }
            for w in line.windows(2) {
                assert!(
                    world
                        .motion_free_discrete(&w[0], &w[1], r, &mut s, &mut buf)
                        .is_some()
                );
            }
        }
    }
}

#[test]
fn peg_easy() {
    check_task(&LoadedTask::load("peg").unwrap(), "easy", 5, 1);
}

#[test]
fn peg_hard() {
    check_task(&LoadedTask::load("peg").unwrap(), "hard", 5, 2);
}

#[test]
fn gear_easy() {
    check_task(&LoadedTask::load("gear").unwrap(), "easy", 5, 0);
}

#[test]
fn gear_hard() {
    check_task(&LoadedTask::load("gear").unwrap(), "hard", 5, 3);
}

#[test]
fn u_shape_easy() {
    check_task(&LoadedTask::load("u_shape").unwrap(), "easy", 5, 4);
}

#[test]
fn u_shape_hard() {
    check_task(&LoadedTask::load("u_shape").unwrap(), "hard", 5, 0);
}

#[test]
fn bad_starts_and_goals_name_the_cause() {
    let task = LoadedTask::load("peg").unwrap();
    let a = load_assets(&task).unwrap();
    let cfg = PlanConfig::default();
    let n = TrialGeometry::nominal(&task.spec);
    let mut world = a
        .world(&task.spec, &n.fixed_est, &n.grasp_nominal, &cfg.world)
        .unwrap();
    let tree = SeedTree::new(0);

    // A start inside the fixed block.
    let mut req = request(&task, "easy", &n);
    req.start_pose = Translation3::new(0.03, 0.0, -0.04) * req.start_pose;
    let e = plan(&a, &task.spec, &world, &req, &cfg, tree).unwrap_err();
    match &e {
        PlanError::StartInCollision { pairs, .. } => {
            assert!(
                pairs
                    .iter()
                    .any(|(x, y)| x.contains("peg") && y.contains("block")),
                "{e}"
            );
        }
        other => panic!("expected StartInCollision, got {other}"),
    }
    assert!(e.to_string().contains("fixed part 'block'"));

    // A start 3 m away.
    let mut req = request(&task, "easy", &n);
    req.start_pose = Translation3::new(3.0, 0.0, 0.0) * req.start_pose;
    match plan(&a, &task.spec, &world, &req, &cfg, tree).unwrap_err() {
        PlanError::StartUnreachable { start, reason, .. } => {
            assert_eq!(start, "easy");
            assert!(reason.contains("mm"), "{reason}");
        }
        other => panic!("expected StartUnreachable, got {other}"),
    }

    // The fixed part (and so the goal) 3 m away.
    let mut far = n.clone();
    far.fixed_est = Translation3::new(3.0, 0.0, 0.0) * n.fixed_est;
    world.set_fixed_pose(&far.fixed_est);
    match plan(
        &a,
        &task.spec,
        &world,
        &request(&task, "easy", &far),
        &cfg,
        tree,
    )
    .unwrap_err()
    {
        PlanError::GoalUnreachable { reason, .. } => assert!(reason.contains("mm"), "{reason}"),
        other => panic!("expected GoalUnreachable, got {other}"),
    }
}

#[test]
fn world_distances_match_the_geometry() {
    let task = LoadedTask::load("peg").unwrap();
    let a = load_assets(&task).unwrap();
    let n = TrialGeometry::nominal(&task.spec);
    let world = a
        .world(
            &task.spec,
            &n.fixed_est,
            &n.grasp_nominal,
            &Default::default(),
        )
        .unwrap();
    let goal = n.goal_est(&task.spec);
    // At the goal the peg rests on the bottom of the hole: touching, not colliding.
    assert_eq!(world.part_fixed_distance(&goal, 1.0), Some(0.0));
    // Pushed 0.2 mm into the bottom it penetrates.
    let down = Translation3::new(0.0, 0.0, -0.2e-3) * goal;
    assert_eq!(world.part_fixed_distance(&down, 1.0), None);
    // Lifted 50 mm, the tip is 20 mm above the block's top (the hole is 30 mm deep); the
    // peg's 0.5 mm tip chamfer and the hole's rim chamfer make the gap at most 0.71 mm more.
    let up = Translation3::new(0.0, 0.0, 0.050) * goal;
    let d = world.part_fixed_distance(&up, 1.0).unwrap();
    assert!(d > 0.0199 && d < 0.0208, "{d}");
    // Sideways by 0.3 mm inside the hole (0.25 mm radial clearance): collision.
    let side = Translation3::new(0.3e-3, 0.0, 0.0) * goal;
    assert_eq!(world.part_fixed_distance(&side, 1.0), None);
    // Casting: lifted 0.05 mm off the bottom, the peg goes up freely past the block's top,
    // and sideways it hits the wall after the radial clearance (0.25 mm, less the facets).
    let up_d = nalgebra::Unit::new_normalize(Vector3::z());
    let x_d = nalgebra::Unit::new_normalize(Vector3::x());
    let lifted = Translation3::new(0.0, 0.0, 0.05e-3) * goal;
    let travel = world.part_fixed_slab_travel(&goal, &up_d);
    assert!((travel - 0.030).abs() < 1e-6, "slab travel {travel}");
    assert_eq!(world.part_fixed_cast(&lifted, &up_d, travel + 0.01), None);
    let hit = world
        .part_fixed_cast(&lifted, &x_d, 0.01)
        .expect("the wall stops it");
    assert!(
        hit > 0.15e-3 && hit <= 0.26e-3,
        "sideways impact after {hit}"
    );
    // Lever bounds hold: a random small motion moves the part's points no more than the bound.
    let robot = world.robot();
    let q0 = robot.mid_config();
    let mut q1 = q0.clone();
    for (i, v) in q1.iter_mut().enumerate() {
        *v += 0.01 * (i as f64 + 1.0).sin();
    }
    let dq: Vec<f64> = q1.iter().zip(&q0).map(|(a, b)| a - b).collect();
    let bound = world.part_motion_bound(&dq);
    let (p0, p1): (Isometry3<f64>, Isometry3<f64>) = (world.part_pose(&q0), world.part_pose(&q1));
    for p in &a.grasped.pieces[0].points {
        let m = (p1 * p - p0 * p).norm();
        assert!(m <= bound, "moved {m} > bound {bound}");
    }
}

#[test]
fn report_counts_runs() {
    let task = LoadedTask::load("peg").unwrap();
    let opts = ReportOptions {
        start: Some("easy".into()),
        seed: 3,
        repeat: 2,
        ..Default::default()
    };
    let (r, p) = plan_report(&task, &opts, None).unwrap();
    assert_eq!((r.runs, r.solved), (2, 2));
    assert!(r.median_ms > 0.0 && r.p90_ms >= r.median_ms);
    let p = p.unwrap();
    assert_eq!(r.waypoints, p.path.len());
    assert!(r.min_clearance_mm > 0.0);
    let json = serde_json::to_value(&r).unwrap();
    for k in [
        "runs",
        "solved",
        "median_ms",
        "p90_ms",
        "path_length_rad",
        "min_clearance_mm",
        "waypoints",
    ] {
        assert!(json.get(k).is_some(), "{k}");
    }
}

/// The planner's figures over 20 seeds (run by hand: `cargo test --release --test it
/// plan_builtin::report_figures -- --ignored --nocapture`); times are printed, never asserted.
#[test]
#[ignore = "prints the planner's figures over 20 seeds; run by hand"]
fn report_figures() {
    let tasks = std::env::var("PLAN_TASKS").unwrap_or_else(|_| "peg,gear,u_shape".into());
    let seeds: usize = std::env::var("PLAN_SEEDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    for name in tasks.split(',') {
        let task = LoadedTask::load(name).unwrap();
        for start in ["easy", "hard"] {
            let opts = ReportOptions {
                start: Some(start.into()),
                seed: 0,
                repeat: seeds,
                ..Default::default()
            };
            match plan_report(&task, &opts, None) {
                Ok((r, _)) => println!("{}", serde_json::to_string(&r).unwrap()),
                Err(e) => println!("{name} {start}: {e}"),
            }
        }
    }
}

/// The reference's timing along `p`'s offset path: `rest` = 0, T_traj equal joint-space
/// chords; `rest` > 0, a free part that starts and ends at rest (a smoothstep in arc
/// length, checked when it has 6 chords or more), `rest` points held at the line's top
/// (velocity exactly 0, `insertion_start` the first of them), then equal chords down the
/// line. Either way the first point is the start and the last T_traj one the taught goal.
fn check_timing(
    p: &fitbench::plan::Plan,
    h: &fitbench::task::HorizonSpec,
    rest: usize,
    what: &str,
) {
    let rf = &p.reference;
    // The entry search's points (when the entry needs one) come on top of the T_traj points.
    let (s0, ns) = p
        .entry_search
        .as_ref()
        .map_or((0, 0), |s| (s.start, s.points));
    assert_eq!(rf.q.len(), h.t_traj + ns + h.t_final, "{what}");
    assert_eq!(rf.t_traj, h.t_traj + ns, "{what}");
    assert_eq!(rf.ee.len(), rf.q.len());
    let q: Vec<&Vec<f64>> = (0..rf.q.len())
        .filter(|k| *k < s0 || *k >= s0 + ns)
        .map(|k| &rf.q[k])
        .collect();
    assert_eq!(*q[0], p.q_start, "{what}");
    assert_eq!(*q[h.t_traj - 1], p.q_taught, "{what}");
    let mut b = vec![0.0; rf.q[0].len()];
    let cum = cumulative(&p.offset_path);
    // Points after the search that lie above its last pass hold at its end (bit for bit); a
    // chord over m of them spans m + 1 of the others.
    let held = if ns == 0 {
        0
    } else {
        (s0 + ns..rf.q.len())
            .take_while(|&k| rf.q[k] == rf.q[s0 + ns - 1])
            .count()
    };
    let mut gap = 0usize;
    let mut pos: Vec<(f64, f64)> = Vec::new();
    for (i, q) in q[..h.t_traj].iter().enumerate() {
        if i >= s0 && i < s0 + held {
            gap += 1;
            continue;
        }
        pos.push((
            (gap + 1) as f64,
            arclength_of(&p.offset_path, &cum, q, &mut b),
        ));
        gap = 0;
    }
    assert!(held <= 2, "{what}: {held} points held after the search");
    let chords: Vec<f64> = pos.windows(2).map(|w| (w[1].1 - w[0].1) / w[1].0).collect();
    let even = |c: &[f64], part: &str| {
        let (lo, hi) = c
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(l, h), &c| (l.min(c), h.max(c)));
        assert!(
            hi > 0.0 && (hi - lo) / hi < 0.01,
            "{what}: {part} spacing {lo}..{hi}: {c:?}"
        );
    };
    if rest == 0 {
        even(&chords, "whole");
        return;
    }
    let top = &p.offset_path[p.offset_path.len() - (p.path.len() - p.insertion_start)];
    let at_top: Vec<usize> = (0..h.t_traj).filter(|&k| q[k] == top).collect();
    assert!(
        ns == 0 || s0 > at_top[at_top.len() - 1],
        "{what}: search before the rest"
    );
    assert!(at_top.len() > rest, "{what}: {at_top:?}");
    assert!(
        at_top.windows(2).all(|w| w[1] == w[0] + 1),
        "{what}: {at_top:?}"
    );
    let (first, last) = (at_top[0], at_top[at_top.len() - 1]);
    assert_eq!(rf.insertion_start, first, "{what}");
    for k in first + 1..last {
        assert!(rf.qd[k].iter().all(|v| *v == 0.0), "{what}: at rest at {k}");
    }
    let free = &chords[..first];
    assert!(free.iter().all(|c| *c >= 0.0), "{what}: {free:?}");
    if free.len() >= 6 {
        // A smoothstep over m chords: the first and last are (3/m - 2/m^2) of the mean, the
        // middle one 1.5 times it.
        let m = free.len() as f64;
        let mean = free.iter().sum::<f64>() / m;
        let peak = free.iter().copied().fold(0.0, f64::max);
        assert!(
            free[0] < 3.0 / m * mean && free[free.len() - 1] < 3.0 / m * mean,
            "{what}: not from rest to rest: {free:?}"
        );
        assert!(peak < 1.51 * mean, "{what}: {free:?}");
    }
    even(&chords[last..], "line");
}

/// `plan.rest_steps` = 0 gives equal chords over the whole path and 6 the rest at the
/// line's top (the gear's hard start, which turns onto the line after a long transport);
/// a rest that leaves fewer than 4 points to move in names the field.
#[test]
fn the_rest_at_the_line_top_and_equal_chords() {
    let task = LoadedTask::load("gear").unwrap();
    let a = load_assets(&task).unwrap();
    let n = TrialGeometry::nominal(&task.spec);
    let base = PlanConfig::default();
    let mut world = a
        .world(&task.spec, &n.fixed_est, &n.grasp_nominal, &base.world)
        .unwrap();
    let tree = SeedTree::new(0);
    let trial = TrialGeometry::sample(&task.spec, &a.robot, &tree, 0);
    world.set_fixed_pose(&trial.fixed_est);
    let req = request(&task, "hard", &trial);
    let h = &task.spec.horizon;
    for rest in [0, 6] {
        let cfg = PlanConfig {
            rest_steps: rest,
            ..base.clone()
        };
        let p = plan(&a, &task.spec, &world, &req, &cfg, tree).unwrap();
        check_timing(&p, h, rest, &format!("rest {rest}"));
        if rest > 0 {
            let top = &p.offset_path[p.offset_path.len() - (p.path.len() - p.insertion_start)];
            let held = p.reference.q.iter().filter(|q| *q == top).count();
            assert_eq!(
                held,
                rest + 1,
                "the free part's last point and {rest} at rest"
            );
        }
    }
    let bad = PlanConfig {
        rest_steps: h.t_traj - 2,
        ..base
    };
    let e = plan(&a, &task.spec, &world, &req, &bad, tree).unwrap_err();
    assert!(matches!(e, PlanError::Config { .. }), "{e}");
    assert!(e.to_string().contains("plan.rest_steps"), "{e}");
}

/// `plan.line_points` fixes how many reference points the line gets after the rest, and
/// `plan.line_ramp_steps` ramps its speed up from rest over the first of them (a smoothstep
/// of the speed, taken at mid-step), then constant; too many line points name the field.
#[test]
fn the_line_gets_its_points_and_its_ramp() {
    let task = LoadedTask::load("gear").unwrap();
    let a = load_assets(&task).unwrap();
    let tree = SeedTree::new(0);
    let trial = TrialGeometry::sample(&task.spec, &a.robot, &tree, 0);
    let base = PlanConfig::default();
    let world = a
        .world(
            &task.spec,
            &trial.fixed_est,
            &trial.grasp_nominal,
            &base.world,
        )
        .unwrap();
    let req = request(&task, "hard", &trial);
    let h = &task.spec.horizon;
    let (rest, n_line, ramp) = (6, 20, 5);
    // The line's own timing, without the entry search's points in it.
    let cfg = PlanConfig {
        rest_steps: rest,
        line_points: n_line,
        line_ramp_steps: ramp,
        search_sigmas: 0.0,
        ..base.clone()
    };
    let p = plan(&a, &task.spec, &world, &req, &cfg, tree).unwrap();
    let rf = &p.reference;
    assert_eq!(rf.q[h.t_traj - 1], p.q_taught);
    let top = &p.offset_path[p.offset_path.len() - (p.path.len() - p.insertion_start)];
    let last = (0..h.t_traj).rfind(|&k| &rf.q[k] == top).unwrap();
    assert_eq!(h.t_traj - 1 - last, n_line, "points after the rest");
    let mut b = vec![0.0; rf.q[0].len()];
    let cum = cumulative(&p.offset_path);
    let pos: Vec<f64> = rf.q[last..h.t_traj]
        .iter()
        .map(|q| arclength_of(&p.offset_path, &cum, q, &mut b))
        .collect();
    let chords: Vec<f64> = pos.windows(2).map(|w| w[1] - w[0]).collect();
    // Speeds s((k - 0.5) / ramp), k = 1..ramp, then 1: the chords in that proportion.
    let cruise = chords[n_line - 1];
    for (k, c) in chords.iter().enumerate() {
        let x = (k as f64 + 0.5) / ramp as f64;
        let want = if k < ramp {
            x * x * (3.0 - 2.0 * x)
        } else {
            1.0
        };
        assert!(
            (c / cruise - want).abs() < 0.02,
            "chord {k}: {c} against {want} of {cruise}: {chords:?}"
        );
    }
    let bad = PlanConfig {
        line_points: h.t_traj - rest - 1,
        ..cfg
    };
    let e = plan(&a, &task.spec, &world, &req, &bad, tree).unwrap_err();
    assert!(e.to_string().contains("plan.line_points"), "{e}");
}

/// `plan.goal_seed = "mid"` inserts in one arm configuration from every start: the goal
/// configuration and the whole approach line are the same from the easy and the hard start
/// (the same trial, planned with different seed streams), while the default (`start`) takes
/// the goal solution nearest to each start, which for the 7-DoF arm differs between them.
#[test]
fn a_goal_seeded_at_the_middle_is_the_same_from_every_start() {
    let task = LoadedTask::load("u_shape").unwrap();
    let a = load_assets(&task).unwrap();
    let trial = TrialGeometry::sample(&task.spec, &a.robot, &SeedTree::new(0), 0);
    let base = PlanConfig::from_task(&task).unwrap();
    let world = a
        .world(
            &task.spec,
            &trial.fixed_est,
            &trial.grasp_nominal,
            &base.world,
        )
        .unwrap();
    let line = |p: &fitbench::plan::Plan| p.path[p.insertion_start..].to_vec();
    let spread = |x: &[f64], y: &[f64]| {
        x.iter()
            .zip(y)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
    };
    let mut by_seed = Vec::new();
    for goal_seed in [GoalSeed::Start, GoalSeed::Mid] {
        let cfg = PlanConfig {
            goal_seed,
            ..base.clone()
        };
        let from = |start: &str, seed: u64| {
            plan(
                &a,
                &task.spec,
                &world,
                &request(&task, start, &trial),
                &cfg,
                SeedTree::new(seed),
            )
            .unwrap()
        };
        let (easy, hard) = (from("easy", 1), from("hard", 2));
        by_seed.push((spread(&easy.q_goal, &hard.q_goal), easy, hard));
    }
    let (start_spread, _, _) = &by_seed[0];
    assert!(
        *start_spread > 0.05,
        "goal_seed start: the two starts' goal configurations differ by only {start_spread} rad"
    );
    let (mid_spread, easy, hard) = &by_seed[1];
    assert_eq!(
        *mid_spread, 0.0,
        "goal_seed mid: the goal configurations differ"
    );
    assert_eq!(
        line(easy),
        line(hard),
        "goal_seed mid: the approach lines differ"
    );
    assert_eq!(easy.q_taught, hard.q_taught);
}

/// The reference's insertion line runs from the taught goal along the fused axis: with an
/// exact grasp the taught pose gives the hole's true axis, so the line (the part as the TRUE
/// grasp holds it) is on the true axis; with the default noise its tilt from the true axis is
/// smaller over trials than that of the axis estimated from the fixed part alone.
#[test]
fn the_insertion_line_follows_the_fused_axis() {
    let mut task = LoadedTask::load("peg").unwrap();
    let cfg = PlanConfig::default();
    let tilts = |task: &LoadedTask, seeds: u64| -> (f64, f64) {
        let a = load_assets(task).unwrap();
        let (mut fused, mut est) = (0.0, 0.0);
        for seed in 0..seeds {
            let tree = SeedTree::new(seed);
            let trial = TrialGeometry::sample(&task.spec, &a.robot, &tree, 0);
            let world = a
                .world(
                    &task.spec,
                    &trial.fixed_est,
                    &trial.grasp_nominal,
                    &cfg.world,
                )
                .unwrap();
            let p = plan(
                &a,
                &task.spec,
                &world,
                &request(task, "easy", &trial),
                &cfg,
                tree,
            )
            .unwrap();
            let robot = world.robot();
            let true_axis = trial.goal_true(&task.spec).rotation * Vector3::z();
            let ins = p.offset_path.len() - (p.path.len() - p.insertion_start);
            let at = |q: &[f64]| (robot.tip_pose(q) * trial.grasp_true).translation.vector;
            let line = (at(&p.offset_path[ins]) - at(p.offset_path.last().unwrap())).normalize();
            let d = Vector3::from(p.disassembly.direction);
            fused += line.angle(&true_axis).powi(2);
            est += d.angle(&true_axis).powi(2);
        }
        (fused.sqrt(), est.sqrt())
    };
    task.spec.noise.grasp_rot_deg = 0.0;
    task.spec.noise.grasp_pos_mm = 0.0;
    let (fused, est) = tilts(&task, 3);
    assert!(
        fused < 1e-4,
        "exact grasp: line tilted {fused} rad (estimate {est})"
    );
    assert!(est > 1e-3, "the estimate alone is tilted: {est} rad");
    task.spec.noise = fitbench::task::NoiseSpec::default();
    let (fused, est) = tilts(&task, 8);
    assert!(
        fused < est,
        "fused tilt {fused} rad against the estimate's {est} rad"
    );
}
