//! The generalization run: placements follow the paper's sampling rules and repeat bit for bit
//! from the seed; a tiny end-to-end run gives a consistent report.

use std::sync::atomic::AtomicBool;

use fitbench::experiment::TrialContext;
use fitbench::experiment::generalize::{
    AuxGoals, DEFAULT_HALF_WIDTH_M, GeneralizeOptions, LINEARISE_STEP, PlacementRect, ROLLS, Split,
    YAWS, entry_offset_mm, generalize, linearise, sample_placements,
};
use fitbench::gps::GpsConfig;
use fitbench::nn::{BcConfig, NetKind};
use fitbench::plan::PlanConfig;
use fitbench::scene::load_assets;
use fitbench::seed::SeedTree;
use fitbench::task::LoadedTask;

/// A built-in task with its models and planner settings, and `samples` rollouts per iLQG
/// iteration: what a [`TrialContext`] borrows.
struct Fixture {
    task: LoadedTask,
    assets: fitbench::scene::TaskAssets,
    /// The pose errors the planner allows for: the task's as loaded, whatever a test then
    /// sets in `task.spec.noise` for the trials.
    plan_noise: fitbench::task::NoiseSpec,
    plan_cfg: PlanConfig,
    gps: GpsConfig,
}

impl Fixture {
    fn new(name: &str, samples: usize) -> Fixture {
        Fixture::with_task(LoadedTask::load(name).unwrap(), samples)
    }

    /// The task without joint friction (`[noise]` joint_friction_frac and
    /// joint_stiction_frac 0): a joint's velocity then responds linearly to a torque.
    fn frictionless(name: &str, samples: usize) -> Fixture {
        let mut task = LoadedTask::load(name).unwrap();
        task.spec.noise.joint_friction_frac = 0.0;
        task.spec.noise.joint_stiction_frac = 0.0;
        Fixture::with_task(task, samples)
    }

    fn with_task(task: LoadedTask, samples: usize) -> Fixture {
        let assets = load_assets(&task).unwrap();
        let plan_cfg = PlanConfig::from_task(&task).unwrap();
        Fixture {
            plan_noise: task.spec.noise.clone(),
            task,
            assets,
            plan_cfg,
            gps: GpsConfig {
                samples,
                ..GpsConfig::default()
            },
        }
    }

    /// The context of trials of at most one iLQG iteration.
    fn ctx(&self) -> TrialContext<'_> {
        TrialContext {
            assets: &self.assets,
            spec: &self.task.spec,
            plan_noise: &self.plan_noise,
            plan_cfg: &self.plan_cfg,
            gps: &self.gps,
            max_iterations: 1,
            repeat: fitbench::gps::Repeat::NONE,
        }
    }
}

