//! Execution perturbations: what differs between two executions of the same controller on a
//! real cell, so that a trained controller can be executed again and counted honestly.
//!
//! Each execution draws, from its own seeded stream (`Execution`, `[trial, execution]`):
//! a friction coefficient within [`FRICTION_SPREAD`] of the task's, a slip of the grasp of
//! [`GRASP_SLIP_FRACTION`] of the task's grasp noise, a torque error on every joint of
//! [`TORQUE_NOISE_FRACTION`] of its torque scale ([`joint_torque_scale`]) at every physics
//! step (applied as its mean
//! over each control period), and the zero of each joint encoder (the controller sees q
//! quantised at [`ENCODER_RESOLUTION_RAD`]). Every magnitude is multiplied by one `scale`
//! (1 = the defaults, 0 = an exact repeat of the training cell).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::Rng as _;
use rand_distr::{Distribution, StandardNormal};

use crate::control::Policy;
use crate::seed::{Purpose, SeedTree};
use crate::task::NoiseSpec;

/// Half-width of the friction coefficient's spread between executions, as a fraction of the
/// task's (0.2: uniform within +-20%, the spread of dry steel-on-steel friction with surface
/// condition).
pub const FRICTION_SPREAD: f64 = 0.2;

/// Standard deviation of the grasp's slip between executions, as a fraction of the task's grasp
/// noise (`[noise]` grasp_pos_mm, grasp_rot_deg; 0.25: a regrasp in the same fingers lands
/// within a quarter of the first grasp's uncertainty).
pub const GRASP_SLIP_FRACTION: f64 = 0.25;

/// Standard deviation of the joint torque error per physics step, as a fraction of each
/// joint's torque scale ([`joint_torque_scale`]; 0.01: a motor's torque ripple and
/// current-control error, about 1% of its rated torque, white at the servo rate; a control
/// period of n physics steps holds their mean, of standard deviation 0.01 / sqrt(n)).
pub const TORQUE_NOISE_FRACTION: f64 = 0.01;

/// Resolution of the joint encoders the controller reads (rad; 2 pi / 2^14, a 14-bit absolute
/// encoder).
pub const ENCODER_RESOLUTION_RAD: f64 = std::f64::consts::TAU / 16384.0;

/// Each joint's torque scale (N m), what its motor's torque errors and friction are fractions
/// of: the largest effort limit shared out by the joints' inertias, `max(effort) * G_j /
/// max(G)`, with `g` the arm's joint-space inertia diagonal with the armature (kg m^2). A
/// motor is sized for the inertia it moves, while URDF effort limits are often one safety
/// figure for a whole group of joints (the PR2's: 30 N m on the shoulder and on the forearm
/// roll, whose inertia is a hundredth of the shoulder's).
pub fn joint_torque_scale(effort: &[f64], g: &[f64]) -> Vec<f64> {
    let e = effort.iter().copied().fold(0.0, f64::max);
    let gmax = g.iter().copied().fold(0.0, f64::max);
    if gmax <= 0.0 {
        return effort.to_vec();
    }
    g.iter().map(|gj| e * gj / gmax).collect()
}

/// [`joint_torque_scale`] of `robot` in the cell `sim` describes: G is the joint-space inertia
/// diagonal at the middle of the joint ranges plus each joint's armature.
pub fn arm_torque_scale(robot: &crate::robot::RobotModel, sim: &super::SimConfig) -> Vec<f64> {
    let effort: Vec<f64> = robot.joints.iter().map(|j| j.effort).collect();
    let g: Vec<f64> = robot
        .default_g()
        .iter()
        .enumerate()
        .map(|(i, g)| g + sim.armature_of(i))
        .collect();
    joint_torque_scale(&effort, &g)
}

/// The perturbations of one execution.
#[derive(Debug, Clone, PartialEq)]
pub struct Perturbation {
    /// Factor on the task's friction coefficient.
    pub friction_factor: f64,
    /// The grasp's slip, applied in the part's frame on top of the trial's true grasp.
    pub grasp_slip: Isometry3<f64>,
    /// Torque error of every control period, row-major T x dU (N m).
    pub torque: Vec<f64>,
    /// Encoder resolution (rad; 0 = the controller reads q exactly).
    pub resolution: f64,
    /// Each encoder's zero within one count (rad), dU entries.
    pub encoder_zero: Vec<f64>,
}

impl Perturbation {
    /// No perturbation: the execution repeats the training cell exactly.
    pub fn none(t: usize, du: usize) -> Perturbation {
        Perturbation {
            friction_factor: 1.0,
            grasp_slip: Isometry3::identity(),
            torque: vec![0.0; t * du],
            resolution: 0.0,
            encoder_zero: vec![0.0; du],
        }
    }

