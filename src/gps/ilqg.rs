//! The iLQG iteration state carried across iterations, the step-size rule, and the
//! `fitbench bench ilqg` measurement on synthetic samples.

use std::time::Instant;

use nalgebra::{DMatrix, DVector};
use rand_distr::{Distribution, StandardNormal};

use super::config::GpsConfig;
use super::controller::init_pd;
use super::cost::{Cost, QuadCost, quadratise};
use super::dynamics::{DynamicsPrior, LinearDynamics, fit_dynamics};
use super::traj_opt::{TrajOptWorkspace, forward_pass, optimise_overlapped};
use super::{GpsError, Samples};
use crate::control::{LinearGaussian, Policy};
use crate::seed::{Purpose, SeedTree};
use crate::sim::StateLayout;

/// The Laplace estimate of the expected total cost of `ctrl` under `dynamics`, with the cost
/// model `quad`: `sum_t cc_t + 0.5 tr(C_t S_t) + 0.5 mu_t^T C_t mu_t + mu_t^T c_t` over the
/// forward-pass moments (reference `estimate_cost`).
pub fn estimate_cost(
    ctrl: &LinearGaussian,
    dynamics: &LinearDynamics,
    quad: &QuadCost,
    ws: &mut TrajOptWorkspace,
) -> f64 {
    forward_pass(ctrl, dynamics, ws);
    expected_cost(quad, ws)
}

/// The Laplace estimate of [`estimate_cost`] over the moments of the last forward pass in
/// `ws`.
fn expected_cost(quad: &QuadCost, ws: &TrajOptWorkspace) -> f64 {
    let mut total = 0.0;
    for t in 0..quad.c_mat.len().min(ws.mu.len()) {
        let (c, cv, mu, s) = (&quad.c_mat[t], &quad.c_vec[t], &ws.mu[t], &ws.sigma[t]);
        let tr = super::linalg::dot(c.as_slice(), s.as_slice());
        let n = mu.len();
        let mut cmu = 0.0;
        for (j, cj) in c.as_slice().chunks_exact(n.max(1)).enumerate() {
            cmu += super::linalg::dot(cj, mu.as_slice()) * mu[j];
        }
        total += quad.cc[t] + 0.5 * tr + 0.5 * cmu + mu.dot(cv);
    }
    total
}

/// The new step multiplier from predicted and actual improvement (reference
/// `_set_new_mult`): `mult = predicted / (2 max(1e-4, predicted - actual))` clipped to
/// [min_mult_change, max_mult_change], then `step_mult * mult` clipped to [min_step_mult,
/// max_step_mult].
pub fn step_mult_update(step_mult: f64, predicted: f64, actual: f64, cfg: &GpsConfig) -> f64 {
    let mut mult = predicted / (2.0 * (predicted - actual).max(1e-4));
    if !mult.is_finite() {
        mult = cfg.min_mult_change;
    }
    let mult = mult.clamp(cfg.min_mult_change, cfg.max_mult_change);
    (step_mult * mult).clamp(cfg.min_step_mult, cfg.max_step_mult)
}

/// What one [`IlqgState::iterate`] did (all deterministic; no timings).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct IterationInfo {
    /// Iteration index (0-based).
    pub iteration: usize,
    /// Mean total cost of the samples given to this iteration.
    pub cost: f64,
    /// KL(new || previous controller) of the update.
    pub kl: f64,
    /// KL bound epsilon = kl_step * step_mult * T.
    pub kl_target: f64,
    /// Final eta.
    pub eta: f64,
    /// Step multiplier used for this update.
    pub step_mult: f64,
    /// Rounds of the eta search.
    pub rounds: usize,
    /// Whether the eta search met its tolerance.
    pub converged: bool,
    /// Predicted improvement (Laplace), None at the first iteration.
    pub predicted_improvement: Option<f64>,
    /// Actual improvement (Laplace), None at the first iteration.
    pub actual_improvement: Option<f64>,
    /// EM iterations of the prior update.
    pub em_iterations: usize,
}

/// The models fitted from one iteration's samples.
#[derive(Debug, Clone)]
pub struct Fitted {
    /// The dynamics fit.
    pub dynamics: LinearDynamics,
    /// The quadratic cost model.
    pub quad: QuadCost,
    /// EM iterations of the prior update.
    pub em_iterations: usize,
    /// The prior update's work: its EM's floating-point operations
    /// ([`super::gmm::Gmm::em_flops`]) and its wall-clock time (s), for `bench ilqg`'s rate.
    pub em_work: (u64, f64),
    /// The step-size estimates that need only the previous iteration, made during the fit.
    estimates: Option<PrevEstimates>,
}

