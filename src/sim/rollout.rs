//! Rollouts: a policy driving a clone of a cell for T control steps.

use rayon::prelude::*;

use crate::control::{Noise, Policy};

use super::{Cell, SimError};

/// One rollout's record.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Rollout {
    /// Horizon T (control steps).
    pub t: usize,
    /// dX.
    pub dx: usize,
    /// dU.
    pub du: usize,
    /// States x_0 .. x_{T-1}, row-major T x dX (layout [`super::StateLayout`]).
    pub x: Vec<f64>,
    /// The state after the last action, x_T (dX).
    pub x_final: Vec<f64>,
    /// Actions u_0 .. u_{T-1} as the policy gave them (before clamping), row-major T x dU (N m).
    pub u: Vec<f64>,
    /// True distance to the goal at x_t (mm), T entries.
    pub distance_mm: Vec<f64>,
    /// Largest number of contact points on the grasped part during step t, T entries.
    pub contacts: Vec<u32>,
    /// True distance at t = T (mm).
    pub final_distance_mm: f64,
    /// Insertion depth at t = T (mm).
    pub depth_mm: f64,
    /// final_distance_mm <= the task's success threshold.
    pub success: bool,
}

impl Rollout {
    /// A record of `t` steps, all zeros, to be filled step by step.
    fn zeroed(t: usize, dx: usize, du: usize) -> Rollout {
        Rollout {
            t,
            dx,
            du,
            x: vec![0.0; t * dx],
            x_final: vec![0.0; dx],
            u: vec![0.0; t * du],
            distance_mm: vec![0.0; t],
            contacts: vec![0; t],
            final_distance_mm: 0.0,
            depth_mm: 0.0,
            success: false,
        }
    }
    /// Record the final state, distance, depth and success from the cell after the last step.
    fn finish(&mut self, cell: &mut Cell) {
        cell.observe(&mut self.x_final);
        self.final_distance_mm = cell.true_distance_mm();
        self.depth_mm = cell.depth_mm();
        self.success = self.final_distance_mm <= cell.success_mm();
    }
    /// x_t.
    pub fn x_row(&self, t: usize) -> &[f64] {
        &self.x[t * self.dx..(t + 1) * self.dx]
    }
    /// u_t.
    pub fn u_row(&self, t: usize) -> &[f64] {
        &self.u[t * self.du..(t + 1) * self.du]
    }
}

/// Run `policy` for `t` control steps on a clone of `template`, with the exploration noise
/// `noise` (at least `t` rows of dU). The template is not changed.
pub fn rollout(
    template: &Cell,
    policy: &dyn Policy,
    noise: &Noise,
    t: usize,
) -> Result<Rollout, SimError> {
    rollout_stepped(
        template,
        policy,
        noise,
        t,
        &mut |cell, s, u| match policy.servo() {
            Some(servo) => cell.step_servoed(u, servo, s, &|j, q| policy.read_joint(j, q)),
            None => cell.step(u),
        },
    )
}

/// [`rollout`] with a force on the grasped part besides: `force(cell)` (N, world frame),
/// evaluated before each control step and applied for the whole period at the believed part
/// frame through its Jacobian (tau = J_v^T f, recomputed every physics step), as a hand pushing
/// on the part would (on top of the policy's servo, if it has one). The bench's wall scenario
/// presses the part against the hole's wall so.
pub fn rollout_pushed(
    template: &Cell,
    policy: &dyn Policy,
    noise: &Noise,
    t: usize,
    force: &dyn Fn(&Cell) -> nalgebra::Vector3<f64>,
) -> Result<Rollout, SimError> {
    let substeps = template.substeps();
    let du = template.layout().du();
    let servo = policy.servo();
    rollout_stepped(template, policy, noise, t, &mut |cell, s, us| {
        if let Some(sv) = servo.filter(|sv| !sv.fits(du, s)) {
            return Err(SimError::Input(sv.misfit(du, s)));
        }
        let f = force(cell);
        cell.step_with_inner(substeps, &mut |v, tau| {
            let frac = v.step as f64 / substeps as f64;
            for (i, o) in tau.iter_mut().enumerate() {
                *o = us[i]
                    + (0..3)
                        .map(|k| v.part_jacobian[k * du + i] * f[k])
                        .sum::<f64>();
                if let Some(sv) = servo {
                    *o += sv.torque(s, frac, i, policy.read_joint(i, v.q[i]), v.qd[i]);
                }
            }
        })
    })
}

