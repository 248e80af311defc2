//! The iLQG iteration on a synthetic arm-like linear system, and the initial controllers.

use fitbench::control::{LinearGaussian, Policy};
use fitbench::gps::{
    Cost, GpsConfig, IlqgState, InitConfig, SyntheticSystem, bench_ilqg, init_lqr, init_pd,
};
use fitbench::seed::SeedTree;
use nalgebra::DVector;

/// The synthetic 7-joint system, the default configuration and the standard cost to a goal
/// 5 cm off its start points, over `horizon` steps.
fn synthetic_problem(tree: SeedTree, horizon: usize) -> (SyntheticSystem, GpsConfig, Cost) {
    let sys = SyntheticSystem::new(7, 0.05, 1e-3, tree);
    let cfg = GpsConfig::default();
    let goal: Vec<f64> = sys
        .x0
        .rows(sys.layout.points(), 9)
        .iter()
        .map(|v| v + 0.05)
        .collect();
    let cost = Cost::standard(sys.layout, &cfg.cost, &goal, horizon).unwrap();
    (sys, cfg, cost)
}

/// [`synthetic_problem`] with a fresh iLQG state and the PD warm start holding the start.
fn fresh_run(
    tree: SeedTree,
    horizon: usize,
) -> (SyntheticSystem, GpsConfig, Cost, IlqgState, LinearGaussian) {
    let (sys, cfg, cost) = synthetic_problem(tree, horizon);
    let state = IlqgState::new(cfg.clone(), tree).unwrap();
    let ctrl = init_pd(sys.x0.as_slice(), 7, horizon, &cfg.init).unwrap();
    (sys, cfg, cost, state, ctrl)
}

fn run(seed: u64, iterations: usize) -> Vec<fitbench::gps::IterationInfo> {
    let tree = SeedTree::new(seed);
    let horizon = 40;
    let (sys, cfg, cost, mut state, mut ctrl) = fresh_run(tree, horizon);
    let mut infos = vec![];
    for i in 0..iterations {
        let samples = sys.rollouts(&ctrl, cfg.samples, tree, i as u64).unwrap();
        let (next, info) = state.iterate(&samples, &cost, &ctrl).unwrap();
        assert!(fitbench::gps::is_finite(&next));
        infos.push(info);
        ctrl = next;
    }
    // Cost of the final controller's samples.
    let samples = sys.rollouts(&ctrl, cfg.samples, tree, 99).unwrap();
    let q = fitbench::gps::quadratise(&cost, &samples).unwrap();
    let mut last = infos[iterations - 1];
    last.cost = q.mean_cost();
    last.iteration = iterations;
    infos.push(last);
    infos
}

/// iLQG lowers the sampled cost on a system it can model exactly, meets its KL bounds, adapts
/// the step from the second iteration, and is deterministic in the seed.
#[test]
fn ilqg_improves_the_cost_and_is_deterministic() {
    let infos = run(3, 6);
    let first = infos[0].cost;
    let final_cost = infos.last().unwrap().cost;
    for i in &infos {
        eprintln!(
            "iteration {}: cost {:.3} kl {:.3}/{:.3} eta {:.3e} step_mult {:.3} rounds {} em {}",
            i.iteration, i.cost, i.kl, i.kl_target, i.eta, i.step_mult, i.rounds, i.em_iterations
        );
    }
    assert!(
        final_cost < first - 0.2 * first.abs(),
        "cost {first} -> {final_cost}: {infos:#?}"
    );
    for (i, info) in infos.iter().take(6).enumerate() {
        assert!(
            info.kl <= 1.1 * info.kl_target || !info.converged,
            "{info:?}"
        );
        assert_eq!(info.predicted_improvement.is_some(), i > 0);
    }
    assert!(
        infos.iter().take(6).filter(|i| i.converged).count() >= 5,
        "{infos:#?}"
    );
    assert!(
        infos[1..6].iter().any(|i| i.step_mult != 1.0),
        "step size adapts"
    );
    let again = run(3, 6);
    for (a, b) in infos.iter().zip(&again) {
        assert_eq!(a.cost.to_bits(), b.cost.to_bits());
        assert_eq!(a.eta.to_bits(), b.eta.to_bits());
    }
}

