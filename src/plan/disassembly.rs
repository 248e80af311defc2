//! The narrow passage, planned backwards: a straight motion that takes the grasped part out of
//! the fixed one (found in the CAD by [`crate::cad::slide`] over [`crate::cad::candidates`]),
//! followed in joint space by IK along the line.

use nalgebra::{Isometry3, Translation3, Unit, Vector3};

use crate::robot::IkOptions;
use crate::scene::{CollisionWorld, Pairs, WorldScratch};
use crate::seed::Rng;

/// Why following a line with the arm failed.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum LineFailure {
    /// IK found no configuration at this travel (m).
    Ik { at: f64, reason: String },
    /// The IK solution jumped (a branch change) at this travel (m) by this much (rad).
    Jump { at: f64, by: f64 },
    /// A collision at this travel (m) between these objects.
    Collision {
        at: f64,
        pairs: Vec<(String, String)>,
    },
}

/// Which collisions [`follow_line`] checks on every edge.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum LineCheck {
    /// Every pair.
    All,
    /// Every pair but the part against the fixed part (left to the slide along the line).
    ExceptPartFixed,
    /// None: a line in the true cell, which the estimated world does not describe.
    None,
}

/// A straight line of the part: from `goal` along `dir` for `length` (m).
pub(crate) struct PartLine<'a> {
    pub goal: &'a Isometry3<f64>,
    pub dir: &'a Unit<Vector3<f64>>,
    pub length: f64,
}

/// How [`follow_line`] follows a line: IK every `step` (m) from the previous solution with
/// `ik`, each edge checked at `resolution` (m) of any point's motion, no joint jumping more
/// than `max_jump` (rad) from one solution to the next.
pub(crate) struct LineSteps<'a> {
    pub step: f64,
    pub resolution: f64,
    pub max_jump: f64,
    pub ik: &'a IkOptions,
}

impl<'a> LineSteps<'a> {
    /// The planner's steps (`line_step`, `max_joint_jump`, `ik`) at `resolution`.
    pub fn of(cfg: &'a super::PlanConfig, resolution: f64) -> LineSteps<'a> {
        LineSteps {
            step: cfg.line_step,
            resolution,
            max_jump: cfg.max_joint_jump,
            ik: &cfg.ik,
        }
    }
}

/// Follow `line` with the arm from `q_goal` as `steps` say, each edge checked as `check`
/// says. Returns the configurations from the goal outwards.
pub(crate) fn follow_line(
    world: &CollisionWorld,
    q_goal: &[f64],
    line: &PartLine<'_>,
    steps: &LineSteps<'_>,
    rng: &mut Rng,
    s: &mut WorldScratch,
    check: LineCheck,
) -> Result<Vec<Vec<f64>>, LineFailure> {
    let PartLine { goal, dir, length } = *line;
    let LineSteps {
        step,
        resolution,
        max_jump,
        ik,
    } = *steps;
    let robot = world.robot();
    let grasp_inv = world.grasp().inverse();
    let n = ((length / step).ceil() as usize).max(1);
    let mut out = vec![q_goal.to_vec()];
    let mut buf = Vec::with_capacity(q_goal.len());
    // One attempt from the previous waypoint and no null-space pull: the line must stay on
    // one IK branch, and a pull towards mid-range would only fight the 1 mm steps.
    let opts = IkOptions {
        max_attempts: 1,
        null_space_gain: 0.0,
        ..ik.clone()
    };
    for j in 1..=n {
        let lambda = length * j as f64 / n as f64;
        let pose = Translation3::from(dir.into_inner() * lambda) * goal;
        let prev = out[j - 1].clone();
        let sol = robot
            .ik(&(pose * grasp_inv), &opts, rng, Some(&prev))
            .map_err(|e| LineFailure::Ik {
                at: lambda,
                reason: e.to_string(),
            })?;
        let jump = sol
            .q
            .iter()
            .zip(&prev)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        if jump > max_jump {
            return Err(LineFailure::Jump {
                at: lambda,
                by: jump,
            });
        }
        // Every pair but the part against the fixed part by conservative advancement at
        // `resolution`; the part against the fixed part was checked by the slide along exactly
        // this translation (the IK waypoints are on it within the IK tolerance, 10 um), and
        // each waypoint is checked with every pair below.
        let free = match check {
            LineCheck::ExceptPartFixed => world.motion_free(
                &prev,
                &sol.q,
                resolution,
                Pairs::ExceptPartFixed,
                s,
                &mut buf,
            ),
            LineCheck::All => world.motion_free(&prev, &sol.q, resolution, Pairs::All, s, &mut buf),
            LineCheck::None => true,
        };
        if !free {
            let pairs = world.colliding_pairs(&buf.clone(), s);
            return Err(LineFailure::Collision { at: lambda, pairs });
        }
        if check != LineCheck::None && !world.is_free(&sol.q, s) {
            let pairs = world.colliding_pairs(&sol.q, s);
            return Err(LineFailure::Collision { at: lambda, pairs });
        }
        out.push(sol.q);
    }
    Ok(out)
}