/// How [`rollout_stepped`] advances the cell by control period s with an action.
type Step<'a> = dyn FnMut(&mut Cell, usize, &[f64]) -> Result<super::StepInfo, SimError> + 'a;

/// The rollout loop of [`rollout`]: observe, act, then `step` the cell with the action.
fn rollout_stepped(
    template: &Cell,
    policy: &dyn Policy,
    noise: &Noise,
    t: usize,
    step: &mut Step<'_>,
) -> Result<Rollout, SimError> {
    let mut cell = template.clone();
    let layout = cell.layout();
    let (dx, du) = (layout.dx(), layout.du());
    if noise.du != du || noise.t < t {
        return Err(SimError::Input(format!(
            "noise is {} x {}, the rollout needs at least {t} x {du}",
            noise.t, noise.du
        )));
    }
    cell.reset_observation();
    let mut r = Rollout::zeroed(t, dx, du);
    for s in 0..t {
        let (xs, us) = (
            &mut r.x[s * dx..(s + 1) * dx],
            &mut r.u[s * du..(s + 1) * du],
        );
        cell.observe(xs);
        r.distance_mm[s] = cell.true_distance_mm();
        policy.act(s, xs, noise.row(s), us);
        let info = step(&mut cell, s, us)?;
        r.contacts[s] = info.contacts as u32;
    }
    r.finish(&mut cell);
    Ok(r)
}

/// Run one rollout per noise in parallel (rayon), each from its own clone of `template`.
/// Results are in the order of `noises` and bit-identical on any number of threads.
pub fn rollouts(
    template: &Cell,
    policy: &dyn Policy,
    noises: &[Noise],
    t: usize,
) -> Result<Vec<Rollout>, SimError> {
    noises
        .par_iter()
        .map(|n| rollout(template, policy, n, t))
        .collect()
}

/// Run `t` control periods on a clone of `template` under a 1 kHz inner-loop controller `f`
/// (it gets the control step, the physics step within it and the [`super::InnerView`], and
/// writes the joint torques; gravity compensation is added on top when on), recording the same
/// [`Rollout`] as [`rollout`] at the control rate (`u` holds the torques of each period's first
/// physics step). Used by the joint-trajectory PD baseline (`mp-pd`), which, like MoveIt's
/// controllers on a robot, closes its loop at the physics rate rather than at 20 Hz.
pub fn rollout_inner(
    template: &Cell,
    t: usize,
    f: &mut dyn FnMut(usize, &super::InnerView<'_>, &mut [f64]),
) -> Result<Rollout, SimError> {
    let mut cell = template.clone();
    let layout = cell.layout();
    let (dx, du) = (layout.dx(), layout.du());
    let substeps = cell.substeps();
    cell.reset_observation();
    let mut r = Rollout::zeroed(t, dx, du);
    for s in 0..t {
        cell.observe(&mut r.x[s * dx..(s + 1) * dx]);
        r.distance_mm[s] = cell.true_distance_mm();
        let us = &mut r.u[s * du..(s + 1) * du];
        let info = cell.step_with_inner(substeps, &mut |v, tau| {
            f(s, v, tau);
            if v.step == 0 {
                us.copy_from_slice(tau);
            }
        })?;
        r.contacts[s] = info.contacts as u32;
    }
    r.finish(&mut cell);
    Ok(r)
}