#[test]
fn init_pd_holds_the_start() {
    let cfg = InitConfig::default();
    let x0: Vec<f64> = (0..32).map(|i| 0.1 * i as f64).collect();
    let c = init_pd(&x0, 7, 10, &cfg).unwrap();
    let mut u = vec![1.0; 7];
    c.act(3, &x0, &[0.0; 7], &mut u);
    assert!(u.iter().all(|v| v.abs() < 1e-12), "{u:?}");
    assert_eq!(c.k_mat[0][(2, 2)], -10.0);
    assert!((c.k_mat[0][(2, 9)] + 0.1).abs() < 1e-15);
    assert_eq!(c.k_mat[0][(2, 20)], 0.0);
    assert_eq!(c.cov[5][(1, 1)], cfg.initial_variance);
    // A joint displaced by +0.1 rad is pushed back with -g * 0.1 = -1 N m.
    let mut x = x0.clone();
    x[4] += 0.1;
    c.act(0, &x, &[0.0; 7], &mut u);
    assert!((u[4] + 1.0).abs() < 1e-12);
}

/// init_lqr holds the start (zero mean action at x0) and its closed loop on the guessed
/// double-integrator dynamics pulls a displaced joint back.
#[test]
fn init_lqr_stabilises_the_guessed_dynamics() {
    let cfg = InitConfig::default();
    let acc: Vec<f64> = fitbench::gps::config::PR2_TORQUE_SCALE
        .iter()
        .map(|s| 1.0 / s)
        .collect();
    // At rest (qd = 0): holding q0 is then feasible.
    let x0: Vec<f64> = (0..32)
        .map(|i| {
            if (7..14).contains(&i) {
                0.0
            } else {
                0.05 * i as f64
            }
        })
        .collect();
    let dt = 0.05;
    let horizon = 60;
    let c = init_lqr(&x0, &acc, horizon, dt, &cfg).unwrap();
    let mut u = vec![0.0; 7];
    for t in [0, 30, horizon - 1] {
        c.act(t, &x0, &[0.0; 7], &mut u);
        assert!(u.iter().all(|v| v.abs() < 1e-9), "t={t}: {u:?}");
    }
    let mut x = DVector::from_column_slice(&x0);
    x[0] += 0.2;
    let d0 = 0.2;
    for t in 0..horizon {
        c.act(t, x.as_slice(), &[0.0; 7], &mut u);
        for i in 0..7 {
            let a = acc[i] * u[i];
            x[i] += dt * x[7 + i] + dt * dt * a;
            x[7 + i] += dt * a;
        }
    }
    assert!(
        (x[0] - x0[0]).abs() < 0.5 * d0,
        "joint 0 still off by {}",
        x[0] - x0[0]
    );
    for t in 0..horizon {
        assert!(c.cov[t].clone().cholesky().is_some());
    }
}

#[test]
fn bench_report_is_complete() {
    let r = bench_ilqg(SeedTree::new(1), 5).unwrap();
    eprintln!("bench ilqg: {}", serde_json::to_string(&r).unwrap());
    assert!(r.fit_ms > 0.0 && r.optimise_ms > 0.0 && r.iteration_ms >= r.fit_ms);
    assert!(r.rounds >= 1);
    let json = serde_json::to_value(r).unwrap();
    for k in ["fit_ms", "optimise_ms", "iteration_ms"] {
        assert!(json[k].is_number(), "{k}");
    }
}

