//! `fitbench bench sim`: how fast the cell simulates an insertion in contact.
//!
//! The measured rollout starts with the part 2 mm above the hole's entry (goal depth + 2 mm
//! above the goal, on the true axis), and the PD warm start tracks a joint reference (inverse
//! kinematics of the part lowered along the axis) that ends 3 mm below the goal, so the last
//! part of the 5 s is spent pushing the part into the fixed part: contact solving is measured,
//! not free motion. In the wall scenario ([`Scenario::Wall`]) a sideways force besides presses
//! the part against the hole's wall once it is in, as the MuJoCo anchor's 'wall' scenario does.

use std::time::Instant;

use nalgebra::{Isometry3, Translation3, Vector3};
use serde::{Deserialize, Serialize};

use crate::control::{LinearGaussian, Noise, pd_warm_start};
use crate::robot::IkOptions;
use crate::scene::TrialGeometry;
use crate::seed::{Purpose, SeedTree};
use crate::task::LoadedTask;

use super::{Cell, Rollout, SimConfig, SimError, rollout, rollout_pushed};

/// What the bench's rollout does in the hole.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Scenario {
    /// The part pushed straight in along the hole's axis.
    #[default]
    Aligned,
    /// The same, with [`WALL_FORCE_N`] across the axis pressing it against the hole's wall,
    /// ramped in between [`WALL_RAMP_MM`] of depth.
    Wall,
}

impl Scenario {
    /// Its name in the report.
    pub fn name(self) -> &'static str {
        match self {
            Scenario::Aligned => "aligned",
            Scenario::Wall => "wall",
        }
    }
}

/// The wall scenario's sideways force on the part (N): the MuJoCo anchor's `WALL_FORCE`.
pub const WALL_FORCE_N: f64 = 3.0;

/// The depths (mm) between which that force ramps in from 0, the anchor's 3 to 6 mm.
pub const WALL_RAMP_MM: (f64, f64) = (3.0, 6.0);

/// The outcome of one bench run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimBenchReport {
    /// Task name.
    pub task: String,
    /// What the rollout does in the hole.
    #[serde(default)]
    pub scenario: Scenario,
    /// Control steps of the rollout.
    pub control_steps: usize,
    /// Physics steps of the rollout.
    pub physics_steps: usize,
    /// Simulated time (s).
    pub sim_time_s: f64,
    /// Physics steps per wall-clock second.
    pub steps_per_s: f64,
    /// Simulated time per wall-clock time.
    pub realtime_factor: f64,
    /// Wall-clock time of the rollout (ms): the fastest of [`BENCH_REPEATS`] identical runs.
    pub rollout_ms: f64,
    /// Wall-clock time of every run (ms), in order: the spread other processes cause.
    pub rollout_ms_all: Vec<f64>,
    /// CPU time of the rollout on its thread (ms; Linux `/proc/thread-self/stat`, 10 ms
    /// resolution), immune to other processes sharing the cores; None where unavailable.
    pub rollout_cpu_ms: Option<f64>,
    /// Simulated time per CPU time of the rollout (None where CPU time is unavailable).
    pub realtime_factor_cpu: Option<f64>,
    /// Wall-clock time of cloning the cell (us).
    pub clone_us: f64,
    /// Mean number of contact points on the grasped part per control step.
    pub contacts_mean: f64,
    /// Fraction of control steps with the grasped part in contact.
    pub contact_fraction: f64,
    /// Convex pieces of the grasped and the fixed part.
    pub pieces: (usize, usize),
    /// Final insertion depth (mm) of the task's full depth (mm).
    pub depth_mm: (f64, f64),
    /// Final true distance to the goal (mm).
    pub final_distance_mm: f64,
    /// How far the part's three end-effector points moved across the axis, toward the wall
    /// scenario's push, from the start on the axis to the end (mm, their mean): about 0 when
    /// aligned, about the clearance per side when pressed against the wall.
    #[serde(default)]
    pub lateral_mm: f64,
    /// FNV-1a hash of every state and action bit of the rollout (equal across runs of the
    /// same build on the same machine).
    pub final_state_hash: u64,
}

/// Identical rollouts the bench times; it reports the fastest. Other processes on a shared
/// machine only ever slow a run down, so the minimum is the estimate of the code's own speed;
/// the runs must also give bit-identical states, which the bench checks.
pub const BENCH_REPEATS: usize = 3;

