//! Forward kinematics, geometric Jacobians and damped-least-squares inverse kinematics of a
//! [`RobotModel`], on nalgebra.
//!
//! Hot paths ([`RobotModel::forward`], [`RobotModel::jacobian`],
//! [`RobotModel::point_jacobian`]) allocate nothing: callers pass the output buffers. Inverse
//! kinematics allocates its scratch once per call and reuses it across iterations and restarts.

use nalgebra::{
    Cholesky, Dyn, Isometry3, Matrix6, OMatrix, Point3, Quaternion, U3, U6, UnitQuaternion,
    Vector3, Vector6,
};
use rand::Rng as _;

use super::error::RobotError;
use super::model::{Inertial, JointKind, RobotModel};
use crate::seed::Rng;

/// Settings of [`RobotModel::ik`] and [`RobotModel::ik_all`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IkOptions {
    /// Position tolerance of the tip origin (m). Default 1e-5.
    pub position_tolerance: f64,
    /// Rotation tolerance (rad, angle of the residual rotation). Default 1e-4.
    pub rotation_tolerance: f64,
    /// Iterations per attempt. Default 100.
    pub max_iterations: usize,
    /// Attempts: the first from `start` (if given), the others from random configurations
    /// within the limits. Default 50.
    pub max_attempts: usize,
    /// Largest change of any joint in one iteration (rad or m). Default 1.0.
    pub max_step: f64,
    /// Gain of the null-space motion towards the middle of the joint ranges (0 = off).
    /// Default 0.05.
    pub null_space_gain: f64,
    /// [`RobotModel::ik_all`]: stop after this many distinct solutions. Default 8.
    pub max_solutions: usize,
    /// [`RobotModel::ik_all`]: two solutions are distinct when some joint differs by more than
    /// this (rad or m). Default 0.05.
    pub distinct_threshold: f64,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            position_tolerance: 1e-5,
            rotation_tolerance: 1e-4,
            max_iterations: 100,
            max_attempts: 50,
            max_step: 1.0,
            null_space_gain: 0.05,
            max_solutions: 8,
            distinct_threshold: 0.05,
        }
    }
}

/// A joint configuration that reaches an IK target within tolerance.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution {
    /// Joint values (rad or m), within the limits; continuous joints wrapped to [-pi, pi].
    pub q: Vec<f64>,
    /// Remaining position error of the tip origin (m).
    pub position_error: f64,
    /// Remaining rotation error (rad).
    pub rotation_error: f64,
    /// Iterations of the successful attempt.
    pub iterations: usize,
    /// Attempts made up to and including the successful one (1 = first try).
    pub attempts: usize,
}