/// The network term of a guided-policy-search step is the quadratic it claims to be:
/// `0.5 y^T dC y + y^T dc + dcc = w/2 (u - K x - k)^T P (u - K x - k)` at arbitrary
/// y = [x; u], for a controller with random gains, offsets and covariances.
#[test]
fn the_policy_penalty_is_the_weighted_squared_distance_to_the_policy() {
    use fitbench::control::LinearGaussian;
    use fitbench::gps::QuadCost;
    use nalgebra::DMatrix;
    use rand::Rng as _;
    let (t, dx, du) = (3, 6, 2);
    let mut rng = SeedTree::new(8).rng(fitbench::seed::Purpose::Misc, &[]);
    let mut r = || rng.random_range(-1.0..1.0);
    let k_mat: Vec<DMatrix<f64>> = (0..t)
        .map(|_| DMatrix::from_fn(du, dx, |_, _| r()))
        .collect();
    let k_vec: Vec<DVector<f64>> = (0..t).map(|_| DVector::from_fn(du, |_, _| r())).collect();
    let cov: Vec<DMatrix<f64>> = (0..t)
        .map(|_| {
            let a = DMatrix::from_fn(du, du, |_, _| r());
            &a * a.transpose() + DMatrix::identity(du, du) * 0.1
        })
        .collect();
    let pol = LinearGaussian::new(k_mat, k_vec, cov).unwrap();
    let n = dx + du;
    let mut q = QuadCost {
        c_mat: vec![DMatrix::zeros(n, n); t],
        c_vec: vec![DVector::zeros(n); t],
        cc: vec![0.0; t],
        sample_costs: vec![1.5],
    };
    let w = 0.37;
    q.add_policy_penalty(&pol, w).unwrap();
    assert_eq!(
        q.sample_costs,
        vec![1.5],
        "the task's own objective is left alone"
    );
    for step in 0..t {
        assert!((&q.c_mat[step] - q.c_mat[step].transpose()).amax() < 1e-15);
        for _ in 0..5 {
            let y = DVector::from_fn(n, |_, _| r());
            let model = 0.5 * y.dot(&(&q.c_mat[step] * &y)) + y.dot(&q.c_vec[step]) + q.cc[step];
            let res = y.rows(dx, du) - &pol.k_mat[step] * y.rows(0, dx) - &pol.k_vec[step];
            let direct = 0.5 * w * res.dot(&(&pol.inv_cov[step] * &res));
            assert!(
                (model - direct).abs() < 1e-12 * (1.0 + direct),
                "{model} vs {direct}"
            );
        }
    }
    let short = fitbench::gps::zero_controller(t - 1, dx, du);
    assert!(
        q.add_policy_penalty(&short, w).is_err(),
        "a horizon mismatch is an error"
    );
}

/// A guided-policy-search step on a system iLQG models exactly: with the network term of a
/// policy (the sampling controller with every offset shifted by 1 N m) in the cost, the new
/// controller ends much closer to that policy than the plain step's, and still within its
/// KL bound of the sampling controller.
#[test]
fn a_step_with_the_policy_term_moves_toward_the_policy_within_its_kl_bound() {
    use fitbench::gps::TrajOptWorkspace;
    use fitbench::gps::traj_opt::{forward_pass, kl_divergence};
    let tree = SeedTree::new(5);
    let horizon = 40;
    let (sys, cfg, cost) = synthetic_problem(tree, horizon);
    let ctrl = init_pd(sys.x0.as_slice(), 7, horizon, &cfg.init).unwrap();
    let mut policy = ctrl.clone();
    for k in &mut policy.k_vec {
        k.add_scalar_mut(1.0);
    }
    let samples = sys.rollouts(&ctrl, cfg.samples, tree, 0).unwrap();
    let mut toward_state = IlqgState::new(cfg.clone(), tree).unwrap();
    let mut plain_state = toward_state.clone();
    let mut fitted = toward_state.fit(&samples, &cost, &ctrl).unwrap();
    let dynamics = fitted.dynamics.clone();
    fitted.quad.add_policy_penalty(&policy, 10.0).unwrap();
    let (toward, info) = toward_state.update(fitted, &ctrl).unwrap();
    let fitted = plain_state.fit(&samples, &cost, &ctrl).unwrap();
    let (plain, _) = plain_state.update(fitted, &ctrl).unwrap();
    let kl_to_policy = |c: &fitbench::control::LinearGaussian| {
        let mut ws = TrajOptWorkspace::new(horizon, c.dx, c.du);
        forward_pass(c, &dynamics, &mut ws);
        kl_divergence(c, &policy, &mut ws)
    };
    let (kt, kp) = (kl_to_policy(&toward), kl_to_policy(&plain));
    eprintln!(
        "KL to the policy: sampling controller {:.3}, step with the term {kt:.3}, plain step {kp:.3}; KL to the sampling controller {:.3} (bound {:.3})",
        kl_to_policy(&ctrl),
        info.kl,
        info.kl_target
    );
    assert!(
        info.converged && info.kl <= 1.1 * info.kl_target,
        "{info:?}"
    );
    assert!(kt < 0.5 * kp, "with the term {kt}, plain {kp}");
}