/// Everything the bench rollout needs, built outside the timed part.
pub struct BenchSetup {
    /// The cell at the start.
    pub cell: Cell,
    /// The PD warm start tracking the reference.
    pub policy: LinearGaussian,
    /// Zero noise.
    pub noise: Noise,
    /// Horizon (control steps).
    pub t: usize,
    /// Piece counts (grasped, fixed).
    pub pieces: (usize, usize),
    /// A unit vector across the hole's axis (world): the wall scenario's push.
    pub side: Vector3<f64>,
}

/// Build the bench's cell and policy for `task` (5 s horizon at the task's dt).
pub fn setup(task: &LoadedTask) -> Result<BenchSetup, SimError> {
    setup_with(task, &SimConfig::from_task(&task.spec)?)
}

/// [`setup`] with explicit settings.
pub fn setup_with(task: &LoadedTask, cfg: &SimConfig) -> Result<BenchSetup, SimError> {
    let spec = &task.spec;
    let models = crate::scene::load_assets(task).map_err(|e| SimError::Load(e.to_string()))?;
    let cfg = cfg.clone();
    let trial = TrialGeometry::nominal(spec);
    let goal = trial.goal_true(spec);
    let axis = trial.fixed_true.rotation * Vector3::from(spec.goal.axis).normalize();
    let above = spec.goal.depth + 0.002;
    let at = |h: f64| -> Isometry3<f64> { Translation3::from(axis * h) * goal };
    let mut rng = SeedTree::new(0).rng(Purpose::Ik, &[0]);
    let cell = Cell::at_part_pose(spec, &models, &trial, &at(above), &cfg, &mut rng, None)?;
    let t = (5.0 / spec.horizon.dt).round() as usize;
    // Reference: lower at constant speed over 80% of the horizon, then hold 3 mm below the goal.
    let t_move = (t * 4 / 5).max(1);
    let mut q_ref: Vec<Vec<f64>> = Vec::with_capacity(t);
    let mut prev = cell.q().to_vec();
    let opts = IkOptions::default();
    for s in 0..t {
        let f = ((s + 1) as f64 / t_move as f64).min(1.0);
        let h = above - f * (above + 0.003);
        let sol = models
            .robot
            .config_for_part_pose(&at(h), &trial.grasp_nominal, &opts, &mut rng, Some(&prev))
            .map_err(|e| SimError::StartIk {
                pose: format!("reference step {s} (height {h:.4} m above the goal)"),
                reason: e.to_string(),
            })?;
        prev.clone_from(&sol.q);
        q_ref.push(sol.q);
    }
    let n = cell.dof();
    let qd_ref: Vec<Vec<f64>> = (0..t)
        .map(|s| {
            let a = if s == 0 { cell.q() } else { &q_ref[s - 1][..] };
            (0..n)
                .map(|i| {
                    if s < t_move {
                        (q_ref[s][i] - a[i]) / spec.horizon.dt
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect();
    // G: the task's, or the diagonal of the joint-space inertia the simulation has (the
    // robot's mass-matrix diagonal plus the simulated armature).
    let g = match &spec.controller.g {
        Some(g) => g.clone(),
        None => models
            .robot
            .default_g()
            .iter()
            .enumerate()
            .map(|(i, m)| m + cfg.armature_of(i))
            .collect(),
    };
    let policy = pd_warm_start(
        &q_ref,
        &qd_ref,
        spec.controller.kp,
        spec.controller.kd,
        &g,
        cell.layout(),
        1e-8,
    )
    .map_err(|e| SimError::Input(e.to_string()))?;
    Ok(BenchSetup {
        pieces: (models.grasped.pieces.len(), models.fixed.pieces.len()),
        noise: Noise::zeros(t, n),
        cell,
        policy,
        t,
        side: crate::cad::normal_basis(&nalgebra::Unit::new_normalize(axis), &Vector3::x())
            .0
            .into_inner(),
    })
}

/// FNV-1a over every state and action bit of a rollout.
pub fn rollout_hash(r: &Rollout) -> u64 {
    let mut h = crate::task::FNV_OFFSET;
    for v in r.x.iter().chain(&r.x_final).chain(&r.u) {
        h = crate::task::fnv1a64(&v.to_bits().to_le_bytes(), h);
    }
    h
}

/// Run the bench on `task`: a 5 s rollout of the PD warm start pushing the part into
/// contact in `scenario`, timed on the calling thread ([`BENCH_REPEATS`] times; the fastest
/// is reported).
pub fn run(task: &LoadedTask, scenario: Scenario) -> Result<SimBenchReport, SimError> {
    run_with(task, &SimConfig::from_task(&task.spec)?, scenario)
}

/// The bench's rollout of `s` in `scenario`.
fn bench_rollout(s: &BenchSetup, scenario: Scenario) -> Result<Rollout, SimError> {
    match scenario {
        Scenario::Aligned => rollout(&s.cell, &s.policy, &s.noise, s.t),
        Scenario::Wall => {
            let (d0, d1) = WALL_RAMP_MM;
            let push = |c: &Cell| {
                let ramp = ((c.depth_mm() - d0) / (d1 - d0)).clamp(0.0, 1.0);
                s.side * (WALL_FORCE_N * ramp)
            };
            rollout_pushed(&s.cell, &s.policy, &s.noise, s.t, &push)
        }
    }
}

/// [`run`] with explicit settings.
pub fn run_with(
    task: &LoadedTask,
    cfg: &SimConfig,
    scenario: Scenario,
) -> Result<SimBenchReport, SimError> {
    let s = setup_with(task, cfg)?;
    let c0 = Instant::now();
    let clone = s.cell.clone();
    let clone_us = c0.elapsed().as_secs_f64() * 1e6;
    drop(clone);
    let mut walls = Vec::with_capacity(BENCH_REPEATS);
    let mut cpus = Vec::with_capacity(BENCH_REPEATS);
    let mut first: Option<(Rollout, u64)> = None;
    for _ in 0..BENCH_REPEATS {
        let cpu0 = thread_cpu_seconds();
        let t0 = Instant::now();
        let r = bench_rollout(&s, scenario)?;
        walls.push(t0.elapsed().as_secs_f64());
        if let (Some(a), Some(b)) = (cpu0, thread_cpu_seconds()) {
            cpus.push(b - a);
        }
        let h = rollout_hash(&r);
        match &first {
            None => first = Some((r, h)),
            Some((_, h0)) if *h0 != h => {
                return Err(SimError::Input(format!(
                    "the bench's identical rollouts differ (state hashes {h0:016x} and {h:016x}): \
                     the simulation is not deterministic, which is a bug to report"
                )));
            }
            Some(_) => {}
        }
    }
    let Some((r, hash)) = first else {
        return Err(SimError::Input("the bench ran no rollout".into()));
    };
    let wall = walls.iter().copied().fold(f64::INFINITY, f64::min);
    let cpu =
        (cpus.len() == BENCH_REPEATS).then(|| cpus.iter().copied().fold(f64::INFINITY, f64::min));
    let physics_steps = s.t * s.cell.substeps();
    let sim_time = s.t as f64 * s.cell.dt();
    let contacts_mean = r.contacts.iter().map(|&c| c as f64).sum::<f64>() / s.t as f64;
    let contact_fraction = r.contacts.iter().filter(|&&c| c > 0).count() as f64 / s.t as f64;
    Ok(SimBenchReport {
        task: task.spec.name.clone(),
        scenario,
        control_steps: s.t,
        physics_steps,
        sim_time_s: sim_time,
        steps_per_s: physics_steps as f64 / wall,
        realtime_factor: sim_time / wall,
        rollout_ms: wall * 1e3,
        rollout_ms_all: walls.iter().map(|w| w * 1e3).collect(),
        rollout_cpu_ms: cpu.map(|c| c * 1e3),
        realtime_factor_cpu: cpu.filter(|&c| c > 0.0).map(|c| sim_time / c),
        clone_us,
        contacts_mean,
        contact_fraction,
        pieces: s.pieces,
        depth_mm: (r.depth_mm, s.cell.goal_depth_mm()),
        final_distance_mm: r.final_distance_mm,
        lateral_mm: lateral_mm(&r, &s),
        final_state_hash: hash,
    })
}

/// [`SimBenchReport::lateral_mm`] of rollout `r` of `s`.
fn lateral_mm(r: &Rollout, s: &BenchSetup) -> f64 {
    let p = s.cell.layout().points();
    let (first, last) = (&r.x_row(0)[p..p + 9], &r.x_final[p..p + 9]);
    (0..3)
        .map(|k| {
            (0..3)
                .map(|i| (last[3 * k + i] - first[3 * k + i]) * s.side[i])
                .sum::<f64>()
        })
        .sum::<f64>()
        / 3.0
        * 1e3
}

/// CPU time (user + system, s) of the calling thread, from `/proc/thread-self/stat` (Linux,
/// clock ticks of 10 ms); None elsewhere.
fn thread_cpu_seconds() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    let after = text.rsplit_once(')')?.1;
    let fields: Vec<&str> = after.split_whitespace().collect();
    // Fields after the command name start at field 3 (state); utime is 14, stime 15.
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}