#[test]
fn placements_follow_the_rules_repeat_from_the_seed_and_a_tiny_run_reports_them() {
    let fx = Fixture::new("u_shape", 2);
    let (task, ctx) = (&fx.task, fx.ctx());
    let rect = PlacementRect::around_hard(&task.spec, DEFAULT_HALF_WIDTH_M).unwrap();
    let hard = task.spec.starts["hard"].pose.xyz;
    assert_eq!(rect.z, hard[2], "z on the table: the hard start's");
    assert!((rect.x[1] - rect.x[0] - 2.0 * DEFAULT_HALF_WIDTH_M).abs() < 1e-12);

    let tree = SeedTree::new(11);
    let a = sample_placements(&ctx, 3, &rect, AuxGoals::default(), &tree).unwrap();
    let b = sample_placements(&ctx, 3, &rect, AuxGoals::default(), &tree).unwrap();
    assert_eq!(a.placements.len(), 3);
    for (p, q) in a.placements.iter().zip(&b.placements) {
        assert_eq!(p.trial, q.trial);
        assert_eq!(
            [p.x, p.y, p.z, p.roll, p.yaw].map(f64::to_bits),
            [q.x, q.y, q.z, q.roll, q.yaw].map(f64::to_bits)
        );
        assert_eq!(p.plan, q.plan, "the plan repeats bit for bit");
    }
    assert_eq!(a.rejected, b.rejected);
    for p in &a.placements {
        assert!(ROLLS.contains(&p.roll), "roll {}", p.roll);
        assert!(YAWS.contains(&p.yaw), "yaw {}", p.yaw);
        assert_eq!(p.z, hard[2]);
        assert!((rect.x[0]..=rect.x[1]).contains(&p.x), "x {}", p.x);
        assert!((rect.y[0]..=rect.y[1]).contains(&p.y), "y {}", p.y);
        // The pose is roll about x, then yaw about z: pitch 0.
        let (r, pitch, y) = p.pose.rotation.euler_angles();
        assert!(pitch.abs() < 1e-9, "pitch {pitch}");
        let same =
            |a: f64, b: f64| (a.cos() - b.cos()).abs() < 1e-9 && (a.sin() - b.sin()).abs() < 1e-9;
        assert!(same(r, p.roll), "roll {r} vs {}", p.roll);
        assert!(same(y, p.yaw), "yaw {y} vs {}", p.yaw);
        // Each has a plan that starts at its pose's configuration and has a reference.
        assert!(!p.plan.reference.ee.is_empty());
        assert_eq!(p.plan.reference.ee.len(), p.plan.reference.q.len());
    }
    // Another seed gives other placements.
    let c = sample_placements(&ctx, 1, &rect, AuxGoals::default(), &SeedTree::new(12)).unwrap();
    assert_ne!(c.placements[0].x.to_bits(), a.placements[0].x.to_bits());

    // A tiny end-to-end run: 1 training, 1 test and 1 auxiliary placement, 1 iteration, 2
    // epochs, 1 guided policy search round, 1 DAgger round.
    let opts = GeneralizeOptions {
        train: 1,
        test: 1,
        policies: vec![NetKind::Attention, NetKind::Mlp],
        max_iterations: 1,
        pretrain: 1,
        bc: BcConfig {
            max_epochs: 2,
            ..BcConfig::default()
        },
        dagger: 1,
        dagger_rollouts: 2,
        gps_rounds: 1,
        ..GeneralizeOptions::default()
    };
    let cancel = AtomicBool::new(false);
    let mut phases = Vec::new();
    let mut maps = Vec::new();
    let r = generalize(&ctx, &opts, &tree, &cancel, &mut |p| {
        phases.push(p.phase);
        maps.extend(p.map.map(|m| (p.phase, *m)));
    })
    .unwrap();
    assert_eq!(r.task, task.spec.name);
    // The map is reported before the run is over: once the placements are drawn (no teacher
    // known), as the one teacher finishes, and once the teachers are trained; all hold the
    // report's placements.
    assert_eq!(maps.len(), 3, "{maps:?}");
    assert_eq!(
        (maps[0].0, maps[1].0, maps[2].0),
        ("placements", "ilqg", "ilqg")
    );
    assert_eq!(maps[1].1, maps[2].1, "one teacher: known once it finished");
    for (_, m) in &maps {
        assert_eq!(m.rect, r.rect);
        let xy: Vec<(f64, f64)> = m.placements.iter().map(|q| (q.x, q.y)).collect();
        let want: Vec<(f64, f64)> = r.results[0]
            .placements
            .iter()
            .filter(|q| q.split != Split::Pretrain)
            .map(|q| (q.x, q.y))
            .collect();
        assert_eq!(xy, want);
    }
    assert!(
        maps[0]
            .1
            .placements
            .iter()
            .all(|q| q.teacher_success.is_none())
    );
    assert_eq!(
        maps[1].1.placements[0].teacher_success,
        Some(r.teacher.successes == 1)
    );
    assert_eq!(
        maps[1].1.placements[1].teacher_success, None,
        "a test placement"
    );
    assert_eq!(r.results.len(), 2);
    assert_eq!(r.results[0].policy, "attention");
    assert_eq!(r.results[1].policy, "mlp");
    for pr in &r.results {
        assert_eq!((pr.train.total, pr.test.total), (1, 1));
        assert_eq!(pr.placements.len(), 2);
        assert_eq!(pr.placements[0].split, Split::Train);
        assert_eq!(pr.placements[1].split, Split::Test);
        let ok = |s: Split| {
            pr.placements
                .iter()
                .filter(|p| p.split == s && p.success)
                .count()
        };
        assert_eq!(pr.train.successes as usize, ok(Split::Train));
        assert_eq!(pr.test.successes as usize, ok(Split::Test));
        for p in &pr.placements {
            assert!(p.final_distance_mm.is_finite() && p.final_distance_mm >= 0.0);
            // Success means within the task's threshold.
            assert_eq!(
                p.success,
                p.final_distance_mm <= task.spec.success_mm,
                "{p:?}"
            );
        }
    }
    assert_eq!(r.pretrain_teacher.total, 1);
    for pr in &r.results {
        // The DAgger round relabels 2 rollouts of the network from the training placement
        // and 2 from the auxiliary one, each kept up to where it leaves its teacher's trust
        // region: at least the first state (the teacher's own start).
        assert!(
            pr.relabelled.training >= 2 && pr.relabelled.auxiliary >= 2,
            "{}: {:?}",
            pr.policy,
            pr.relabelled
        );
    }
    for ph in [
        "placements",
        "ilqg",
        "pretrain",
        "cloning",
        "gps",
        "dagger",
        "evaluation",
    ] {
        assert!(phases.contains(&ph), "phase {ph} reported: {phases:?}");
    }
    let json = serde_json::to_value(&r.results[0]).unwrap();
    for k in ["policy", "train", "test", "placements"] {
        assert!(json.get(k).is_some(), "{k} in {json}");
    }
    let p0 = &json["placements"][0];
    for k in [
        "x",
        "y",
        "roll",
        "yaw",
        "split",
        "success",
        "final_distance_mm",
    ] {
        assert!(p0.get(k).is_some(), "{k} in {p0}");
    }
    assert_eq!(p0["split"], "train");
    // The teacher's noisy cloning rollouts are counted: 5 (the default) for the one
    // training placement, none for the test placement.
    assert_eq!(r.teacher_rollouts.total, 5);
    for pr in &r.results {
        assert_eq!(pr.placements[0].teacher_rollouts, Some(r.teacher_rollouts));
        assert_eq!(pr.placements[1].teacher_rollouts, None);
    }
}