/// The two Laplace estimates under the previous iteration's dynamics and cost model: of the
/// previous controller, and of the controller that drew the new samples (identified by
/// [`fingerprint`], so [`IlqgState::update`] recomputes them if given another).
#[derive(Debug, Clone, Copy)]
struct PrevEstimates {
    prev_obj: f64,
    new_pred: f64,
    fingerprint: u64,
}

/// A hash of the bits of a controller's gains, offsets and covariances (what a Laplace
/// estimate reads).
fn fingerprint(c: &LinearGaussian) -> u64 {
    let mut h: u64 =
        0xcbf2_9ce4_8422_2325 ^ ((c.t as u64) << 32 | (c.dx as u64) << 16 | c.du as u64);
    let mut mix = |v: f64| {
        h = (h ^ v.to_bits())
            .wrapping_mul(0x0000_0100_0000_01b3)
            .rotate_left(29);
    };
    for t in 0..c.t {
        c.k_mat[t].iter().for_each(|&v| mix(v));
        c.k_vec[t].iter().for_each(|&v| mix(v));
        c.cov[t].iter().for_each(|&v| mix(v));
    }
    h
}

/// The previous iteration, when the step-size estimates apply to it: the same horizon and
/// state dimension.
fn comparable(prev: &Option<PrevIteration>, horizon: usize, dx: usize) -> Option<&PrevIteration> {
    prev.as_ref()
        .filter(|p| p.ctrl.t == horizon && p.dynamics.dx == dx)
}

#[derive(Debug, Clone)]
struct PrevIteration {
    ctrl: LinearGaussian,
    dynamics: LinearDynamics,
    quad: QuadCost,
    /// The Laplace estimate of `ctrl` under `dynamics` and `quad`, when the update made it
    /// (from the second iteration): the next iteration's `prev_obj`.
    obj: Option<f64>,
    /// The [`fingerprint`] and Laplace estimate under `dynamics` and `quad` of the controller
    /// the update returned, from the eta search's last forward pass: the next iteration's
    /// `new_pred` when that controller drew its samples.
    next: Option<(u64, f64)>,
}

impl PrevIteration {
    /// The two estimates under this iteration's fit for `controller`, the controller after
    /// it: each one the update already made is taken, the others are computed (in
    /// parallel, in `ws_a` and `ws_b`).
    fn estimates(
        &self,
        controller: &LinearGaussian,
        ws_a: &mut TrajOptWorkspace,
        ws_b: &mut TrajOptWorkspace,
    ) -> PrevEstimates {
        let fingerprint = fingerprint(controller);
        let pred = self.next.filter(|n| n.0 == fingerprint).map(|n| n.1);
        let prev_obj = || {
            self.obj
                .unwrap_or_else(|| estimate_cost(&self.ctrl, &self.dynamics, &self.quad, ws_a))
        };
        let new_pred =
            || pred.unwrap_or_else(|| estimate_cost(controller, &self.dynamics, &self.quad, ws_b));
        let (prev_obj, new_pred) = rayon::join(prev_obj, new_pred);
        PrevEstimates {
            prev_obj,
            new_pred,
            fingerprint,
        }
    }
}

/// Everything an iLQG run carries from one iteration to the next: eta, the step multiplier,
/// the dynamics prior, the previous controller and fit, and the optimiser's workspace.
#[derive(Debug, Clone)]
pub struct IlqgState {
    cfg: GpsConfig,
    /// Lagrange multiplier of the KL constraint, the start of the next search.
    pub eta: f64,
    /// Step multiplier of the KL bound.
    pub step_mult: f64,
    prior: DynamicsPrior,
    prev: Option<PrevIteration>,
    /// The optimiser's workspace and two more for the step-size estimates, which run
    /// concurrently (resized on first use).
    ws: [TrajOptWorkspace; 3],
    iteration: usize,
}