/// The predicted and actual improvements of every iteration are their definitions: the
/// previous controller's Laplace estimate under the previous fit less the sampling
/// controller's under the previous fit (predicted), and less the sampling controller's under
/// the new fit (actual), each computed afresh here, bit for bit, though the state takes
/// them from the estimates its earlier updates already made.
#[test]
fn improvements_are_the_estimates_of_their_definition() {
    use fitbench::gps::{TrajOptWorkspace, estimate_cost};
    let tree = SeedTree::new(13);
    let horizon = 30;
    let (sys, _, cost, mut state, mut ctrl) = fresh_run(tree, horizon);
    let mut ws = TrajOptWorkspace::new(horizon, 32, 7);
    let mut prev: Option<(LinearGaussian, fitbench::gps::Fitted)> = None;
    let mut checked = 0;
    for i in 0..5 {
        let samples = sys.rollouts(&ctrl, 5, tree, i).unwrap();
        let fitted = state.fit(&samples, &cost, &ctrl).unwrap();
        let expected = prev.as_ref().map(|(pc, pf)| {
            let prev_obj = estimate_cost(pc, &pf.dynamics, &pf.quad, &mut ws);
            let new_pred = estimate_cost(&ctrl, &pf.dynamics, &pf.quad, &mut ws);
            let new_act = estimate_cost(&ctrl, &fitted.dynamics, &fitted.quad, &mut ws);
            (prev_obj - new_pred, prev_obj - new_act)
        });
        let kept = fitted.clone();
        let (next, info) = state.update(fitted, &ctrl).unwrap();
        let got = info.predicted_improvement.zip(info.actual_improvement);
        assert_eq!(
            got.map(|(p, a)| (p.to_bits(), a.to_bits())),
            expected.map(|(p, a)| (p.to_bits(), a.to_bits())),
            "iteration {i}: {got:?} against {expected:?}"
        );
        checked += usize::from(got.is_some());
        prev = Some((ctrl, kept));
        ctrl = next;
    }
    assert_eq!(checked, 4);
}

/// The step-size estimates made during the fit (beside the EM) and the bound computed beside
/// the first round of the eta search give the same step as computing everything in order:
/// an update given another controller than the fit's recomputes the estimates, and equals
/// the update of a state whose fit saw that controller; and `optimise_overlapped` equals
/// `optimise` with the bound given.
#[test]
fn overlapped_estimates_and_bound_give_the_sequential_step() {
    use fitbench::gps::TrajOptWorkspace;
    use fitbench::gps::traj_opt::{optimise, optimise_overlapped};
    let tree = SeedTree::new(9);
    let horizon = 30;
    let (sys, cfg, cost, mut state, mut ctrl) = fresh_run(tree, horizon);
    for i in 0..2 {
        let s = sys.rollouts(&ctrl, 5, tree, i).unwrap();
        ctrl = state.iterate(&s, &cost, &ctrl).unwrap().0;
    }
    let samples = sys.rollouts(&ctrl, 5, tree, 2).unwrap();
    let mut other = ctrl.clone();
    for k in &mut other.k_vec {
        k.add_scalar_mut(0.01);
    }
    // Fit with `ctrl`, update with `other`: the estimates must be redone for `other`.
    let mut a = state.clone();
    let fitted = a.fit(&samples, &cost, &ctrl).unwrap();
    let (ca, ia) = a.update(fitted, &other).unwrap();
    let mut b = state.clone();
    let fitted = b.fit(&samples, &cost, &other).unwrap();
    let (cb, ib) = b.update(fitted, &other).unwrap();
    assert!(ia.predicted_improvement.is_some());
    assert_eq!(
        ia.predicted_improvement.map(f64::to_bits),
        ib.predicted_improvement.map(f64::to_bits)
    );
    assert_eq!(ia.step_mult.to_bits(), ib.step_mult.to_bits());
    assert_eq!(ca.k_vec, cb.k_vec);
    assert_eq!(ca.k_mat, cb.k_mat);
    // The eta search with the bound computed beside its first round.
    let mut c = state.clone();
    let fitted = c.fit(&samples, &cost, &ctrl).unwrap();
    let target = 0.2 * horizon as f64;
    let (mut e1, mut e2) = (c.eta, c.eta);
    let mut ws = TrajOptWorkspace::new(horizon, 32, 7);
    let (n1, o1) = optimise(
        &fitted.quad,
        &fitted.dynamics,
        &ctrl,
        &mut e1,
        target,
        &cfg,
        &mut ws,
    )
    .unwrap();
    let (n2, o2, extra) = optimise_overlapped(
        &fitted.quad,
        &fitted.dynamics,
        &ctrl,
        &mut e2,
        || (target, 42),
        &cfg,
        &mut ws,
    )
    .unwrap();
    assert_eq!(extra, 42);
    assert_eq!((o1.kl.to_bits(), o1.rounds), (o2.kl.to_bits(), o2.rounds));
    assert_eq!(e1.to_bits(), e2.to_bits());
    assert_eq!(n1.k_mat, n2.k_mat);
    assert_eq!(n1.k_vec, n2.k_vec);
}
