//! The training loop on the simulated cell: it runs, counts rollouts, and is deterministic.

use fitbench::gps::{GpsConfig, Method, REHEARSALS, Trainer, TrialSetup, rehearse};
use fitbench::plan::Plan;
use fitbench::scene::{TaskAssets, TrialGeometry, load_assets};
use fitbench::seed::SeedTree;
use fitbench::task::LoadedTask;

/// Trial 0 of the built-in peg from its easy start on root seed `seed`: what a
/// [`TrialSetup`] borrows.
struct PegTrial {
    task: LoadedTask,
    assets: TaskAssets,
    trial: TrialGeometry,
    plan: Plan,
    pose: nalgebra::Isometry3<f64>,
    tree: SeedTree,
}

impl PegTrial {
    fn new(seed: u64) -> PegTrial {
        let task = LoadedTask::load("peg").unwrap();
        let assets = load_assets(&task).unwrap();
        let tree = SeedTree::new(seed);
        let trial = TrialGeometry::sample(&task.spec, &assets.robot, &tree, 0);
        let plan = crate::sim_common::trial_plan(&task, &assets, "easy", &trial, tree);
        let pose = task.spec.starts["easy"].pose.to_isometry();
        PegTrial {
            task,
            assets,
            trial,
            plan,
            pose,
            tree,
        }
    }

    fn setup(&self) -> TrialSetup<'_> {
        TrialSetup {
            assets: &self.assets,
            spec: &self.task.spec,
            trial: &self.trial,
            start_pose: &self.pose,
            plan: &self.plan,
            tree: &self.tree,
            trial_index: 0,
        }
    }
}

fn trainer(method: Method, seed: u64) -> Trainer {
    Trainer::new(&PegTrial::new(seed).setup(), method, GpsConfig::default()).unwrap()
}

#[test]
fn the_pd_warm_start_tracks_the_plan_down_into_the_hole() {
    let t = trainer(Method::MpIlqg, 1);
    let e = t.evaluate().unwrap();
    eprintln!(
        "PD warm start, peg easy: final distance {:.2} mm, depth {:.2} mm, success {}",
        e.final_distance_mm, e.depth_mm, e.success
    );
    // Tracking the plan from 25 mm above the hole must at least enter it.
    assert!(e.depth_mm > 5.0, "depth {} mm", e.depth_mm);
}

#[test]
fn iterations_count_rollouts_and_repeat_bit_for_bit() {
    let mut a = trainer(Method::MpIlqg, 2);
    let mut b = trainer(Method::MpIlqg, 2);
    for _ in 0..2 {
        let ra = a.iterate().unwrap();
        let rb = b.iterate().unwrap();
        assert_eq!(ra.cost.to_bits(), rb.cost.to_bits());
        assert_eq!(
            ra.final_distance_mm.to_bits(),
            rb.final_distance_mm.to_bits()
        );
        assert!(ra.kl.is_finite() && ra.eta.is_finite() && ra.cost.is_finite());
    }
    assert_eq!(a.rollouts(), 10);
    let ca = a.controller();
    let cb = b.controller();
    assert_eq!(ca, cb);
}

/// Polishing after the first success keeps a controller whose noise-free rollout succeeds,
/// with the training state that produced it: of the successful controllers it rehearsed, the
/// one rehearsed best; every rollout it drew, rehearsals too, is counted.
#[test]
fn polishing_keeps_the_successful_controller_rehearsed_best() {
    let peg = PegTrial::new(1);
    let setup = peg.setup();
    let mut t = Trainer::new(&setup, Method::MpIlqg, GpsConfig::default()).unwrap();
    let first = fitbench::experiment::train_until_success(&mut t, 20, &mut |_, _| true)
        .unwrap()
        .0
        .expect("the peg's easy start succeeds within 20 iterations");
    let start = t.iterations.len();
    // Each candidate rehearsed: its iterations and its successes, in order.
    let mut scores = Vec::new();
    let mut rehearse = |tr: &Trainer, k: u64| {
        let r = rehearse(&setup, tr.controller(), k)?;
        scores.push((tr.iterations.len(), r.successes));
        Ok(r)
    };
    let polish = t
        .polish(5, &mut rehearse, &mut |_| true)
        .unwrap()
        .expect("a successful controller is polished");
    assert!(t.last_eval.as_ref().unwrap().success);
    assert_eq!(t.iterations.len() as u64, polish.kept_iterations);
    assert_eq!(polish.rehearsals, REHEARSALS);
    assert!(polish.iterations <= 5);
    assert_eq!(scores[0].0, start);
    let best = scores.iter().map(|s| s.1).max().unwrap();
    assert_eq!(polish.rehearsal_successes, best);
    let kept = scores.iter().find(|s| s.1 == best).unwrap();
    assert_eq!(kept.0 as u64, polish.kept_iterations);
    if best < REHEARSALS {
        assert_eq!(
            polish.iterations, 5,
            "stops early only at a perfect rehearsal"
        );
    }
    assert_eq!(
        polish.rollouts,
        5 * polish.iterations + REHEARSALS * scores.len() as u64
    );
    assert_eq!(t.rollouts(), first + 5 * (kept.0 - start) as u64);
    let mut none = |_: &Trainer, _: u64| -> Result<_, fitbench::gps::TrainError> { unreachable!() };
    assert!(t.polish(0, &mut none, &mut |_| true).unwrap().is_none());
}