impl IlqgState {
    /// A fresh state (eta = eta_init, step_mult = 1); EM draws from `seed`'s `Purpose::Gmm`.
    pub fn new(cfg: GpsConfig, seed: SeedTree) -> Result<IlqgState, GpsError> {
        cfg.validate()?;
        Ok(IlqgState {
            eta: cfg.eta_init,
            step_mult: 1.0,
            prior: DynamicsPrior::new(cfg.dynamics.clone(), seed),
            prev: None,
            ws: std::array::from_fn(|_| TrajOptWorkspace::new(0, 0, 0)),
            iteration: 0,
            cfg,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &GpsConfig {
        &self.cfg
    }

    /// The dynamics prior.
    pub fn prior(&self) -> &DynamicsPrior {
        &self.prior
    }

    /// Iterations done.
    pub fn iteration(&self) -> usize {
        self.iteration
    }

    /// Fit the dynamics and cost model from `samples`, drawn with `controller`, adapt the
    /// step size (from the second iteration), and return the KL-constrained update.
    pub fn iterate(
        &mut self,
        samples: &Samples,
        cost: &Cost,
        controller: &LinearGaussian,
    ) -> Result<(LinearGaussian, IterationInfo), GpsError> {
        let fitted = self.fit(samples, cost, controller)?;
        self.update(fitted, controller)
    }

    /// The first half of [`IlqgState::iterate`]: update the prior with `samples` (drawn with
    /// `controller`), fit the dynamics, quadratise the cost; beside them, the step-size
    /// estimates that need only the previous iteration.
    pub fn fit(
        &mut self,
        samples: &Samples,
        cost: &Cost,
        controller: &LinearGaussian,
    ) -> Result<Fitted, GpsError> {
        let (horizon, dx, du) = (controller.t, controller.dx, controller.du);
        let IlqgState {
            prior,
            cfg,
            prev,
            ws,
            ..
        } = self;
        let [_, ws_a, ws_b] = ws;
        for w in [&mut *ws_a, &mut *ws_b] {
            if !w.fits(horizon, dx, du) {
                *w = TrajOptWorkspace::new(horizon, dx, du);
            }
        }
        // (A controller that does not match its samples fails in `update`, not here.)
        let prev = comparable(prev, horizon, dx).filter(|_| samples.dx == dx);
        let dyn_cfg = &cfg.dynamics;
        // The cost's quadratisation and the two estimates do not depend on the new dynamics:
        // they run beside the prior's EM and the per-step fit (each result is the same on
        // any thread count).
        let (fitted, (quad, estimates)) = rayon::join(
            || -> Result<_, GpsError> {
                let start = Instant::now();
                prior.update(samples)?;
                let em_seconds = start.elapsed().as_secs_f64();
                let (em_iterations, em_flops) = prior
                    .gmm()
                    .map_or((0, 0), |g| (g.em_iterations, g.em_flops));
                let dynamics = fit_dynamics(samples, Some(prior), dyn_cfg)?;
                Ok((dynamics, em_iterations, (em_flops, em_seconds)))
            },
            || {
                rayon::join(
                    || quadratise(cost, samples),
                    || prev.map(|p| p.estimates(controller, ws_a, ws_b)),
                )
            },
        );
        let (dynamics, em_iterations, em_work) = fitted?;
        let quad = quad?;
        Ok(Fitted {
            dynamics,
            quad,
            em_iterations,
            em_work,
            estimates,
        })
    }

    /// The second half of [`IlqgState::iterate`]: adapt the step size, run the eta search
    /// from `controller` (the one that drew the samples of `fitted`), remember this iteration.
    pub fn update(
        &mut self,
        fitted: Fitted,
        controller: &LinearGaussian,
    ) -> Result<(LinearGaussian, IterationInfo), GpsError> {
        let Fitted {
            dynamics,
            quad,
            em_iterations,
            estimates,
            ..
        } = fitted;
        let horizon = controller.t;
        let (dx, du) = (controller.dx, controller.du);
        for ws in &mut self.ws {
            if !ws.fits(horizon, dx, du) {
                *ws = TrajOptWorkspace::new(horizon, dx, du);
            }
        }
        let [ws, ws_a, ws_b] = &mut self.ws;
        let prev = comparable(&self.prev, horizon, dynamics.dx);
        let known = estimates.filter(|e| e.fingerprint == fingerprint(controller));
        let (cfg, step_mult0) = (&self.cfg, self.step_mult);
        let (dyn_ref, quad_ref) = (&dynamics, &quad);
        // The step-size adaptation (the new controller's estimate under the new fit, and
        // the two of the fit when it did not make them) runs beside the first round of the
        // eta search, which does not depend on the bound.
        let target = move || {
            let (mut predicted, mut actual, mut step_mult) = (None, None, step_mult0);
            let mut obj = None;
            if let Some(p) = prev {
                let e = known.unwrap_or_else(|| p.estimates(controller, ws_a, ws_b));
                let (prev_obj, new_pred) = (e.prev_obj, e.new_pred);
                let new_act = estimate_cost(controller, dyn_ref, quad_ref, ws_a);
                let (pi, ai) = (prev_obj - new_pred, prev_obj - new_act);
                if pi.is_finite() && ai.is_finite() {
                    step_mult = step_mult_update(step_mult, pi, ai, cfg);
                }
                predicted = Some(pi);
                actual = Some(ai);
                obj = Some(new_act);
            }
            (
                cfg.kl_step * step_mult * horizon as f64,
                (predicted, actual, step_mult, obj),
            )
        };
        let mut eta = self.eta;
        let (new, oi, (predicted, actual, step_mult, obj)) = optimise_overlapped(
            &quad, &dynamics, controller, &mut eta, target, &self.cfg, ws,
        )?;
        // The search's last forward pass was of `new`, under this fit.
        let next = Some((fingerprint(&new), expected_cost(&quad, ws)));
        self.step_mult = step_mult;
        let kl_target = oi.kl_target;
        self.eta = eta;
        let info = IterationInfo {
            iteration: self.iteration,
            cost: quad.mean_cost(),
            kl: oi.kl,
            kl_target,
            eta,
            step_mult: self.step_mult,
            rounds: oi.rounds,
            converged: oi.converged,
            predicted_improvement: predicted,
            actual_improvement: actual,
            em_iterations,
        };
        self.prev = Some(PrevIteration {
            ctrl: controller.clone(),
            obj,
            next,
            dynamics,
            quad,
        });
        self.iteration += 1;
        Ok((new, info))
    }
}

/// A synthetic arm-like linear system for tests and benches: q integrates qd, qd integrates
/// u / inertia (dt), the end-effector points are a fixed linear map of q and their velocities
/// the same map of qd, plus small process noise.
#[derive(Debug, Clone)]
pub struct SyntheticSystem {
    /// State layout (the arm's, with `dof` joints).
    pub layout: StateLayout,
    /// x_{t+1} = a x_t + b u_t + noise.
    pub a: DMatrix<f64>,
    /// Input matrix.
    pub b: DMatrix<f64>,
    /// Process-noise standard deviation per state component.
    pub noise: f64,
    /// Start state.
    pub x0: DVector<f64>,
}

impl SyntheticSystem {
    /// The system with `dof` joints and the three end-effector points of the arm's state; the
    /// point map and the start come from `seed` (`Purpose::Misc`).
    pub fn new(dof: usize, dt: f64, noise: f64, seed: SeedTree) -> SyntheticSystem {
        let lay = StateLayout::new(dof);
        let mut rng = seed.rng(Purpose::Misc, &[0x5157]);
        let pd = lay.point_dims();
        let cmap = DMatrix::from_fn(pd, dof, |_, _| {
            0.3 * <StandardNormal as Distribution<f64>>::sample(&StandardNormal, &mut rng)
        });
        let inertia: Vec<f64> = super::config::PR2_TORQUE_SCALE
            .iter()
            .cycle()
            .take(dof)
            .copied()
            .collect();
        // q' = q + dt qd + dt^2 u/I, qd' = qd + dt u/I, p' = C q', pv' = C qd'.
        let mut aq = DMatrix::zeros(2 * dof, lay.dx());
        let mut bq = DMatrix::zeros(2 * dof, dof);
        for i in 0..dof {
            aq[(i, i)] = 1.0;
            aq[(i, dof + i)] = dt;
            aq[(dof + i, dof + i)] = 1.0;
            bq[(i, i)] = dt * dt / inertia[i];
            bq[(dof + i, i)] = dt / inertia[i];
        }
        let mut a = DMatrix::zeros(lay.dx(), lay.dx());
        let mut b = DMatrix::zeros(lay.dx(), dof);
        a.view_mut((0, 0), (2 * dof, lay.dx())).copy_from(&aq);
        b.view_mut((0, 0), (2 * dof, dof)).copy_from(&bq);
        let ca = &cmap * aq.rows(0, dof);
        let cb = &cmap * bq.rows(0, dof);
        a.view_mut((lay.points(), 0), (pd, lay.dx())).copy_from(&ca);
        b.view_mut((lay.points(), 0), (pd, dof)).copy_from(&cb);
        let cav = &cmap * aq.rows(dof, dof);
        let cbv = &cmap * bq.rows(dof, dof);
        a.view_mut((lay.point_vels(), 0), (pd, lay.dx()))
            .copy_from(&cav);
        b.view_mut((lay.point_vels(), 0), (pd, dof)).copy_from(&cbv);
        let q0 = DVector::from_fn(dof, |_, _| {
            0.5 * <StandardNormal as Distribution<f64>>::sample(&StandardNormal, &mut rng)
        });
        let mut x0 = DVector::zeros(lay.dx());
        x0.rows_mut(0, dof).copy_from(&q0);
        x0.rows_mut(lay.points(), pd).copy_from(&(&cmap * &q0));
        SyntheticSystem {
            layout: lay,
            a,
            b,
            noise,
            x0,
        }
    }

    /// N rollouts of `ctrl` (exploration noise and process noise from `seed`'s
    /// `Purpose::Exploration` streams at `[iteration, sample]`).
    pub fn rollouts(
        &self,
        ctrl: &LinearGaussian,
        n: usize,
        seed: SeedTree,
        iteration: u64,
    ) -> Result<Samples, GpsError> {
        let (dx, du, tt) = (self.layout.dx(), self.layout.du(), ctrl.t);
        let mut xs = Vec::with_capacity(n * tt * dx);
        let mut us = Vec::with_capacity(n * tt * du);
        let mut x = DVector::zeros(dx);
        let mut u = DVector::zeros(du);
        let mut eps = vec![0.0; du];
        for s in 0..n {
            let mut rng = seed.rng(Purpose::Exploration, &[iteration, s as u64]);
            x.copy_from(&self.x0);
            for t in 0..tt {
                for e in eps.iter_mut() {
                    *e = StandardNormal.sample(&mut rng);
                }
                ctrl.act(t, x.as_slice(), &eps, u.as_mut_slice());
                xs.extend_from_slice(x.as_slice());
                us.extend_from_slice(u.as_slice());
                let mut nx = &self.a * &x + &self.b * &u;
                for v in nx.iter_mut() {
                    let z: f64 = StandardNormal.sample(&mut rng);
                    *v += self.noise * z;
                }
                x = nx;
            }
        }
        Samples::new(n, tt, dx, du, xs, us)
    }
}

/// Figures of `fitbench bench ilqg` (milliseconds, medians over the timed iterations).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct IlqgBenchReport {
    /// Prior update (EM, warm-started) + dynamics fit + cost quadratisation.
    pub fit_ms: f64,
    /// Step-size estimate + eta search (backward and forward passes).
    pub optimise_ms: f64,
    /// One whole iteration (fit + optimise).
    pub iteration_ms: f64,
    /// Median eta-search rounds.
    pub rounds: usize,
    /// Median EM iterations of the prior update.
    pub em_iterations: usize,
    /// Median on-CPU time of one iteration (ms), summed over the process's threads (from
    /// `/proc/self/task/*/schedstat`): it excludes time spent waiting for a core on a loaded
    /// machine, and is the work done; None where unavailable.
    pub iteration_cpu_ms: Option<f64>,
    /// Median on-CPU time of the fit (ms, all threads), as `iteration_cpu_ms`.
    pub fit_cpu_ms: Option<f64>,
    /// Median wall-clock time of the prior's EM (ms), part of `fit_ms`.
    pub em_ms: f64,
    /// The EM's achieved rate (GFLOP/s): its floating-point operations as executed over its
    /// wall-clock time, median over the timed iterations.
    pub em_gflops: f64,
    /// This machine's f64 matrix-product rate by the same kernels (GFLOP/s, one thread, best
    /// of [`MACHINE_RATE_RUNS`] products of [`MACHINE_RATE_DIM`]-square matrices).
    pub machine_gflops: f64,
}

/// Side of the square matrices whose product measures the machine's f64 rate: large enough
/// for the kernels' peak, small enough (1.5 MB for the three) to stay in the L3 cache.
pub const MACHINE_RATE_DIM: usize = 256;
/// Timed products of the machine-rate measurement; the fastest counts.
pub const MACHINE_RATE_RUNS: usize = 20;

/// The f64 matrix-product rate (GFLOP/s) of the kernels the EM uses (nalgebra's `gemm`,
/// `matrixmultiply`) on this thread: the best of [`MACHINE_RATE_RUNS`] products of
/// [`MACHINE_RATE_DIM`]-square matrices after one untimed product.
pub fn machine_gflops() -> f64 {
    let n = MACHINE_RATE_DIM;
    let a = DMatrix::from_fn(n, n, |i, j| ((i * n + j) as f64 * 0.37).sin());
    let b = DMatrix::from_fn(n, n, |i, j| ((i + j * n) as f64 * 0.11).cos());
    let mut c = DMatrix::zeros(n, n);
    c.gemm(1.0, &a, &b, 0.0);
    let best = (0..MACHINE_RATE_RUNS)
        .map(|_| {
            let t = Instant::now();
            c.gemm(1.0, &a, &b, 0.0);
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min);
    2.0 * (n * n * n) as f64 / best.max(1e-12) * 1e-9
}

/// On-CPU nanoseconds of all the process's threads so far (Linux schedstat, summed over
/// `/proc/self/task`), None elsewhere. The parallel parts of an iteration run on the worker
/// threads, so the calling thread's own time would miss them.
fn process_cpu_ns() -> Option<u64> {
    let mut total = 0u64;
    for entry in std::fs::read_dir("/proc/self/task").ok()? {
        let path = entry.ok()?.path().join("schedstat");
        // A worker thread may exit between listing and reading: skip it.
        if let Ok(s) = std::fs::read_to_string(path) {
            total += s.split_whitespace().next()?.parse::<u64>().ok()?;
        }
    }
    Some(total)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The `bench ilqg` measurement without rollouts: synthetic samples of dX = 32, dU = 7,
/// T = 100, N = 5 (the [`SyntheticSystem`], seeded), `iterations` timed iLQG iterations after
/// one warm-up iteration; rollouts are generated outside the timed sections.
pub fn bench_ilqg(seed: SeedTree, iterations: usize) -> Result<IlqgBenchReport, GpsError> {
    let sys = SyntheticSystem::new(7, 0.05, 1e-3, seed);
    let horizon = 100;
    let cfg = GpsConfig::default();
    let goal: Vec<f64> = sys
        .x0
        .rows(sys.layout.points(), 9)
        .iter()
        .map(|v| v + 0.05)
        .collect();
    let cost = Cost::standard(sys.layout, &cfg.cost, &goal, horizon)?;
    let mut state = IlqgState::new(cfg.clone(), seed)?;
    let mut ctrl = init_pd(sys.x0.as_slice(), 7, horizon, &cfg.init)?;
    let (mut fit, mut opt, mut it, mut rounds, mut em) = (vec![], vec![], vec![], vec![], vec![]);
    let (mut cpu_it, mut cpu_fit) = (vec![], vec![]);
    let (mut em_ms, mut em_rate) = (vec![], vec![]);
    for i in 0..=iterations {
        let samples = sys.rollouts(&ctrl, cfg.samples, seed, i as u64)?;
        let c0 = process_cpu_ns();
        let t0 = Instant::now();
        let fitted = state.fit(&samples, &cost, &ctrl)?;
        let t1 = Instant::now();
        let c1 = process_cpu_ns();
        let em_its = fitted.em_iterations as f64;
        let (em_flops, em_s) = fitted.em_work;
        let (new, info) = state.update(fitted, &ctrl)?;
        let t2 = Instant::now();
        let c2 = process_cpu_ns();
        if i > 0 {
            if let (Some(c0), Some(c1), Some(c2)) = (c0, c1, c2) {
                cpu_fit.push((c1 - c0) as f64 * 1e-6);
                cpu_it.push((c2 - c0) as f64 * 1e-6);
            }
            fit.push((t1 - t0).as_secs_f64() * 1e3);
            opt.push((t2 - t1).as_secs_f64() * 1e3);
            it.push((t2 - t0).as_secs_f64() * 1e3);
            rounds.push(info.rounds as f64);
            em.push(em_its);
            em_ms.push(em_s * 1e3);
            em_rate.push(em_flops as f64 / em_s.max(1e-12) * 1e-9);
        }
        ctrl = new;
    }
    if it.is_empty() {
        return Err(GpsError::Config {
            field: "bench iterations",
            value: iterations.to_string(),
            why: "need at least 1 timed iteration",
        });
    }
    Ok(IlqgBenchReport {
        fit_ms: median(&mut fit),
        optimise_ms: median(&mut opt),
        iteration_ms: median(&mut it),
        rounds: median(&mut rounds) as usize,
        em_iterations: median(&mut em) as usize,
        iteration_cpu_ms: (!cpu_it.is_empty()).then(|| median(&mut cpu_it)),
        fit_cpu_ms: (!cpu_fit.is_empty()).then(|| median(&mut cpu_fit)),
        em_ms: median(&mut em_ms),
        em_gflops: median(&mut em_rate),
        machine_gflops: machine_gflops(),
    })
}