#[test]
fn the_generalize_command_parses_with_defaults_round_trips_and_names_bad_values() {
    use fitbench::workbench::Action;
    use fitbench::workbench::command::parse_line;
    let a = parse_line(1, "generalize").unwrap().unwrap();
    assert_eq!(a, Action::generalize(10, 20, "attention".into()));
    let b = parse_line(1, "generalize train=3 test=0 policy=both")
        .unwrap()
        .unwrap();
    assert_eq!(parse_line(1, &b.to_string()).unwrap().unwrap(), b);
    assert_eq!(b.to_string(), "generalize train=3 test=0 policy=both");
    for bad in [
        "generalize train=0",
        "generalize policy=cnn",
        "generalize tests=3",
        "generalize 3",
    ] {
        let e = parse_line(1, bad).unwrap_err().to_string();
        assert!(!e.is_empty(), "{bad}");
    }
    let e = parse_line(1, "generalize policy=cnn")
        .unwrap_err()
        .to_string();
    assert!(e.contains("both"), "{e}");
}

/// A smooth nonlinear policy, u_i = sin(a_i . x) + 0.1 i t, linearised along states: the
/// linear controller reproduces the action at each state and its Jacobian is the analytic
/// one (central differences: error O(h^2)); the covariances are the template's.
#[test]
#[allow(clippy::needless_range_loop)]
fn linearising_a_policy_gives_its_action_and_its_jacobian() {
    struct Wavy;
    impl fitbench::control::Policy for Wavy {
        fn act(&self, t: usize, x: &[f64], _eps: &[f64], u: &mut [f64]) {
            for (i, ui) in u.iter_mut().enumerate() {
                let s: f64 = x.iter().enumerate().map(|(j, v)| a(i, j) * v).sum();
                *ui = s.sin() + 0.1 * i as f64 * t as f64;
            }
        }
    }
    fn a(i: usize, j: usize) -> f64 {
        ((i * 7 + j * 3) % 11) as f64 / 11.0 - 0.4
    }
    let (t, dx, du) = (4, 5, 3);
    let mut like = fitbench::gps::zero_controller(t, dx, du);
    like.cov[2] *= 3.0;
    let states: Vec<Vec<f64>> = (0..t)
        .map(|s| (0..dx).map(|j| 0.3 * s as f64 - 0.2 * j as f64).collect())
        .collect();
    let lin = linearise(&Wavy, &states, &like).unwrap();
    assert_eq!(lin.cov, like.cov);
    for (s, x) in states.iter().enumerate() {
        let mut u = vec![0.0; du];
        fitbench::control::Policy::act(&Wavy, s, x, &[0.0; 3], &mut u);
        for i in 0..du {
            let arg: f64 = (0..dx).map(|j| a(i, j) * x[j]).sum();
            let lu: f64 =
                lin.k_vec[s][i] + (0..dx).map(|j| lin.k_mat[s][(i, j)] * x[j]).sum::<f64>();
            assert!(
                (lu - u[i]).abs() < 1e-12,
                "step {s} joint {i}: {lu} vs {}",
                u[i]
            );
            for j in 0..dx {
                let exact = arg.cos() * a(i, j);
                let h = LINEARISE_STEP * (1.0 + x[j].abs());
                assert!(
                    (lin.k_mat[s][(i, j)] - exact).abs() < 1e-6 + h * h,
                    "step {s} dU {i} dX {j}: {} vs {exact}",
                    lin.k_mat[s][(i, j)]
                );
            }
        }
    }
    assert!(
        linearise(&Wavy, &states[..3], &like).is_err(),
        "T mismatch is an error"
    );
}

