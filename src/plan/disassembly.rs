//! The narrow passage, planned backwards: a straight motion that takes the grasped part out of
//! the fixed one (found in the CAD), followed in joint space by IK along the line.

use nalgebra::{Isometry3, Translation3, Unit, Vector3};

use crate::robot::IkOptions;
use crate::scene::{CollisionWorld, WorldScratch};
use crate::seed::Rng;

/// A candidate direction and where it came from.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Candidate {
    pub dir: Unit<Vector3<f64>>,
    pub source: String,
}

/// Directions to try, in order: the task's goal axis, the part's axes at the goal, the fixed
/// part's axes (its opening is along one of them for every built-in task), then `sampled`
/// directions spread evenly on the sphere (a Fibonacci lattice: deterministic, no randomness).
pub(crate) fn candidates(
    goal_axis_fixed: &Vector3<f64>,
    fixed_pose: &Isometry3<f64>,
    goal_pose: &Isometry3<f64>,
    sampled: usize,
) -> Vec<Candidate> {
    let mut out: Vec<Candidate> = Vec::new();
    let mut add = |v: Vector3<f64>, source: String| {
        if let Some(d) = Unit::try_new(v, 1e-12)
            && !out.iter().any(|c| c.dir.dot(&d) > 1.0 - 1e-9)
        {
            out.push(Candidate { dir: d, source });
        }
    };
    add(fixed_pose.rotation * goal_axis_fixed, "goal.axis".into());
    let names = ["+x", "-x", "+y", "-y", "+z", "-z"];
    let axes = [
        Vector3::x(),
        -Vector3::x(),
        Vector3::y(),
        -Vector3::y(),
        Vector3::z(),
        -Vector3::z(),
    ];
    for (a, n) in axes.iter().zip(names) {
        add(goal_pose.rotation * a, format!("grasped part {n} axis"));
    }
    for (a, n) in axes.iter().zip(names) {
        add(fixed_pose.rotation * a, format!("fixed part {n} axis"));
    }
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    for k in 0..sampled {
        let z = 1.0 - 2.0 * (k as f64 + 0.5) / sampled as f64;
        let r = (1.0 - z * z).max(0.0).sqrt();
        let phi = golden * k as f64;
        add(
            Vector3::new(r * phi.cos(), r * phi.sin(), z),
            format!("sampled direction #{k}"),
        );
    }
    out
}

/// Outcome of sliding the part (alone, without the arm) along a direction.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Slide {
    /// Freed by the margin after this travel (m).
    Freed(f64),
    /// Penetrates the fixed part after this travel (m).
    Blocked(f64),
    /// Still within the margin after the longest travel tried (m).
    NotFreed(f64),
}

/// Slide the grasped part (alone, without the arm) from `goal` along `dir` until it is beyond
/// the fixed part by `margin`: the travel is the slab travel (the part's lowest point along
/// `dir` passes the fixed part's highest by `margin`, so the distance is at least `margin`),
/// and the translation is checked by a discrete check at `resolution` (the first step, where
/// the part may rest on the fixed part) and shape casting for the rest.
pub(crate) fn slide(
    world: &CollisionWorld,
    goal: &Isometry3<f64>,
    dir: &Unit<Vector3<f64>>,
    margin: f64,
    max_travel: f64,
    resolution: f64,
) -> Slide {
    if world.part_fixed_distance(goal, margin).is_none() {
        return Slide::Blocked(0.0);
    }
    let length = (world.part_fixed_slab_travel(goal, dir) + margin).max(resolution);
    if length > max_travel {
        return Slide::NotFreed(max_travel);
    }
    let first = Translation3::from(dir.into_inner() * resolution) * goal;
    if world.part_fixed_distance(&first, margin).is_none() {
        return Slide::Blocked(resolution);
    }
    if let Some(t) = world.part_fixed_cast(&first, dir, length - resolution) {
        return Slide::Blocked(resolution + t);
    }
    let end = Translation3::from(dir.into_inner() * length) * goal;
    match world.part_fixed_distance(&end, margin) {
        Some(d) if d >= margin * (1.0 - 1e-9) => Slide::Freed(length),
        Some(_) => Slide::NotFreed(length),
        None => Slide::Blocked(length),
    }
}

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

/// Follow the straight line of the part from `goal` along `dir` for `length` (m) with the arm,
/// from `q_goal`: IK every `step` (m) from the previous solution, each edge checked at
/// `resolution` (m) of any point's motion (the part against the fixed part left to the slide
/// when `skip_part_fixed`). Returns the configurations from the goal outwards.
#[allow(clippy::too_many_arguments)]
pub(crate) fn follow_line(
    world: &CollisionWorld,
    q_goal: &[f64],
    goal: &Isometry3<f64>,
    dir: &Unit<Vector3<f64>>,
    length: f64,
    step: f64,
    resolution: f64,
    max_jump: f64,
    ik: &IkOptions,
    rng: &mut Rng,
    s: &mut WorldScratch,
    skip_part_fixed: bool,
) -> Result<Vec<Vec<f64>>, LineFailure> {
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
        let free = if skip_part_fixed {
            world.motion_free_except_part_fixed(&prev, &sol.q, resolution, s, &mut buf)
        } else {
            world.motion_free(&prev, &sol.q, resolution, s, &mut buf)
        };
        if !free {
            let pairs = world.colliding_pairs(&buf.clone(), s);
            return Err(LineFailure::Collision { at: lambda, pairs });
        }
        if !world.is_free(&sol.q, s) {
            let pairs = world.colliding_pairs(&sol.q, s);
            return Err(LineFailure::Collision { at: lambda, pairs });
        }
        out.push(sol.q);
    }
    Ok(out)
}