/// The warm start run as a joint servo (`init.servo_omega` at the mp-pd baseline's stiffness)
/// adds no torque of its own until it learns: its noise-free rollout is the baseline's state
/// for state, bit for bit; the iterations' controllers keep the servo, and an exploration
/// draw moves the arm as the warm start's does (the variance scaled by the servo's stiffness).
#[test]
fn a_servoed_warm_start_is_the_joint_pd_until_it_learns() {
    use fitbench::control::Noise;
    use fitbench::gps::{MP_PD_OMEGA, mp_pd_rollout, warm_start_g};
    use fitbench::sim::{SimError, rollout, rollout_pushed};
    use nalgebra::Vector3;
    let peg = PegTrial::new(3);
    let setup = peg.setup();
    let spec = &peg.task.spec;
    let mut cfg = GpsConfig::default();
    cfg.init.servo_omega = MP_PD_OMEGA;
    let mut t = Trainer::new(&setup, Method::MpIlqg, cfg.clone()).unwrap();
    let c = t.controller();
    let servo = c.servo.clone();
    assert!(servo.is_some());
    assert!(c.k_mat.iter().all(|k| k.iter().all(|v| *v == 0.0)));
    assert!(c.k_vec.iter().all(|k| k.iter().all(|v| *v == 0.0)));
    let mut unservoed = GpsConfig::default();
    unservoed.init.servo_omega = 0.0;
    let plain = Trainer::new(&setup, Method::MpIlqg, unservoed).unwrap();
    let ratio = (MP_PD_OMEGA * MP_PD_OMEGA / spec.controller.kp).powi(2);
    let (a, b) = (c.cov[0][(0, 0)], plain.controller().cov[0][(0, 0)]);
    assert!((a / b - ratio).abs() < 1e-9 * ratio, "{a} / {b}");
    let e = t.evaluate().unwrap();
    let g = warm_start_g(&peg.assets, spec, t.cell());
    let pd = mp_pd_rollout(t.cell(), &peg.plan, &g, None).unwrap();
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&e.x), bits(&pd.x));
    assert_eq!(
        e.final_distance_mm.to_bits(),
        pd.final_distance_mm.to_bits()
    );
    // Pushed by no force, the servoed controller runs as it does unpushed; a servo of another
    // arm's size is an error, not a panic.
    let (c, horizon) = (t.controller().clone(), peg.plan.reference.q.len());
    let quiet = Noise::zeros(horizon, c.du);
    let pushed = rollout_pushed(t.cell(), &c, &quiet, horizon, &|_| Vector3::zeros()).unwrap();
    assert_eq!(bits(&pushed.x), bits(&e.x));
    let mut wrong = c.clone();
    if let Some(sv) = wrong.servo.as_mut() {
        sv.kp.pop();
    }
    assert!(matches!(
        rollout(t.cell(), &wrong, &quiet, horizon),
        Err(SimError::Input(_))
    ));
    assert!(matches!(
        rollout_pushed(t.cell(), &wrong, &quiet, horizon, &|_| Vector3::zeros()),
        Err(SimError::Input(_))
    ));
    t.iterate().unwrap();
    assert_eq!(t.controller().servo, servo);
    // The ablations without the PD warm start get no servo.
    let ilqg = Trainer::new(&setup, Method::Ilqg, cfg).unwrap();
    assert!(ilqg.controller().servo.is_none());
}