    /// Draw execution `execution` of trial `trial` from `tree` (stream `Execution`), every
    /// magnitude times `scale`; `torque_scale` holds the joints' torque scales (N m,
    /// [`joint_torque_scale`]), `t` the horizon
    /// (control periods) and `substeps` the physics steps of one period.
    pub fn draw(
        scale: f64,
        noise: &NoiseSpec,
        torque_scale: &[f64],
        dims: (usize, usize),
        tree: &SeedTree,
        trial: u64,
        execution: u64,
    ) -> Perturbation {
        let at = (Purpose::Execution, trial, execution);
        Perturbation::draw_from(scale, noise, torque_scale, dims, tree, at)
    }

    /// [`Perturbation::draw`] from stream `purpose` (`Execution` or `Rehearsal`), at
    /// `(purpose, trial, execution)`.
    pub fn draw_from(
        scale: f64,
        noise: &NoiseSpec,
        torque_scale: &[f64],
        (t, substeps): (usize, usize),
        tree: &SeedTree,
        (purpose, trial, execution): (Purpose, u64, u64),
    ) -> Perturbation {
        let du = torque_scale.len();
        if scale <= 0.0 || !scale.is_finite() {
            return Perturbation::none(t, du);
        }
        let mut rng = tree.rng(purpose, &[trial, execution]);
        let mut normal = || -> f64 { StandardNormal.sample(&mut rng) };
        let mut vec3 = |sd: f64| Vector3::new(normal(), normal(), normal()) * sd;
        let slip_pos = vec3(scale * GRASP_SLIP_FRACTION * noise.grasp_pos_mm * 1e-3);
        let slip_rot = vec3(scale * GRASP_SLIP_FRACTION * noise.grasp_rot_deg.to_radians());
        let grasp_slip = Isometry3::from_parts(
            Translation3::from(slip_pos),
            UnitQuaternion::from_scaled_axis(slip_rot),
        );
        let mut rng = tree.rng(purpose, &[trial, execution, 1]);
        let spread = (scale * FRICTION_SPREAD).min(0.95);
        let friction_factor = 1.0 + spread * (2.0 * rng.random::<f64>() - 1.0);
        let resolution = scale * ENCODER_RESOLUTION_RAD;
        let encoder_zero = (0..du).map(|_| resolution * rng.random::<f64>()).collect();
        let per_period = scale * TORQUE_NOISE_FRACTION / (substeps.max(1) as f64).sqrt();
        let torque = (0..t * du)
            .map(|k| {
                let n: f64 = StandardNormal.sample(&mut rng);
                n * per_period * torque_scale[k % du]
            })
            .collect();
        Perturbation {
            friction_factor,
            grasp_slip,
            torque,
            resolution,
            encoder_zero,
        }
    }

    /// Joint angle `q` of joint `j` as its encoder reads it: quantised at the resolution about
    /// the encoder's zero.
    pub fn read(&self, j: usize, q: f64) -> f64 {
        if self.resolution <= 0.0 {
            return q;
        }
        let z = self.encoder_zero.get(j).copied().unwrap_or(0.0);
        z + ((q - z) / self.resolution).round() * self.resolution
    }

    /// The torque error of joint `j` in control period `t` (N m; 0 past the drawn horizon).
    pub fn torque_error(&self, t: usize, j: usize, du: usize) -> f64 {
        self.torque.get(t * du + j).copied().unwrap_or(0.0)
    }
}

/// State and action sizes served from the stack in [`Perturbed::act`].
const SMALL: usize = 64;

/// A policy executed on a perturbed cell: it reads the joint angles through the encoders and
/// its torques reach the joints with the drawn error. No exploration noise.
pub struct Perturbed<'a> {
    /// The controller.
    pub policy: &'a dyn Policy,
    /// The execution's perturbations.
    pub perturbation: &'a Perturbation,
    /// Joints (the first `dof` entries of x are the joint angles).
    pub dof: usize,
}

impl Policy for Perturbed<'_> {
    fn act(&self, t: usize, x: &[f64], eps: &[f64], u: &mut [f64]) {
        // Stack buffers for the usual sizes (dX 32, dU 7), so a rollout step does not allocate.
        let (mut xs, zs) = ([0.0; SMALL], [0.0; SMALL]);
        let (mut xh, mut zh) = (Vec::new(), Vec::new());
        let seen: &mut [f64] = if x.len() <= SMALL {
            &mut xs[..x.len()]
        } else {
            xh.resize(x.len(), 0.0);
            &mut xh
        };
        seen.copy_from_slice(x);
        for (j, q) in seen.iter_mut().take(self.dof).enumerate() {
            *q = self.perturbation.read(j, *q);
        }
        let zero: &[f64] = if eps.len() <= SMALL {
            &zs[..eps.len()]
        } else {
            zh.resize(eps.len(), 0.0);
            &zh
        };
        self.policy.act(t, seen, zero, u);
        let du = u.len();
        for (j, uj) in u.iter_mut().enumerate() {
            *uj += self.perturbation.torque_error(t, j, du);
        }
    }

    fn servo(&self) -> Option<&crate::control::JointServo> {
        self.policy.servo()
    }

    fn read_joint(&self, j: usize, q: f64) -> f64 {
        self.perturbation.read(j, q)
    }
}