/// The auxiliary placements' random goals (the paper's pre-training data): each lies in the
/// goal box, in free space above the fit, differs from the task's, repeats from the seed,
/// and its plan ends there, while the start draws are those of the same seed without goals.
#[test]
fn auxiliary_placements_have_random_free_space_goals_their_plans_reach() {
    use fitbench::experiment::generalize::DEFAULT_GOAL_BOX;
    let fx = Fixture::new("peg", GpsConfig::default().samples);
    let (task, ctx) = (&fx.task, fx.ctx());
    let rect = PlacementRect::around_hard(&task.spec, DEFAULT_HALF_WIDTH_M).unwrap();
    let tree = SeedTree::new(21);
    let b = DEFAULT_GOAL_BOX;
    let aux = sample_placements(&ctx, 3, &rect, free(&b), &tree).unwrap();
    let again = sample_placements(&ctx, 3, &rect, free(&b), &tree).unwrap();
    let plain = sample_placements(&ctx, 3, &rect, AuxGoals::default(), &tree).unwrap();
    let g0 = task.spec.goal.pose.xyz;
    let top = g0[2] + task.spec.goal.depth;
    let mut goals = Vec::new();
    for (p, q) in aux.placements.iter().zip(&again.placements) {
        let spec = p
            .spec
            .as_deref()
            .expect("an auxiliary placement has its own goal");
        let g = spec.goal.pose.xyz;
        assert_eq!(
            g.map(f64::to_bits),
            q.context(&ctx).spec.goal.pose.xyz.map(f64::to_bits)
        );
        assert!(
            (g[0] - g0[0]).abs() <= b.half_xy && (g[1] - g0[1]).abs() <= b.half_xy,
            "{g:?}"
        );
        assert!(
            (top + b.z[0]..=top + b.z[1]).contains(&g[2]),
            "goal z {} outside {}..{} above the fit",
            g[2],
            top + b.z[0],
            top + b.z[1]
        );
        // The plan ends at the taught goal (the part truly at its random goal, seen through
        // the nominal grasp): within the estimation noise of the true goal's points.
        let want = p.geometry.goal_true(spec) * nalgebra::Point3::from(spec.ee_points()[0]);
        let end = p.plan.reference.ee.last().unwrap();
        let miss =
            ((end[0] - want.x).powi(2) + (end[1] - want.y).powi(2) + (end[2] - want.z).powi(2))
                .sqrt();
        assert!(
            miss < 5e-3,
            "plan ends {:.2} mm from its random goal",
            miss * 1e3
        );
        goals.push(g);
    }
    assert!(
        goals.windows(2).all(|w| w[0] != w[1]),
        "goals differ: {goals:?}"
    );
    // The goal is drawn after the start: a draw kept both with and without goals has the
    // same start (a draw can be kept in one and not the other: its goal may be unreachable).
    let mut same = 0;
    for p in &aux.placements {
        if let Some(q) = plain.placements.iter().find(|q| q.trial == p.trial) {
            assert_eq!(
                [p.x, p.y, p.roll, p.yaw].map(f64::to_bits),
                [q.x, q.y, q.roll, q.yaw].map(f64::to_bits),
                "draw {}",
                p.trial
            );
            same += 1;
        }
    }
    assert!(same > 0, "no draw kept both with and without a goal");
    assert!(plain.placements.iter().all(|q| q.spec.is_none()));
}

/// Auxiliary goals in free space above the task's fixed part.
fn free(b: &fitbench::experiment::generalize::GoalBox) -> AuxGoals<'_> {
    AuxGoals {
        goal: Some(b),
        ..AuxGoals::default()
    }
}

/// Auxiliary placements with the fixed part moved ([`FixedBox`]): each moved part is on the
/// table within the box's offsets and turn, the goal moved with it (the same pose in the
/// part's frame), the draws repeat from the seed, and each plan ends inserted in its own
/// moved part: the reference's last point is within 5 mm of the moved goal's.
#[test]
fn auxiliary_placements_with_a_moved_fixed_part_insert_into_it() {
    use fitbench::experiment::generalize::{DEFAULT_FIXED_BOX, FixedBox};
    let fx = Fixture::new("peg", GpsConfig::default().samples);
    let (task, ctx) = (&fx.task, fx.ctx());
    let rect = PlacementRect::around_hard(&task.spec, DEFAULT_HALF_WIDTH_M).unwrap();
    let tree = SeedTree::new(23);
    let b: FixedBox = DEFAULT_FIXED_BOX;
    let goals = AuxGoals {
        fixed: Some(&b),
        goal: None,
    };
    let aux = sample_placements(&ctx, 3, &rect, goals, &tree).unwrap();
    let again = sample_placements(&ctx, 3, &rect, goals, &tree).unwrap();
    let f0 = task.spec.fixed.pose.to_isometry();
    let mut moved = Vec::new();
    for (p, q) in aux.placements.iter().zip(&again.placements) {
        let spec = p.spec.as_deref().expect("its own spec");
        assert_eq!(
            spec.fixed.pose.xyz.map(f64::to_bits),
            q.context(&ctx).spec.fixed.pose.xyz.map(f64::to_bits),
            "repeats from the seed"
        );
        let f = spec.fixed.pose.to_isometry();
        let d = f.translation.vector - f0.translation.vector;
        assert!(
            d.x.abs() <= b.half_xy && d.y.abs() <= b.half_xy,
            "offset {d:?}"
        );
        assert_eq!(d.z, 0.0, "the moved part stays on the table");
        let turn = (f0.rotation.inverse() * f.rotation).angle();
        assert!(turn <= b.yaw + 1e-12, "turned {turn} rad");
        assert_eq!(spec.goal, task.spec.goal, "the goal is in the part's frame");
        assert_eq!(p.geometry.fixed_true, f, "the physics puts the part there");
        // The plan ends inserted into the moved part, not the task's.
        let want = p.geometry.goal_true(spec) * nalgebra::Point3::from(spec.ee_points()[0]);
        let end = p.plan.reference.ee.last().unwrap();
        let end = nalgebra::Point3::new(end[0], end[1], end[2]);
        assert!(
            (end - want).norm() < 5e-3,
            "plan ends {:.2} mm from its goal",
            (end - want).norm() * 1e3
        );
        moved.push((f.translation.vector - f0.translation.vector).norm());
    }
    assert!(
        moved.iter().all(|&m| m > 1e-3),
        "every part moved: {moved:?}"
    );
}