/// The 6-D pose error that takes `current` to `target`, in the base frame: linear (m) then the
/// rotation vector of `target.rotation * current.rotation^-1` (rad).
fn pose_error(target: &Isometry3<f64>, current: &Isometry3<f64>) -> Vector6<f64> {
    let dp = target.translation.vector - current.translation.vector;
    let dr = (target.rotation * current.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

/// Scratch of one IK call (allocated once, reused across iterations and attempts).
struct IkScratch {
    q: Vec<f64>,
    trial: Vec<f64>,
    jac: OMatrix<f64, U6, Dyn>,
    dq: Vec<f64>,
    active: Vec<bool>,
}

/// One attempt's outcome: final configuration is in the scratch.
struct Attempt {
    converged: bool,
    position_error: f64,
    rotation_error: f64,
    iterations: usize,
}

impl RobotModel {
    /// Number of degrees of freedom (actuated joints).
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// `t = t * origin_i * motion_i(q)`, without building the intermediate isometries: the
    /// origin's translation is rotated once, its rotation multiplied only when it is not the
    /// identity, and the joint rotation is the quaternion (cos q/2, axis sin q/2).
    #[inline(always)]
    fn advance(&self, t: &mut Isometry3<f64>, i: usize, q: f64) {
        let j = &self.joints[i];
        let o = &j.origin;
        t.translation.vector += t.rotation * o.translation.vector;
        if o.rotation.w != 1.0 {
            t.rotation *= o.rotation;
        }
        let a = j.axis.as_ref();
        match j.kind {
            JointKind::Revolute | JointKind::Continuous => {
                let (s, c) = (0.5 * q).sin_cos();
                t.rotation *=
                    UnitQuaternion::new_unchecked(Quaternion::new(c, a.x * s, a.y * s, a.z * s));
            }
            JointKind::Prismatic => t.translation.vector += t.rotation * (a * q),
        }
    }

    /// Forward kinematics: the pose of every body frame in the base frame at `q`
    /// (`frames[0]` is the base, `frames[i + 1]` the body moved by joint `i`).
    ///
    /// Panics if `q.len() != dof` or `frames.len() != dof + 1`.
    pub fn forward(&self, q: &[f64], frames: &mut [Isometry3<f64>]) {
        assert_eq!(q.len(), self.dof(), "forward: q has the wrong length");
        assert_eq!(
            frames.len(),
            self.dof() + 1,
            "forward: frames must have dof + 1 entries"
        );
        frames[0] = Isometry3::identity();
        for i in 0..q.len() {
            let mut t = frames[i];
            self.advance(&mut t, i, q[i]);
            frames[i + 1] = t;
        }
    }

    /// Pose of the tip link frame in the base frame at `q`. Panics if `q.len() != dof`.
    pub fn tip_pose(&self, q: &[f64]) -> Isometry3<f64> {
        assert_eq!(q.len(), self.dof(), "tip_pose: q has the wrong length");
        let mut t = Isometry3::identity();
        for (i, &qi) in q.iter().enumerate() {
            self.advance(&mut t, i, qi);
        }
        t * self.tip_offset
    }

    /// Geometric Jacobian of the point `point_in_tip` (tip frame, m) at `q`: rows 0..3 map joint
    /// velocities to the point's linear velocity (m/s), rows 3..6 to the tip's angular velocity
    /// (rad/s), both in the base frame. Returns the tip pose. Panics on wrong lengths.
    pub fn jacobian(
        &self,
        q: &[f64],
        point_in_tip: &Point3<f64>,
        out: &mut OMatrix<f64, U6, Dyn>,
    ) -> Isometry3<f64> {
        assert_eq!(q.len(), self.dof(), "jacobian: q has the wrong length");
        assert_eq!(
            out.ncols(),
            self.dof(),
            "jacobian: out must have dof columns"
        );
        // First pass: store each joint's world origin (rows 0..3) and axis (rows 3..6).
        let mut t = Isometry3::identity();
        for (i, &qi) in q.iter().enumerate() {
            self.advance(&mut t, i, qi);
            let z = t.rotation * self.joints[i].axis.into_inner();
            let o = t.translation.vector;
            let mut c = out.column_mut(i);
            c[0] = o.x;
            c[1] = o.y;
            c[2] = o.z;
            c[3] = z.x;
            c[4] = z.y;
            c[5] = z.z;
        }
        let tip = t * self.tip_offset;
        let p = (tip * point_in_tip).coords;
        for i in 0..q.len() {
            let mut c = out.column_mut(i);
            let o = Vector3::new(c[0], c[1], c[2]);
            let z = Vector3::new(c[3], c[4], c[5]);
            let lin = match self.joints[i].kind {
                JointKind::Prismatic => {
                    c[3] = 0.0;
                    c[4] = 0.0;
                    c[5] = 0.0;
                    z
                }
                _ => z.cross(&(p - o)),
            };
            c[0] = lin.x;
            c[1] = lin.y;
            c[2] = lin.z;
        }
        tip
    }

    /// Linear-velocity Jacobian (3 x dof) of the point `point_in_tip` (tip frame, m): the
    /// point's velocity in the base frame (m/s) per joint velocity. Returns the point's position
    /// in the base frame. Panics on wrong lengths.
    pub fn point_jacobian(
        &self,
        q: &[f64],
        point_in_tip: &Point3<f64>,
        out: &mut OMatrix<f64, U3, Dyn>,
    ) -> Point3<f64> {
        assert_eq!(
            q.len(),
            self.dof(),
            "point_jacobian: q has the wrong length"
        );
        assert_eq!(
            out.ncols(),
            self.dof(),
            "point_jacobian: out must have dof columns"
        );
        // Chains up to 16 joints keep each joint's world axis and origin on the stack; longer
        // ones use v_p = z x p - z x o in two passes over `out`.
        const STACK: usize = 16;
        if q.len() <= STACK {
            let mut zo = [(Vector3::zeros(), Vector3::zeros()); STACK];
            let mut t = Isometry3::identity();
            for (i, &qi) in q.iter().enumerate() {
                self.advance(&mut t, i, qi);
                zo[i] = (
                    t.rotation * self.joints[i].axis.into_inner(),
                    t.translation.vector,
                );
            }
            let p = t * self.tip_offset * point_in_tip;
            for (i, (z, o)) in zo.iter().take(q.len()).enumerate() {
                let v = match self.joints[i].kind {
                    JointKind::Prismatic => *z,
                    _ => z.cross(&(p.coords - o)),
                };
                out.set_column(i, &v);
            }
            return p;
        }
        let mut t = Isometry3::identity();
        for (i, &qi) in q.iter().enumerate() {
            self.advance(&mut t, i, qi);
            let z = t.rotation * self.joints[i].axis.into_inner();
            let v = match self.joints[i].kind {
                JointKind::Prismatic => z,
                _ => -z.cross(&t.translation.vector),
            };
            out.set_column(i, &v);
        }
        let p = t * self.tip_offset * point_in_tip;
        let mut t = Isometry3::identity();
        for (i, &qi) in q.iter().enumerate() {
            self.advance(&mut t, i, qi);
            if self.joints[i].kind != JointKind::Prismatic {
                let z = t.rotation * self.joints[i].axis.into_inner();
                let v = out.column(i) + z.cross(&p.coords);
                out.set_column(i, &v);
            }
        }
        p
    }

    /// Jacobians (3 x dof) of several points on the tip (tip frame, m) from one kinematics pass:
    /// `work` receives the 6 x dof Jacobian of the tip origin, `outs[k]` the Jacobian of
    /// `points[k]`, using v_p = v_o + w x (p - o). Returns the tip pose. Panics on wrong lengths.
    pub fn point_jacobians(
        &self,
        q: &[f64],
        points_in_tip: &[Point3<f64>],
        work: &mut OMatrix<f64, U6, Dyn>,
        outs: &mut [OMatrix<f64, U3, Dyn>],
    ) -> Isometry3<f64> {
        assert_eq!(
            points_in_tip.len(),
            outs.len(),
            "point_jacobians: one output per point"
        );
        let tip = self.jacobian(q, &Point3::origin(), work);
        for (pt, out) in points_in_tip.iter().zip(outs.iter_mut()) {
            assert_eq!(
                out.ncols(),
                self.dof(),
                "point_jacobians: out must have dof columns"
            );
            let r = tip.rotation * pt.coords;
            for i in 0..self.dof() {
                let c = work.column(i);
                let w = Vector3::new(c[3], c[4], c[5]);
                let v = Vector3::new(c[0], c[1], c[2]) + w.cross(&r);
                let mut o = out.column_mut(i);
                o[0] = v.x;
                o[1] = v.y;
                o[2] = v.z;
            }
        }
        tip
    }

    /// The joint limits as (lower, upper); continuous joints give (-pi, pi) so that samplers
    /// have a finite range.
    pub fn sampling_limits(&self) -> Vec<(f64, f64)> {
        self.joints
            .iter()
            .map(|j| match j.kind {
                JointKind::Continuous => (-std::f64::consts::PI, std::f64::consts::PI),
                _ => (j.lower, j.upper),
            })
            .collect()
    }

    /// A configuration drawn uniformly within [`RobotModel::sampling_limits`].
    pub fn random_config(&self, rng: &mut Rng) -> Vec<f64> {
        let mut q = vec![0.0; self.dof()];
        self.random_config_into(rng, &mut q);
        q
    }

    fn random_config_into(&self, rng: &mut Rng, q: &mut [f64]) {
        for (qi, j) in q.iter_mut().zip(&self.joints) {
            *qi = match j.kind {
                JointKind::Continuous => {
                    rng.random_range(-std::f64::consts::PI..std::f64::consts::PI)
                }
                _ => rng.random_range(j.lower..j.upper),
            };
        }
    }

    /// True when every joint value is within its limits (with `slack`, rad or m).
    pub fn within_limits(&self, q: &[f64], slack: f64) -> bool {
        q.len() == self.dof()
            && q.iter()
                .zip(&self.joints)
                .all(|(&v, j)| v >= j.lower - slack && v <= j.upper + slack)
    }

    fn clamp_in_place(&self, q: &mut [f64]) {
        for (v, j) in q.iter_mut().zip(&self.joints) {
            *v = v.clamp(j.lower, j.upper);
        }
    }

    /// The middle of every joint's range (0 for continuous joints).
    pub fn mid_config(&self) -> Vec<f64> {
        self.joints
            .iter()
            .map(|j| match j.kind {
                JointKind::Continuous => 0.0,
                _ => 0.5 * (j.lower + j.upper),
            })
            .collect()
    }

    /// One damped-least-squares (Levenberg-Marquardt) descent from `s.q`.
    fn ik_attempt(&self, target: &Isometry3<f64>, opts: &IkOptions, s: &mut IkScratch) -> Attempt {
        let n = self.dof();
        let mut lambda = 1e-2;
        let mut tip = self.jacobian(&s.q, &Point3::origin(), &mut s.jac);
        let mut e = pose_error(target, &tip);
        let mut it = 0;
        let mut checkpoint = f64::INFINITY;
        let mut stalled = false;
        loop {
            let pe = e.fixed_rows::<3>(0).norm();
            let re = e.fixed_rows::<3>(3).norm();
            if pe <= opts.position_tolerance && re <= opts.rotation_tolerance {
                return Attempt {
                    converged: true,
                    position_error: pe,
                    rotation_error: re,
                    iterations: it,
                };
            }
            // Stall check: every 5 iterations the error must have at least halved, else this
            // start is in a poor basin (limits, singularity) and a restart is cheaper.
            if it % 5 == 0 {
                let en = e.norm_squared();
                if it > 0 && en > 0.5 * checkpoint {
                    stalled = true;
                }
                checkpoint = en;
            }
            if it >= opts.max_iterations || lambda > 1e6 || stalled {
                return Attempt {
                    converged: false,
                    position_error: pe,
                    rotation_error: re,
                    iterations: it,
                };
            }
            it += 1;
            // dq = J_a^T (J_a J_a^T + lambda I)^-1 e over the active joints J_a: a joint that
            // sits on a limit and would be pushed past it is dropped and the step re-solved.
            s.active.iter_mut().for_each(|a| *a = true);
            let mut solved = None;
            for _ in 0..=n {
                let mut jjt = Matrix6::identity() * lambda;
                for i in 0..n {
                    if s.active[i] {
                        let c = s.jac.column(i);
                        jjt += c * c.transpose();
                    }
                }
                let Some(ch) = Cholesky::new(jjt) else { break };
                let y = ch.solve(&e);
                let mut changed = false;
                for i in 0..n {
                    let d = if s.active[i] {
                        s.jac.column(i).dot(&y)
                    } else {
                        0.0
                    };
                    s.dq[i] = d;
                    let j = &self.joints[i];
                    if s.active[i]
                        && ((d < 0.0 && s.q[i] <= j.lower) || (d > 0.0 && s.q[i] >= j.upper))
                    {
                        s.active[i] = false;
                        changed = true;
                    }
                }
                if !changed {
                    solved = Some(ch);
                    break;
                }
            }
            let Some(ch) = solved else {
                lambda *= 10.0;
                continue;
            };
            let mut maxabs = s.dq.iter().fold(0.0f64, |m, d| m.max(d.abs()));
            // Null-space pull towards mid-range, dq += (I - J^+ J) v with v = k (q_mid - q):
            // it moves the redundant joint away from its limits without disturbing the tip.
            // Only during the approach: near the target the damped pseudo-inverse is not an
            // exact projector and the pull would stall the final convergence.
            if opts.null_space_gain > 0.0 && pe > 1e-3 {
                // J^+ J v = J_a^T (J_a J_a^T + lambda I)^-1 J_a v.
                let mut jv = Vector6::zeros();
                for i in 0..n {
                    let j = &self.joints[i];
                    let v = match j.kind {
                        _ if !s.active[i] => 0.0,
                        JointKind::Continuous => 0.0,
                        _ => opts.null_space_gain * (0.5 * (j.lower + j.upper) - s.q[i]),
                    };
                    s.trial[i] = v;
                    jv += s.jac.column(i) * v;
                }
                let w = ch.solve(&jv);
                for i in 0..n {
                    if s.active[i] {
                        s.dq[i] += s.trial[i] - s.jac.column(i).dot(&w);
                    }
                }
                maxabs = s.dq.iter().fold(0.0, |m, d| m.max(d.abs()));
            }
            let scale = if maxabs > opts.max_step {
                opts.max_step / maxabs
            } else {
                1.0
            };
            for i in 0..n {
                s.trial[i] = s.q[i] + scale * s.dq[i];
            }
            self.clamp_in_place(&mut s.trial);
            let t_tip = self.tip_pose(&s.trial);
            let e_trial = pose_error(target, &t_tip);
            if e_trial.norm_squared() < e.norm_squared() {
                std::mem::swap(&mut s.q, &mut s.trial);
                lambda = (lambda * 0.2).max(1e-10);
                tip = self.jacobian(&s.q, &Point3::origin(), &mut s.jac);
                e = pose_error(target, &tip);
            } else {
                lambda *= 8.0;
            }
        }
    }

    fn wrap_continuous(&self, q: &mut [f64]) {
        for (v, j) in q.iter_mut().zip(&self.joints) {
            if j.kind == JointKind::Continuous {
                *v = (*v + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI)
                    - std::f64::consts::PI;
            }
        }
    }

    fn joints_at_limit(&self, q: &[f64]) -> Vec<(String, f64, f64)> {
        q.iter()
            .zip(&self.joints)
            .filter_map(|(&v, j)| {
                let tol = 1e-6;
                if (v - j.lower).abs() < tol {
                    Some((j.name.clone(), v, j.lower))
                } else if (v - j.upper).abs() < tol {
                    Some((j.name.clone(), v, j.upper))
                } else {
                    None
                }
            })
            .collect()
    }

    /// Runs attempts until `accept` returns a value; otherwise the error describes the best
    /// failed attempt.
    fn ik_run<T>(
        &self,
        target: &Isometry3<f64>,
        opts: &IkOptions,
        rng: &mut Rng,
        start: Option<&[f64]>,
        mut accept: impl FnMut(IkSolution) -> Option<T>,
    ) -> Result<T, RobotError> {
        let n = self.dof();
        if let Some(s) = start
            && s.len() != n
        {
            return Err(RobotError::WrongDof {
                got: s.len(),
                dof: n,
            });
        }
        for (field, value) in [
            ("position_tolerance", opts.position_tolerance),
            ("rotation_tolerance", opts.rotation_tolerance),
            ("max_step", opts.max_step),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(RobotError::BadIkOptions { field, value });
            }
        }
        if !(opts.null_space_gain.is_finite() && opts.null_space_gain >= 0.0) {
            return Err(RobotError::BadIkOptions {
                field: "null_space_gain",
                value: opts.null_space_gain,
            });
        }
        if !target.translation.vector.iter().all(|v| v.is_finite())
            || !target.rotation.coords.iter().all(|v| v.is_finite())
        {
            return Err(RobotError::BadIkOptions {
                field: "target (not finite)",
                value: f64::NAN,
            });
        }
        let mut s = IkScratch {
            q: vec![0.0; n],
            trial: vec![0.0; n],
            jac: OMatrix::<f64, U6, Dyn>::zeros(n),
            dq: vec![0.0; n],
            active: vec![true; n],
        };
        // (score, position error, rotation error, joints at a limit) of the best failure.
        type Failure = (f64, f64, f64, Vec<(String, f64, f64)>);
        let mut best: Option<Failure> = None;
        let attempts = opts.max_attempts.max(1);
        for a in 0..attempts {
            match (a, start) {
                (0, Some(st)) => {
                    s.q.copy_from_slice(st);
                    self.clamp_in_place(&mut s.q);
                }
                _ => self.random_config_into(rng, &mut s.q),
            }
            let r = self.ik_attempt(target, opts, &mut s);
            if r.converged {
                let mut q = s.q.clone();
                self.wrap_continuous(&mut q);
                let done = accept(IkSolution {
                    q,
                    position_error: r.position_error,
                    rotation_error: r.rotation_error,
                    iterations: r.iterations,
                    attempts: a + 1,
                });
                if let Some(v) = done {
                    return Ok(v);
                }
            } else {
                let score = r.position_error + 0.1 * r.rotation_error;
                if best.as_ref().is_none_or(|b| score < b.0) {
                    best = Some((
                        score,
                        r.position_error,
                        r.rotation_error,
                        self.joints_at_limit(&s.q),
                    ));
                }
            }
        }
        let (_, position_error, rotation_error, joints_at_limit) =
            best.unwrap_or((0.0, 0.0, 0.0, Vec::new()));
        Err(RobotError::IkFailed {
            attempts,
            position_error,
            rotation_error,
            joints_at_limit,
        })
    }

    /// Inverse kinematics: a configuration within the joint limits whose tip pose is
    /// `target_tip` (base frame) within the tolerances of `opts`. The first attempt starts from
    /// `start` (if given), later ones from random in-limit configurations drawn from `rng`.
    /// Damped least squares with adaptive damping, a step bound, clamping to the limits and a
    /// null-space pull towards mid-range.
    pub fn ik(
        &self,
        target_tip: &Isometry3<f64>,
        opts: &IkOptions,
        rng: &mut Rng,
        start: Option<&[f64]>,
    ) -> Result<IkSolution, RobotError> {
        self.ik_run(target_tip, opts, rng, start, Some)
    }

    /// Several distinct IK solutions (up to `opts.max_solutions`, from all `opts.max_attempts`
    /// attempts), sorted by distance (max-abs joint difference) to `start` when given, so that
    /// a planner can take the first collision-free one. Errors only when none was found.
    pub fn ik_all(
        &self,
        target_tip: &Isometry3<f64>,
        opts: &IkOptions,
        rng: &mut Rng,
        start: Option<&[f64]>,
    ) -> Result<Vec<IkSolution>, RobotError> {
        let mut sols: Vec<IkSolution> = Vec::new();
        let max = opts.max_solutions.max(1);
        let r = self.ik_run(target_tip, opts, rng, start, |sol| {
            let distinct = sols.iter().all(|o| {
                o.q.iter()
                    .zip(&sol.q)
                    .any(|(a, b)| (a - b).abs() > opts.distinct_threshold)
            });
            if distinct {
                sols.push(sol);
            }
            (sols.len() >= max).then_some(())
        });
        if sols.is_empty() {
            r?;
        }
        if let Some(st) = start {
            let d = |q: &[f64]| {
                q.iter()
                    .zip(st)
                    .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
            };
            sols.sort_by(|a, b| d(&a.q).total_cmp(&d(&b.q)));
        }
        Ok(sols)
    }

    /// The configuration that puts the grasped part at `part_world` (base frame) when it is
    /// held at `grasp` (the part's pose in the tip frame): IK on the tip target
    /// `part_world * grasp^-1`.
    pub fn config_for_part_pose(
        &self,
        part_world: &Isometry3<f64>,
        grasp: &Isometry3<f64>,
        opts: &IkOptions,
        rng: &mut Rng,
        start: Option<&[f64]>,
    ) -> Result<IkSolution, RobotError> {
        self.ik(&(part_world * grasp.inverse()), opts, rng, start)
    }

    /// Mass properties of the moving bodies in their body frames: entry `i` belongs to the body
    /// moved by joint `i` (`bodies[i + 1]`); a body without inertial (only possible for a
    /// hand-built model) gives zero mass.
    pub fn body_inertials(&self) -> Vec<Inertial> {
        self.bodies
            .iter()
            .skip(1)
            .map(|b| {
                b.inertial.unwrap_or(Inertial {
                    mass: 0.0,
                    com: Point3::origin(),
                    inertia: nalgebra::Matrix3::zeros(),
                })
            })
            .collect()
    }

    /// Diagonal of the joint-space mass matrix at `q`:
    /// M(q) = sum over bodies b of J_b^T diag(m_b I3, I_b) J_b, with J_b the Jacobian of body
    /// b's centre of mass (linear rows) and angular velocity, I_b its inertia about the centre
    /// of mass in base-frame axes. So
    /// M_ii = sum_{b moved by joint i} m_b |z_i x (c_b - o_i)|^2 + z_i^T I_b z_i (kg m^2 for a
    /// revolute joint, kg for a prismatic one). Panics if `q.len() != dof`.
    pub fn mass_matrix_diagonal(&self, q: &[f64]) -> Vec<f64> {
        let n = self.dof();
        let mut frames = vec![Isometry3::identity(); n + 1];
        self.forward(q, &mut frames);
        let inertials = self.body_inertials();
        let mut diag = vec![0.0; n];
        for (i, d) in diag.iter_mut().enumerate() {
            let z = frames[i + 1].rotation * self.joints[i].axis.into_inner();
            let o = frames[i + 1].translation.vector;
            for (b, inr) in inertials.iter().enumerate().skip(i) {
                let f = &frames[b + 1];
                let c = (f * inr.com).coords;
                match self.joints[i].kind {
                    JointKind::Prismatic => *d += inr.mass,
                    _ => {
                        let r = f.rotation.to_rotation_matrix();
                        let iw = r.matrix() * inr.inertia * r.matrix().transpose();
                        *d += inr.mass * z.cross(&(c - o)).norm_squared() + z.dot(&(iw * z));
                    }
                }
            }
        }
        diag
    }

    /// The PD warm start's default diagonal G: the diagonal of the joint-space mass matrix
    /// ([`RobotModel::mass_matrix_diagonal`]) at the middle of the joint ranges
    /// ([`RobotModel::mid_config`]). With u = G [Kp (q* - q) + Kd (qd* - qd)], each joint then
    /// behaves like a unit-inertia second-order system with natural frequency sqrt(Kp) (rad/s)
    /// and damping Kd, which is why Kp is in 1/s^2 and Kd in 1/s.
    pub fn default_g(&self) -> Vec<f64> {
        self.mass_matrix_diagonal(&self.mid_config())
    }
}