/// One placement of the fixture's task (seed 5) and the arm's state layout.
/// The peg with its poses known exactly, as the generalization run knows them by default.
fn exact_peg() -> Fixture {
    let mut fx = Fixture::new("peg", 5);
    fx.task.spec.noise.fixed_pos_mm = 0.0;
    fx.task.spec.noise.fixed_rot_deg = 0.0;
    fx.task.spec.noise.grasp_pos_mm = 0.0;
    fx.task.spec.noise.grasp_rot_deg = 0.0;
    fx
}

fn one_placement(
    fx: &Fixture,
    ctx: &TrialContext<'_>,
) -> (
    Vec<fitbench::experiment::generalize::Placement>,
    fitbench::sim::StateLayout,
) {
    let rect = PlacementRect::around_hard(&fx.task.spec, DEFAULT_HALF_WIDTH_M).unwrap();
    let placements = sample_placements(ctx, 1, &rect, AuxGoals::default(), &SeedTree::new(5))
        .unwrap()
        .placements;
    (
        placements,
        fitbench::sim::StateLayout::new(fx.assets.robot.dof()),
    )
}

#[test]
fn cloning_data_draws_its_rollouts_at_the_configured_share_of_the_teachers_noise() {
    use fitbench::experiment::generalize::cloning_data;
    use fitbench::nn::DataConfig;
    // Without joint friction: dry friction absorbs the part of the torque noise below a
    // joint's breakaway value, so the velocities would not scale with the noise (measured
    // with the default friction: a ratio of 0.41 for half the noise).
    let fx = Fixture::frictionless("peg", 2);
    let ctx = fx.ctx();
    let (placements, layout) = one_placement(&fx, &ctx);
    let cancel = AtomicBool::new(false);
    let data = |rollouts: usize, noise_scale: f64| {
        let cfg = DataConfig {
            rollouts,
            noise_scale,
            ..DataConfig::default()
        };
        cloning_data(&ctx, &placements, layout, &cfg, &cancel, &mut |_| {})
            .unwrap()
            .0
    };
    // Noise scaled to 0: every rollout repeats the noise-free one, bit for bit.
    let still = data(2, 0.0);
    assert_eq!(still.rollouts.len(), 3, "the noise-free rollout and 2 more");
    assert_eq!(still.references.len(), 1);
    for r in &still.rollouts[1..] {
        assert_eq!(r.x, still.rollouts[0].x);
        assert_eq!(r.u, still.rollouts[0].u);
    }
    // The same noise paths at half and at full scale: after one control period the joint
    // velocities have moved by the torque noise times the inverse inertia, so half the
    // noise moves them half as far (to within the nonlinearity of one 50 ms period;
    // measured 0.50007 and 0.49999).
    let qd = layout.qd()..layout.qd() + layout.dof;
    let dev = |d: &fitbench::nn::BcData, s: usize| -> f64 {
        let (a, b) = (&d.rollouts[0].x[1], &d.rollouts[s].x[1]);
        qd.clone()
            .map(|j| (a[j] - b[j]).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let (half, full) = (data(2, 0.5), data(2, 1.0));
    assert_eq!(half.rollouts[0].x, full.rollouts[0].x, "the same teacher");
    for s in 1..3 {
        let ratio = dev(&half, s) / dev(&full, s);
        assert!(dev(&full, s) > 1e-4, "rollout {s}: the noise moves the arm");
        assert!((0.45..0.55).contains(&ratio), "rollout {s}: ratio {ratio}");
    }
}

/// A placement whose warm start already inserts the part keeps it as its teacher: no iLQG
/// iteration, and on the joint servo its labels are the warm start's zero corrections, at
/// every state its rollouts visit; without `warm_teachers`, iLQG takes at least one
/// iteration and its corrections are not zero.
#[test]
fn a_warm_start_that_succeeds_is_its_placements_teacher() {
    use fitbench::experiment::generalize::cloning_data;
    use fitbench::nn::DataConfig;
    let fx = exact_peg();
    let ctx = fx.ctx();
    let (placements, layout) = one_placement(&fx, &ctx);
    let cancel = AtomicBool::new(false);
    let run = |warm_teachers: bool| {
        let cfg = DataConfig {
            warm_teachers,
            ..DataConfig::default()
        };
        let (data, outcomes, _) =
            cloning_data(&ctx, &placements, layout, &cfg, &cancel, &mut |_| {}).unwrap();
        let largest = data
            .rollouts
            .iter()
            .flat_map(|r| r.u.iter().flatten())
            .fold(0.0f64, |m, u| m.max(u.abs()));
        (outcomes[0], largest)
    };
    let (warm, warm_u) = run(true);
    let (ilqg, ilqg_u) = run(false);
    eprintln!("warm start {warm:?}, largest label {warm_u}; iLQG {ilqg:?}, {ilqg_u}");
    assert!(
        ctx.gps.init.servo_omega > 0.0,
        "the default teachers run on the servo"
    );
    assert!(warm.success && warm.iterations == 0, "{warm:?}");
    assert_eq!(warm_u, 0.0, "the servo alone: no correction anywhere");
    assert!(ilqg.iterations >= 1, "{ilqg:?}");
    assert!(ilqg_u > 0.0, "iLQG's teacher corrects");
}

/// `polish_iterations`: after its first success a teacher goes on iterating and the
/// controller whose noisy rollouts succeed most is cloned: polishing raises that count
/// here, keeps the noise-free success and the data's shape; a value past the range names
/// the field.
#[test]
fn a_polished_teacher_succeeds_at_least_as_often_under_its_noise() {
    use fitbench::experiment::generalize::cloning_data;
    use fitbench::nn::DataConfig;
    let fx = Fixture::new("peg", 5);
    // On the 20 Hz warm start (no servo), whose noisy rollouts mostly fail on the peg.
    let mut gps = fx.gps.clone();
    gps.init.servo_omega = 0.0;
    let ctx = TrialContext {
        gps: &gps,
        max_iterations: 10,
        repeat: fitbench::gps::Repeat::NONE,
        ..fx.ctx()
    };
    let (placements, layout) = one_placement(&fx, &ctx);
    let cancel = AtomicBool::new(false);
    let run = |polish: usize| {
        let cfg = DataConfig {
            rollouts: 8,
            noise_scale: 1.0,
            polish_iterations: polish,
            warm_teachers: false,
        };
        let (data, outcomes, _) =
            cloning_data(&ctx, &placements, layout, &cfg, &cancel, &mut |_| {}).unwrap();
        (data, outcomes[0])
    };
    let (plain_data, plain) = run(0);
    let (polished_data, polished) = run(10);
    eprintln!("noisy successes: {plain:?} -> {polished:?}");
    assert!(plain.success, "the peg teacher succeeds: {plain:?}");
    assert!(polished.success, "{polished:?}");
    // Never fewer by construction; on this placement 10 iterations find a controller that
    // succeeds more (measured: 1 of 8 noisy rollouts before, 4 after), so the polishing ran.
    assert!(
        polished.rollouts.successes > plain.rollouts.successes,
        "{polished:?} against {plain:?}"
    );
    assert_eq!(polished.rollouts.total, 8);
    assert_eq!(polished_data.rollouts.len(), plain_data.rollouts.len());
    let bad = DataConfig {
        polish_iterations: 101,
        ..DataConfig::default()
    };
    let e = bad.validate().unwrap_err().to_string();
    assert!(e.contains("nn.data.polish_iterations"), "{e}");
}

#[test]
fn dagger_relabels_a_rollout_only_while_it_stays_within_the_teachers_trust_region() {
    use fitbench::experiment::generalize::trusted_prefix;
    use fitbench::sim::StateLayout;
    let layout = StateLayout::new(7);
    let o = layout.points();
    // The teacher's points at rest; the student's second point drifts 1 mm a step along y
    // and its third 0.5 mm a step along z (the largest of the three distances counts).
    let teacher: Vec<Vec<f64>> = (0..10).map(|_| vec![0.1; layout.dx()]).collect();
    let student: Vec<Vec<f64>> = (0..10)
        .map(|s| {
            let mut x = vec![0.1; layout.dx()];
            x[o + 4] += 1e-3 * s as f64;
            x[o + 8] += 0.5e-3 * s as f64;
            x
        })
        .collect();
    // Step s is s mm off: steps 0..=4 are within 4.9 mm, 0..=5 within 5.5 mm.
    assert_eq!(trusted_prefix(layout, &student, &teacher, 4.9), 5);
    assert_eq!(trusted_prefix(layout, &student, &teacher, 5.5), 6);
    assert_eq!(trusted_prefix(layout, &student, &teacher, 0.5), 1);
    // Radius 0 keeps every step both have; a shorter teacher bounds the prefix.
    assert_eq!(trusted_prefix(layout, &student, &teacher, 0.0), 10);
    assert_eq!(trusted_prefix(layout, &student, &teacher[..4], 100.0), 4);
    // q and qd do not count: a student whose joints differ but whose points agree is kept.
    let mut far_joints = teacher.clone();
    for x in &mut far_joints {
        x[0] += 1.0;
        x[layout.qd()] -= 2.0;
    }
    assert_eq!(trusted_prefix(layout, &far_joints, &teacher, 0.1), 10);
}

/// The arguments of a tiny generalization run through the binary (peg, one training and one
/// test placement, no pre-training, one iLQG iteration, no DAgger rounds, JSON): seconds, not
/// minutes. (The DAgger rounds are the library test's, above.)
pub const TINY_GENERALIZE: &[&str] = &[
    "experiment",
    "generalize",
    "--task",
    "peg",
    "--train",
    "1",
    "--test",
    "1",
    "--pretrain",
    "0",
    "--iterations",
    "1",
    "--dagger",
    "0",
    "--json",
];

/// `experiment generalize` through the binary knows the poses exactly by default and with
/// `--noise none` (every standard deviation 0 in the report, the placements the ones asked
/// for), draws them with the task's noise with `--noise task`, and a value other than task or
/// none is exit 2.
#[test]
fn the_generalize_command_knows_the_poses_exactly_unless_noise_task() {
    let dir = tempfile::tempdir().unwrap();
    let run = |noise: &[&str]| {
        let mut cmd = assert_cmd::Command::cargo_bin("fitbench").unwrap();
        cmd.args(["--quiet", "--sessions"])
            .arg(dir.path())
            .args(TINY_GENERALIZE)
            .args(noise);
        cmd.output().unwrap()
    };
    let noise_of = |args: &[&str]| {
        let out = run(args);
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["train"]["total"], 1);
        assert_eq!(v["test"]["total"], 1);
        [
            "fixed_pos_mm",
            "fixed_rot_deg",
            "grasp_pos_mm",
            "grasp_rot_deg",
        ]
        .map(|f| v["noise"][f].as_f64().unwrap())
    };
    assert_eq!(
        noise_of(&[]),
        [0.0; 4],
        "the default knows the poses exactly"
    );
    assert_eq!(noise_of(&["--noise", "none"]), [0.0; 4]);
    let task = noise_of(&["--noise", "task"]);
    assert!(
        task[0] > 0.0,
        "--noise task draws the peg's estimation error: {task:?}"
    );
    assert_eq!(run(&["--noise", "some"]).status.code(), Some(2));
}

/// `--pretrain-goals` reaches the workbench: the session records `moved` by default and
/// `free` when asked, the report counts the auxiliary teachers asked for and how many reached
/// their goals (at most all), and a name other than free, task or moved is exit 2 naming them.
#[test]
fn the_generalize_command_takes_where_the_auxiliary_references_end() {
    let dir = tempfile::tempdir().unwrap();
    // The tiny run with one auxiliary placement instead of none.
    let mut args: Vec<&str> = TINY_GENERALIZE.to_vec();
    let at = args.iter().position(|&a| a == "--pretrain").unwrap();
    args[at + 1] = "1";
    let run = |goals: &[&str]| {
        let mut cmd = assert_cmd::Command::cargo_bin("fitbench").unwrap();
        cmd.args(["--quiet", "--sessions"])
            .arg(dir.path())
            .args(&args)
            .args(goals);
        cmd.output().unwrap()
    };
    for (goals, recorded) in [
        (&[][..], "moved"),
        (&["--pretrain-goals", "free"][..], "free"),
    ] {
        let out = run(goals);
        assert!(
            out.status.success(),
            "{goals:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["pretrain_teacher"]["total"], 1, "{goals:?}");
        assert!(v["pretrain_teacher"]["successes"].as_u64().unwrap() <= 1);
        let id = v["session"].as_str().unwrap();
        let m: serde_json::Value = serde_json::from_slice(
            &std::fs::read(dir.path().join(id).join("manifest.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(m["params"]["pretrain_goals"], recorded, "{goals:?}");
    }
    let out = run(&["--pretrain-goals", "somewhere"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("moved"),
        "the error lists the choices"
    );
}

/// The entry offset counts only what is across the insertion direction: lagging 5 mm
/// behind along the line is 0, a 0.3 mm shift sideways of one point is 0.3 mm.
#[test]
fn the_entry_offset_is_across_the_insertion_line() {
    // Three points descending along -z from step 1 (the insertion stretch) to step 3.
    let at = |z: f64| {
        let mut p = [0.0; 9];
        for j in 0..3 {
            p[3 * j] = 0.01 * j as f64;
            p[3 * j + 2] = z;
        }
        p
    };
    let ee = [at(0.2), at(0.1), at(0.05), at(0.0)];
    // States of 2 + 9 values: two joint values, then the points.
    let state = |p: [f64; 9]| [&[7.0, -7.0][..], &p[..]].concat();
    let mut lag = at(0.105);
    let x: Vec<f64> = [at(0.2), lag, at(0.0), at(0.0)]
        .into_iter()
        .flat_map(state)
        .collect();
    assert!(entry_offset_mm(&ee, 1, &x, 11, 2).abs() < 1e-9);
    lag[3] += 3e-4;
    let x: Vec<f64> = [at(0.2), lag, at(0.0), at(0.0)]
        .into_iter()
        .flat_map(state)
        .collect();
    assert!((entry_offset_mm(&ee, 1, &x, 11, 2) - 0.3).abs() < 1e-9);
    // An entry past the reference's end, or states too short: 0, no panic.
    assert_eq!(entry_offset_mm(&ee, 4, &x, 11, 2), 0.0);
    assert_eq!(entry_offset_mm(&ee, 1, &x[..15], 11, 2), 0.0);
}

/// A tiny run on a task drafted by `new-task` names its protocol: the paper's with
/// `--protocol paper` (no state relabelled: one supervised step), fitbench's by default (the
/// DAgger rounds relabel), custom for anything else; and each placement the network fails is
/// listed with where it ended.
#[test]
fn a_tiny_run_on_a_drafted_task_reports_both_protocols() {
    let dir = tempfile::tempdir().unwrap();
    let bin = || {
        let mut c = assert_cmd::Command::cargo_bin("fitbench").unwrap();
        c.args(["--quiet", "--sessions"])
            .arg(dir.path().join("store"));
        c
    };
    let task = dir.path().join("square");
    let o = bin()
        .args(["new-task"])
        .arg(&task)
        .args(["--family", "square-sharp-c0.5-d30"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{o:?}");
    let task = task.join("task.toml");
    let run = |extra: &[&str], json: bool| {
        let mut c = bin();
        c.args(["experiment", "generalize", "--task"])
            .arg(&task)
            .args([
                "--train",
                "1",
                "--test",
                "1",
                "--pretrain",
                "1",
                "--iterations",
                "1",
            ])
            .args(extra);
        if json {
            c.arg("--json");
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{extra:?}: {o:?}");
        o.stdout
    };
    let doc = |extra: &[&str]| -> serde_json::Value {
        serde_json::from_slice(&run(extra, true)).unwrap()
    };
    let relabelled = |v: &serde_json::Value| {
        v["relabelled"]["training"].as_u64().unwrap()
            + v["relabelled"]["auxiliary"].as_u64().unwrap()
    };
    let paper = doc(&["--protocol", "paper"]);
    assert_eq!(paper["protocol"], "paper");
    assert_eq!(
        relabelled(&paper),
        0,
        "one supervised step relabels nothing"
    );
    let ours = doc(&[]);
    assert_eq!(ours["protocol"], "fitbench");
    assert_eq!(
        ours["mp_pd"]["placements"].as_array().unwrap().len(),
        ours["placements"].as_array().unwrap().len(),
        "the mp-pd baseline from the same placements"
    );
    assert!(relabelled(&ours) > 0, "the DAgger rounds relabel");
    assert_eq!(doc(&["--dagger", "1"])["protocol"], "custom");
    for p in ours["placements"].as_array().unwrap() {
        assert!(p["depth_mm"].as_f64().unwrap() >= 0.0);
    }
    let text = String::from_utf8(run(&["--protocol", "paper"], false)).unwrap();
    assert!(text.contains("Protocol: the paper's"), "{text}");
    assert!(text.lines().any(|l| l.starts_with("mp-pd ")), "{text}");
    let failed = [&paper["placements"], &paper["mp_pd"]["placements"]]
        .iter()
        .flat_map(|p| p.as_array().unwrap())
        .filter(|p| p["success"] == false)
        .count();
    assert_eq!(
        text.lines()
            .filter(|l| l.contains(" failed placement "))
            .count(),
        failed,
        "{text}"
    );
}

/// A network trained on one placement's data follows the plan it is given: in a cell whose
/// fixed part is moved 10 cm, given the plan of the placement it was trained on, it ends about
/// 10 cm from the goal; given the moved placement's own plan, it ends where that plan does.
/// So a network (or an evaluation) that ignored the plan input would fail this test.
#[test]
fn a_network_given_the_old_plan_misses_a_fixed_part_moved_10_cm() {
    use fitbench::experiment::generalize::{cloning_data, evaluate_on_plan, with_fixed_moved};
    use fitbench::nn::{DataConfig, Net, NetConfig, NetDType, train_bc};
    use fitbench::sim::SimConfig;
    let fx = exact_peg();
    let ctx = fx.ctx();
    let (placements, layout) = one_placement(&fx, &ctx);
    let cancel = AtomicBool::new(false);
    let (data, _, _) = cloning_data(
        &ctx,
        &placements,
        layout,
        &DataConfig::default(),
        &cancel,
        &mut |_| {},
    )
    .unwrap();
    let cfg = NetConfig {
        attention_hidden: vec![32],
        action_hidden: vec![64, 64],
        ..NetConfig::of_kind(NetKind::Attention)
    };
    let mut net = Net::new(&cfg, layout, NetDType::F32, &SeedTree::new(3)).unwrap();
    let bc = BcConfig {
        max_epochs: 60,
        ..BcConfig::default()
    };
    train_bc(&mut net, &data, &bc, &SeedTree::new(4), &mut |_| true).unwrap();
    let a = &placements[0];
    let b = with_fixed_moved(&ctx, a, 0.0, 0.10).unwrap();
    let sim = SimConfig::default();
    let run = |at, input| evaluate_on_plan(&ctx, &net, at, input, &sim, None).unwrap();
    let (own, old, new) = (run(a, a), run(&b, a), run(&b, &b));
    eprintln!(
        "trained placement {:.1} mm; moved 10 cm, old plan {:.1} mm, its own plan {:.1} mm",
        own.final_distance_mm, old.final_distance_mm, new.final_distance_mm
    );
    assert!(own.success, "the trained placement: {own:?}");
    assert!(
        !old.success && old.final_distance_mm > 80.0,
        "the old plan leads to the old goal, 10 cm away: {old:?}"
    );
    assert!(new.success, "the moved placement's own plan: {new:?}");
}
