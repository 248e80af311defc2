//! Drafting a task from the operator's own CAD (`fitbench new-task`).
//!
//! CAD tools export each part of an assembly in the assembly's frame, so the two files already
//! say where the grasped part sits on the fixed one: the goal is the identity between the two
//! mesh frames. The draft finds from the collision geometry the direction in which the grasped
//! part comes out of the fixed one ([`crate::cad::find_pull_out`]: whichever way it goes in),
//! measures the insertion depth along it and the fit's clearance across it
//! ([`crate::cad::fit_clearance`]), puts the fixed part on the table in front of the arm (on a
//! fixture where the arm would otherwise come too close to the table at the goal), picks
//! a grasp with the palm over the part's outer end, pushing along the insertion (the top grasp
//! for a part that goes in from above), that the arm can reach at the goal and at both starts
//! and that keeps clear of the table wherever the fixed part's estimate may put the goal,
//! and writes an `easy` start (pulled straight back along the axis from the goal) and a `hard`
//! start (on the table beside the fixed part, standing on its leading end, turned).

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::cad::{self, CadError, Mesh};
use crate::robot::{IkOptions, RobotModel, default_robot, guess_chain};
use crate::seed::{Purpose, SeedTree};
use crate::task::{CollisionKind, LengthUnit, PoseSpec};

/// Errors of drafting a task.
#[derive(Debug, thiserror::Error)]
pub enum DraftError {
    /// A mesh is unusable.
    #[error("{file}: {source}")]
    Cad {
        /// The mesh file.
        file: String,
        /// Why.
        source: Box<CadError>,
    },
    /// The robot is unusable.
    #[error("{file}: {message}")]
    Robot {
        /// The URDF.
        file: String,
        /// Why.
        message: String,
    },
    /// No straight motion takes the grasped part out of the fixed part.
    #[error(
        "{grasped}: no straight motion takes the grasped part out of {fixed} (tried the six axes, the grasped part's face normals and principal axes and {sampled} directions over the sphere, from the goal: the identity between the two mesh frames); check that both files are exported in the assembly frame and that the parts do not overlap there"
    )]
    NoPullOut {
        /// The grasped part's file.
        grasped: String,
        /// The fixed part's file.
        fixed: String,
        /// How many directions spread over the sphere were tried after the axes and normals.
        sampled: usize,
    },
    /// No grasp candidate is reachable at the goal and both starts.
    #[error(
        "no top grasp of {grasped} is reachable at the goal and both starts with the fixed part at {fixed_xy:?} m; tried {tried} grasp points. Move the fixed part (fixed.pose) or write the grasp by hand"
    )]
    NoGrasp {
        /// The grasped part's file.
        grasped: String,
        /// Where the fixed part was put (x, y).
        fixed_xy: [f64; 2],
        /// How many grasp points were tried.
        tried: usize,
    },
}

/// What to draft from.
#[derive(Debug, Clone)]
pub struct DraftInput {
    /// The directory the task will live in (paths are written relative to it when possible).
    pub dir: PathBuf,
    /// The fixed part's mesh.
    pub fixed: PathBuf,
    /// The grasped part's mesh.
    pub grasped: PathBuf,
    /// The unit both meshes are written in.
    pub unit: LengthUnit,
    /// The robot's URDF (None: fitbench's default arm, written next to the task).
    pub robot: Option<PathBuf>,
    /// Where to put the fixed part's centre on the table (x, y in m).
    pub fixed_xy: [f64; 2],
}

/// A drafted task.
#[derive(Debug, Clone)]
pub struct Draft {
    /// The commented task.toml.
    pub task_toml: String,
    /// Extra files to write next to it (the default robot's URDF), relative to the task dir.
    pub files: Vec<(PathBuf, Vec<u8>)>,
    /// What the draft decided, for the operator.
    pub notes: Vec<String>,
}

/// The file name of `p` for a TOML string (quotes and backslashes dropped).
fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().replace(['"', '\\'], ""))
        .unwrap_or_default()
}

/// `to` relative to `dir` when both are under a common ancestor, otherwise absolute.
fn relative(dir: &Path, to: &Path) -> String {
    let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let (d, t) = (abs(dir), abs(to));
    let dc: Vec<_> = d.components().collect();
    let tc: Vec<_> = t.components().collect();
    let common = dc.iter().zip(&tc).take_while(|(a, b)| a == b).count();
    // Sharing only the root (or nothing) is not worth a relative path.
    if common <= 1 {
        return t.display().to_string();
    }
    let mut out = PathBuf::new();
    for _ in common..dc.len() {
        out.push("..");
    }
    for c in &tc[common..] {
        out.push(c);
    }
    out.display().to_string().replace('\\', "/")
}

/// The collision approximation that keeps a part's shape: its OBJ pieces when it has several,
/// one hull when it is convex, VHACD otherwise.
fn choose_collision(mesh: &Mesh) -> CollisionKind {
    if mesh.groups.len() > 1 {
        return CollisionKind::ConvexPieces;
    }
    match cad::part_geometry(mesh.clone(), CollisionKind::ConvexPieces, 64) {
        Ok(_) => CollisionKind::ConvexHull,
        Err(_) => CollisionKind::Decompose,
    }
}

fn fmt_pose(p: &PoseSpec) -> String {
    let f = |v: f64| {
        let r = (v * 1e6).round() / 1e6;
        if r == 0.0 {
            "0.0".to_string()
        } else {
            format!("{r:?}")
        }
    };
    format!(
        "{{ xyz = [{}, {}, {}], rpy = [{}, {}, {}] }}",
        f(p.xyz[0]),
        f(p.xyz[1]),
        f(p.xyz[2]),
        f(p.rpy[0]),
        f(p.rpy[1]),
        f(p.rpy[2])
    )
}

/// Whether the arm clears the table at the goal wherever the default `[noise]` lets the
/// planner's estimate of the fixed part put it, to three standard deviations: the fixed part
/// and the goal lowered by 3 `fixed_pos_mm` and tilted by 3 `fixed_rot_deg` about each
/// horizontal axis through the fixed part's origin, some IK solution at each of the four with
/// no arm body in collision (the planner plans against the estimate, so an arm that only just
/// clears the table at the true goal hits it in some trials; the lowered parts' own contacts,
/// a part on a thin floor, do not count).
fn arm_clears_table_lowered(
    mut world: crate::scene::CollisionWorld,
    goal: &Isometry3<f64>,
    grasp: &Isometry3<f64>,
    rng: &mut crate::seed::Rng,
) -> bool {
    let noise = crate::task::NoiseSpec::default();
    let fixed = *world.fixed_pose();
    let o = fixed.translation.vector;
    let down = Translation3::new(0.0, 0.0, -3.0 * noise.fixed_pos_mm * 1e-3);
    let tilt = 3.0 * noise.fixed_rot_deg.to_radians();
    let mut s = world.scratch();
    [Vector3::x(), -Vector3::x(), Vector3::y(), -Vector3::y()]
        .iter()
        .all(|h| {
            let turn = Isometry3::from_parts(down, UnitQuaternion::identity())
                * Isometry3::translation(o.x, o.y, o.z)
                * Isometry3::rotation(h * tilt)
                * Isometry3::translation(-o.x, -o.y, -o.z);
            world.set_fixed_pose(&(turn * fixed));
            let target = turn * goal * grasp.inverse();
            world
                .robot()
                .ik_all(&target, &IkOptions::default(), rng, None)
                .is_ok_and(|sols| {
                    sols.iter().any(|sol| {
                        world
                            .colliding_pairs(&sol.q, &mut s)
                            .iter()
                            .all(|(a, b)| !a.starts_with("arm body") && !b.starts_with("arm body"))
                    })
                })
        })
}

/// A grasp candidate: the tool point, the grasp, how it holds the part and its palm direction,
/// all in the part frame.
type GraspCandidate<'a> = (Point3<f64>, Isometry3<f64>, &'a str, Vector3<f64>);

/// A grasp the draft may write: the tool point, the grasp, how it holds the part, and the hard
/// start that fits it.
type GraspChoice<'a> = (Point3<f64>, Isometry3<f64>, &'a str, Isometry3<f64>);

/// The fixture's height steps (m): 20 mm. A part whose goal leaves the arm too close to the
/// table is raised by these.
const FIXTURE_STEP_M: f64 = 0.02;

/// The most fixture steps tried: up to 200 mm above the table.
const FIXTURE_STEPS: usize = 10;

/// The candidates' outcome with the fixed part at one place, each the first in candidate order:
/// `chosen` reaches the goal and both starts without collision and clears the table with the
/// goal where the estimate may put it; `free_at_goal` only the first two; `reachable` only
/// reaches them.
struct GraspSearch<'a> {
    chosen: Option<GraspChoice<'a>>,
    free_at_goal: Option<GraspChoice<'a>>,
    reachable: Option<GraspChoice<'a>>,
}

/// Tries the grasp candidates in order with the fixed part at `fixed_pose` (the goal and the
/// easy start with it); stops at the first that is `chosen`.
fn choose_grasp<'a>(
    robot: &std::sync::Arc<RobotModel>,
    (grasped_geom, fixed_geom): (&crate::cad::PartGeometry, &crate::cad::PartGeometry),
    candidates: &[GraspCandidate<'a>],
    hard_for: &dyn Fn(&Vector3<f64>) -> Isometry3<f64>,
    (fixed_pose, goal_world, easy): (Isometry3<f64>, Isometry3<f64>, Isometry3<f64>),
) -> GraspSearch<'a> {
    let tree = SeedTree::new(0);
    let opts = IkOptions::default();
    let mut out = GraspSearch {
        chosen: None,
        free_at_goal: None,
        reachable: None,
    };
    for (i, (p, grasp, how, palm)) in candidates.iter().enumerate() {
        let hard = hard_for(palm);
        let poses = [goal_world, easy, hard];
        let ok = poses.iter().enumerate().all(|(k, pose)| {
            let mut rng = tree.rng(Purpose::Ik, &[i as u64, k as u64]);
            robot
                .config_for_part_pose(pose, grasp, &opts, &mut rng, None)
                .is_ok()
        });
        if !ok {
            continue;
        }
        let choice = (*p, *grasp, *how, hard);
        out.reachable.get_or_insert(choice);
        // As `fitbench show` checks: some IK solution at each pose is free of collisions.
        let Ok(world) = crate::scene::CollisionWorld::new(
            robot.clone(),
            (grasped_geom, "grasped"),
            grasp,
            (fixed_geom, "fixed"),
            &fixed_pose,
            &crate::task::TableSpec::default(),
            &crate::scene::WorldConfig::default(),
        ) else {
            continue;
        };
        let mut scratch = world.scratch();
        let free = poses.iter().enumerate().all(|(k, pose)| {
            let mut rng = tree.rng(Purpose::Ik, &[i as u64, k as u64, 1]);
            robot
                .ik_all(&(pose * grasp.inverse()), &opts, &mut rng, None)
                .is_ok_and(|sols| sols.iter().any(|s| world.is_free(&s.q, &mut scratch)))
        });
        if !free {
            continue;
        }
        out.free_at_goal.get_or_insert(choice);
        let mut rng = tree.rng(Purpose::Ik, &[i as u64, 3, 1]);
        if arm_clears_table_lowered(world, &goal_world, grasp, &mut rng) {
            out.chosen = Some(choice);
            break;
        }
    }
    out
}

/// The palm pointing along `-axis` (the insertion direction, part frame) at `tool_point`,
/// fingers closing along `e1` (normal to `axis`): tip x = -axis, y = e1, z = -(axis x e1). For
/// `axis` = +z and `e1` = +x, the top grasp: palm down, fingers closing along the part's x.
fn axis_grasp(axis: &Vector3<f64>, e1: &Vector3<f64>, tool_point: &Point3<f64>) -> Isometry3<f64> {
    let r_part_tip =
        nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[
            -axis,
            *e1,
            -axis.cross(e1),
        ]));
    let tip_in_part = Isometry3::from_parts(
        Translation3::from(tool_point.coords),
        UnitQuaternion::from_rotation_matrix(&r_part_tip),
    );
    tip_in_part.inverse()
}

/// Grasp points over the end of `mesh` along `axis`: 6 mm (at most a third of its length)
/// inside its outermost point, at the centre of its extent across the axis, then half-way and
/// 0.8 of the way out along `e1` and `e2`, both ways.
fn grasp_points(
    mesh: &Mesh,
    axis: &Vector3<f64>,
    e1: &Vector3<f64>,
    e2: &Vector3<f64>,
) -> Vec<Point3<f64>> {
    let range = |d: &Vector3<f64>| {
        mesh.vertices
            .iter()
            .map(|p| p.coords.dot(d))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            })
    };
    let (s0, s1) = range(axis);
    let (u0, u1) = range(e1);
    let (v0, v1) = range(e2);
    let h = (s1 - s0).max(1e-3);
    let st = s1 - (0.006f64).min(h / 3.0);
    let (cu, cv) = ((u0 + u1) / 2.0, (v0 + v1) / 2.0);
    let (hu, hv) = ((u1 - u0) / 2.0, (v1 - v0) / 2.0);
    let at = |u: f64, v: f64| Point3::from(e1 * u + e2 * v + axis * st);
    let mut out = vec![at(cu, cv)];
    for f in [0.5, 0.8] {
        for (du, dv) in [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
            out.push(at(cu + du * f * hu, cv + dv * f * hv));
        }
    }
    out
}

fn fmt_num(v: f64) -> String {
    let r = (v * 1e6).round() / 1e6;
    if r == 0.0 {
        "0.0".to_string()
    } else {
        format!("{r:?}")
    }
}

/// Draft a task from two meshes in the assembly frame.
pub fn draft_task(input: &DraftInput) -> Result<Draft, DraftError> {
    let (fixed, grasped) = load_parts(input)?;
    let (flo, fhi) = cad::bbox(&fixed);
    let mut notes = Vec::new();

    let (robot, urdf_rel, base, tip, files) = draft_robot(input, &mut notes)?;
    let col = draft_collision(input, (&fixed, &grasped), &mut notes)?;
    // Both meshes are in the assembly frame: the goal is the identity between them, and the
    // axis is found in the fixed part's frame.
    let (pull, depth, clearance) = pull_out(input, (&col.pair, &col.grasped), &mut notes)?;
    let axis = pull.axis.into_inner();

    // The fixed part stands with its footprint centred at fixed_xy, on the table (z = 0) or,
    // where the arm would otherwise come too close to the table at the goal, on a fixture.
    let placement = Placement {
        fixed_xy: input.fixed_xy,
        fc: Vector3::new((flo.x + fhi.x) / 2.0, (flo.y + fhi.y) / 2.0, flo.z),
        axis,
        lift: depth + 0.02,
    };
    let from_z = 1.0 - axis.z.clamp(-1.0, 1.0);
    // Hard: on the table 15 cm towards the robot and 20 cm to the left, turned 1.2 rad about z,
    // lying so that the grasp's palm points down (a part held over its outer end stands on its
    // leading end; with the top grasp it lies as at the goal).
    let hard_for = |palm: &Vector3<f64>| hard_start(&grasped, input.fixed_xy, palm);

    // Grasp: the palm over the part's outer end, pointing along the insertion, 6 mm inside the
    // end; the centre first, then outwards; then (for a part that does not go in from above)
    // the top grasp, palm down; then the first again turned about the axis. The first the arm
    // reaches without collision at the goal and both starts, and still clears the table with
    // the goal where the estimate may put it, wins; else the first without collision (with a
    // warning); else the first it reaches.
    let (e1, e2) = cad::normal_basis(&pull.axis, &Vector3::x());
    let (e1, e2) = (e1.into_inner(), e2.into_inner());
    let candidates = grasp_candidates(&grasped, &axis, (e1, e2), from_z);
    let robot = std::sync::Arc::new(robot);
    let geoms = (&col.grasped, &col.fixed);
    let (height, search) = grasp_at_lowest_fixture(
        &robot,
        geoms,
        &candidates,
        &hard_for,
        &placement,
        &mut notes,
    );
    let (fixed_pose, _, easy) = placement.at(height);
    let (_, grasp, how, hard) = pick_grasp(input, search, candidates.len(), &mut notes)?;
    let ee = draft_ee_points(&grasped, &axis, (e1, e2));
    let toml = task_toml(&Drafted {
        input,
        robot: (&urdf_rel, &base, &tip),
        collision: col.kinds,
        height,
        fixed_pose,
        grasp,
        how,
        ee,
        axis,
        axis_source: &pull.source,
        depth,
        lift: placement.lift,
        clearance: &clearance,
        easy,
        hard,
    });
    Ok(Draft {
        task_toml: toml,
        files,
        notes,
    })
}

/// The fixed and grasped meshes of `input`, in metres.
fn load_parts(input: &DraftInput) -> Result<(Mesh, Mesh), DraftError> {
    let load = |p: &Path| {
        cad::load_mesh_file(p, input.unit).map_err(|e| DraftError::Cad {
            file: p.display().to_string(),
            source: Box::new(e),
        })
    };
    let (fixed, _) = load(&input.fixed)?;
    let (grasped, _) = load(&input.grasped)?;
    Ok((fixed, grasped))
}

/// A draft's collision geometry: the kinds chosen for the fixed and grasped parts, their
/// geometry, and the pair the CAD checks run on.
struct DraftCollision {
    kinds: (CollisionKind, CollisionKind),
    fixed: cad::PartGeometry,
    grasped: cad::PartGeometry,
    pair: cad::PartPair,
}

/// [`DraftCollision`] of the `fixed` and `grasped` meshes (a grasped part that would be a
/// trimesh is decomposed instead), the kinds noted in `notes`.
fn draft_collision(
    input: &DraftInput,
    (fixed, grasped): (&Mesh, &Mesh),
    notes: &mut Vec<String>,
) -> Result<DraftCollision, DraftError> {
    let fk = choose_collision(fixed);
    let gk = match choose_collision(grasped) {
        CollisionKind::Trimesh => CollisionKind::Decompose,
        k => k,
    };
    notes.push(format!(
        "collision: fixed {}, grasped {}",
        fk.name(),
        gk.name()
    ));
    let geometry = |m: &Mesh, k: CollisionKind, p: &Path| {
        cad::part_geometry(m.clone(), k, 64).map_err(|e| DraftError::Cad {
            file: p.display().to_string(),
            source: Box::new(e),
        })
    };
    let fixed_geom = geometry(fixed, fk, &input.fixed)?;
    let grasped_geom = geometry(grasped, gk, &input.grasped)?;
    let pair = cad::PartPair::from_geometry(
        &grasped_geom,
        &fixed_geom,
        crate::scene::WorldConfig::default().touch_tolerance,
    )
    .map_err(|e| DraftError::Cad {
        file: input.grasped.display().to_string(),
        source: Box::new(CadError::Hull {
            piece: "collision geometry".into(),
            reason: e.to_string(),
        }),
    })?;
    Ok(DraftCollision {
        kinds: (fk, gk),
        fixed: fixed_geom,
        grasped: grasped_geom,
        pair,
    })
}

/// Where a draft puts the fixed part: its footprint's centre `fc` (bottom centre of its
/// bounding box, assembly frame) over `fixed_xy`, and the easy start `lift` m out along `axis`.
struct Placement {
    fixed_xy: [f64; 2],
    fc: Vector3<f64>,
    axis: Vector3<f64>,
    lift: f64,
}

impl Placement {
    /// The fixed part's pose standing `height` m above the table, the goal in the world
    /// there, and the easy start.
    fn at(&self, height: f64) -> (Isometry3<f64>, Isometry3<f64>, Isometry3<f64>) {
        let goal_rel = Isometry3::identity();
        let fixed_pose = Isometry3::translation(
            self.fixed_xy[0] - self.fc.x,
            self.fixed_xy[1] - self.fc.y,
            height - self.fc.z,
        );
        let goal_world = fixed_pose * goal_rel;
        let easy = Translation3::from(fixed_pose.rotation * self.axis * self.lift) * goal_world;
        (fixed_pose, goal_world, easy)
    }
}

/// The lowest fixture height (none first, then [`FIXTURE_STEP_M`] steps) at which a grasp
/// clears the table with the goal where the estimate may put it, and the grasp search there;
/// else the part on the table. A fixture is noted in `notes`.
fn grasp_at_lowest_fixture<'a>(
    robot: &std::sync::Arc<RobotModel>,
    geoms: (&cad::PartGeometry, &cad::PartGeometry),
    candidates: &[GraspCandidate<'a>],
    hard_for: &dyn Fn(&Vector3<f64>) -> Isometry3<f64>,
    placement: &Placement,
    notes: &mut Vec<String>,
) -> (f64, GraspSearch<'a>) {
    let at = |h: f64| choose_grasp(robot, geoms, candidates, hard_for, placement.at(h));
    let on_table = at(0.0);
    let (height, search) = if on_table.chosen.is_some() {
        (0.0, on_table)
    } else {
        (1..=FIXTURE_STEPS)
            .map(|k| k as f64 * FIXTURE_STEP_M)
            .map(|h| (h, at(h)))
            .find(|(_, s)| s.chosen.is_some())
            .unwrap_or((0.0, on_table))
    };
    if height > 0.0 {
        notes.push(format!(
            "fixed part: on a fixture {:.0} mm high, the lowest at which the arm clears the table at the goal wherever the estimate may put it (edit fixed.pose to change it)",
            height * 1e3
        ));
    }
    (height, search)
}

/// The grasp a draft writes from `search`: the one chosen, else the first free at the goal
/// (with a warning in `notes`), else the first reachable; an error naming the `tried`
/// candidates when there is none. The grasp is noted in `notes`.
fn pick_grasp<'a>(
    input: &DraftInput,
    search: GraspSearch<'a>,
    tried: usize,
    notes: &mut Vec<String>,
) -> Result<GraspChoice<'a>, DraftError> {
    let GraspSearch {
        chosen,
        free_at_goal,
        reachable,
    } = search;
    let Some((tool, grasp, how, hard)) = chosen.or(free_at_goal).or(reachable) else {
        return Err(DraftError::NoGrasp {
            grasped: input.grasped.display().to_string(),
            fixed_xy: input.fixed_xy,
            tried,
        });
    };
    if chosen.is_none() && free_at_goal.is_some() {
        notes.push(format!(
            "warning: at the goal the arm clears the table by less than the error of the fixed \
             part's estimate (3 standard deviations of [noise] fixed_pos_mm and fixed_rot_deg), \
             so some trials will plan to a goal in collision, and no fixture up to {:.0} mm high \
             helped; move the fixed part (fixed.pose) or write a grasp that keeps the arm higher",
            FIXTURE_STEPS as f64 * FIXTURE_STEP_M * 1e3
        ));
    }
    notes.push(format!("grasp: {how}, at [{:.1}, {:.1}, {:.1}] mm of the grasped part (edit grasped.grasp to change it)", tool.x * 1e3, tool.y * 1e3, tool.z * 1e3));
    Ok((tool, grasp, how, hard))
}

/// The direction the grasped part slides out of the fixed part in at the goal (the assembly
/// frame's identity), the insertion depth along it (m, within 5 to 500 mm) and the clearance
/// measured there, each noted in `notes`.
fn pull_out(
    input: &DraftInput,
    (pair, grasped_geom): (&cad::PartPair, &cad::PartGeometry),
    notes: &mut Vec<String>,
) -> Result<(cad::PullOut, f64, Option<cad::FitClearance>), DraftError> {
    let goal_rel = Isometry3::identity();
    let pull_cfg = cad::PullOutConfig::default();
    let pull = cad::find_pull_out(pair, grasped_geom, &goal_rel, &pull_cfg).ok_or_else(|| {
        DraftError::NoPullOut {
            grasped: input.grasped.display().to_string(),
            fixed: input.fixed.display().to_string(),
            sampled: pull_cfg.sampled,
        }
    })?;
    let axis = pull.axis.into_inner();
    notes.push(format!(
        "axis: [{:.4}, {:.4}, {:.4}] (the grasped part slides out this way; refined from {}, {} of {} directions tried freed it; constrained over {:.1} mm)",
        axis.x,
        axis.y,
        axis.z,
        pull.source,
        pull.freed,
        pull.tried,
        pull.stretch * 1e3
    ));
    let depth = pull.depth.clamp(0.005, 0.5);
    let clearance = cad::fit_clearance(pair, &goal_rel, &pull.axis, depth);
    match &clearance {
        Some(c) => notes.push(format!(
            "clearance: {:.3} mm diametral, measured on the collision geometry at the goal",
            c.diametral_mm
        )),
        None => notes.push(
            "clearance: none measured (the grasped part is not held across the axis at the goal)"
                .into(),
        ),
    }
    Ok((pull, depth, clearance))
}

/// The hard start of a grasp whose palm points along `palm` (in the part's frame): the part
/// on the table 15 cm towards the robot and 20 cm to the left of `fixed_xy`, turned 1.2 rad
/// about z, lying so that the palm points down.
fn hard_start(grasped: &Mesh, fixed_xy: [f64; 2], palm: &Vector3<f64>) -> Isometry3<f64> {
    let down = -Vector3::z();
    let up = if palm.dot(&down) > 1.0 - 1e-12 {
        UnitQuaternion::identity()
    } else {
        UnitQuaternion::rotation_between(palm, &down).unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        })
    };
    let turned = Mesh {
        vertices: grasped.vertices.iter().map(|p| up * p).collect(),
        ..Mesh::default()
    };
    let (ulo, uhi) = cad::bbox(&turned);
    let gc = Vector3::new((ulo.x + uhi.x) / 2.0, (ulo.y + uhi.y) / 2.0, ulo.z);
    Isometry3::translation(fixed_xy[0] - 0.15, fixed_xy[1] + 0.20, 0.0005)
        * Isometry3::rotation(Vector3::z() * 1.2)
        * Isometry3::translation(-gc.x, -gc.y, -gc.z)
        * Isometry3::from_parts(Translation3::identity(), up)
}

/// The robot of a draft: `input.robot`'s URDF with its chain guessed, or fitbench's default
/// arm (written next to the task); its model, the URDF's path from the task, the chain's base
/// and tip links, and the files to write.
#[allow(clippy::type_complexity)]
fn draft_robot(
    input: &DraftInput,
    notes: &mut Vec<String>,
) -> Result<(RobotModel, String, String, String, Vec<(PathBuf, Vec<u8>)>), DraftError> {
    match &input.robot {
        None => {
            let r = default_robot().map_err(|e| DraftError::Robot {
                file: "tasks/robots/fitarm.urdf (built in)".into(),
                message: e.to_string(),
            })?;
            notes.push(
                "robot: fitbench's default arm, written as fitarm.urdf next to the task".into(),
            );
            Ok((
                r,
                "fitarm.urdf".into(),
                crate::robot::DEFAULT_BASE_LINK.into(),
                crate::robot::DEFAULT_TIP_LINK.into(),
                vec![(
                    PathBuf::from("fitarm.urdf"),
                    crate::robot::DEFAULT_ROBOT_URDF.as_bytes().to_vec(),
                )],
            ))
        }
        Some(p) => {
            let file = p.display().to_string();
            let xml = std::fs::read_to_string(p).map_err(|e| DraftError::Robot {
                file: file.clone(),
                message: format!("cannot read: {e}"),
            })?;
            let (b, t) = guess_chain(&xml).map_err(|e| DraftError::Robot {
                file: file.clone(),
                message: e.to_string(),
            })?;
            let (r, _) =
                RobotModel::from_urdf_file(p, &b, &t, &Default::default()).map_err(|e| {
                    DraftError::Robot {
                        file: file.clone(),
                        message: e.to_string(),
                    }
                })?;
            notes.push(format!("robot: {file}, chain {b} -> {t} (guessed; edit robot.base_link / robot.tip_link to change it)"));
            Ok((r, relative(&input.dir, p), b, t, Vec::new()))
        }
    }
}

/// The grasps a draft tries, in order: the palm over the part's outer end along the axis
/// (`e1`, `e2` across it), the top grasp for a part that does not go in from above
/// (`from_z` > 0), then the first turned about the axis.
fn grasp_candidates(
    grasped: &Mesh,
    axis: &Vector3<f64>,
    (e1, e2): (Vector3<f64>, Vector3<f64>),
    from_z: f64,
) -> Vec<GraspCandidate<'static>> {
    let mut candidates: Vec<GraspCandidate> = grasp_points(grasped, axis, &e1, &e2)
        .into_iter()
        .map(|p| {
            (
                p,
                axis_grasp(axis, &e1, &p),
                "palm over the outer end",
                -axis,
            )
        })
        .collect();
    if from_z >= 1e-12 {
        let (z, x, y) = (Vector3::z(), Vector3::x(), Vector3::y());
        candidates.extend(
            grasp_points(grasped, &z, &x, &y)
                .into_iter()
                .map(|p| (p, axis_grasp(&z, &x, &p), "palm down over the part", -z)),
        );
    }
    // The hand over the outer end turned about the axis (a quarter, half and three quarters
    // of a turn): the same hold with the wrist on another side, away from the table.
    for (k, how) in [
        (1.0, "palm over the outer end, turned a quarter turn"),
        (2.0, "palm over the outer end, turned half a turn"),
        (
            3.0,
            "palm over the outer end, turned three quarters of a turn",
        ),
    ] {
        let turn = UnitQuaternion::from_axis_angle(
            &nalgebra::Unit::new_normalize(*axis),
            k * std::f64::consts::FRAC_PI_2,
        );
        let e = turn * e1;
        candidates.extend(
            grasp_points(grasped, axis, &e, &axis.cross(&e))
                .into_iter()
                .map(|p| (p, axis_grasp(axis, &e, &p), how, -axis)),
        );
    }
    candidates
}

/// The end-effector points of a draft: the centre of the part's leading face (its extent
/// across the axis, at its lowest point along it) and two points 20 mm out across the axis,
/// half-way along it.
fn draft_ee_points(
    grasped: &Mesh,
    axis: &Vector3<f64>,
    (e1, e2): (Vector3<f64>, Vector3<f64>),
) -> [[f64; 3]; 3] {
    let range = |d: &Vector3<f64>| {
        grasped
            .vertices
            .iter()
            .map(|p| p.coords.dot(d))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            })
    };
    let ((s0, s1), (u0, u1), (v0, v1)) = (range(axis), range(&e1), range(&e2));
    let h = (s1 - s0).max(1e-3);
    let lead = e1 * ((u0 + u1) / 2.0) + e2 * ((v0 + v1) / 2.0) + axis * s0;
    let mid = lead + axis * (h / 2.0);
    [lead, mid + e1 * 0.02, mid + e2 * 0.02].map(|p| [p.x, p.y, p.z])
}

/// What a drafted task.toml says, computed from the CAD by [`draft_task`].
struct Drafted<'a> {
    input: &'a DraftInput,
    /// The URDF's path from the task, and the chain's base and tip links.
    robot: (&'a str, &'a str, &'a str),
    /// The fixed and grasped parts' collision geometry.
    collision: (CollisionKind, CollisionKind),
    /// The fixture's height under the fixed part (m; 0 on the table).
    height: f64,
    fixed_pose: Isometry3<f64>,
    grasp: Isometry3<f64>,
    /// How the grasp holds the part.
    how: &'a str,
    ee: [[f64; 3]; 3],
    axis: Vector3<f64>,
    axis_source: &'a str,
    /// Insertion depth (m) and how far the easy start is pulled back (m).
    depth: f64,
    lift: f64,
    clearance: &'a Option<cad::FitClearance>,
    easy: Isometry3<f64>,
    hard: Isometry3<f64>,
}

/// The task.toml of a draft `d`, each field with the line that says where it came from.
fn task_toml(d: &Drafted<'_>) -> String {
    let (input, (urdf_rel, base, tip)) = (d.input, d.robot);
    let (height, depth, lift, axis, how) = (d.height, d.depth, d.lift, d.axis, d.how);
    let from_z = 1.0 - axis.z.clamp(-1.0, 1.0);
    let name = input
        .dir
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "my_task".into());
    let p = |iso: &Isometry3<f64>| fmt_pose(&PoseSpec::from_isometry(iso));
    let f = |v: f64| format!("{:?}", (v * 1e6).round() / 1e6);
    let clearance_line = match d.clearance {
        Some(c) => format!(
            "# Measured on the collision geometry at the goal (`fitbench show` measures it again):\n# the narrowest diametral clearance across the axis ({:.3} mm at the widest).\nclearance_mm = {}",
            c.widest_mm,
            (c.diametral_mm * 1e4).round() / 1e4
        ),
        None => "# clearance_mm: none measured (the grasped part is not held across the axis at the goal)".to_string(),
    };
    let vertical = from_z < 1e-12;
    let standing = how == "palm over the outer end" && !vertical;
    let easy_desc = if vertical {
        format!("lifted straight up {:.0} mm from the goal", lift * 1e3)
    } else {
        format!(
            "pulled straight back {:.0} mm along the axis from the goal",
            lift * 1e3
        )
    };
    let hard_desc = if !standing {
        "on the table beside the fixed part, turned 1.2 rad".to_string()
    } else {
        "standing on its leading end on the table beside the fixed part, turned 1.2 rad".to_string()
    };
    format!(
        r#"# Drafted by `fitbench new-task` from {fixed_file} and {grasped_file}.
# Both meshes are in the assembly's frame, so the goal is the identity between them.
# Check it with `fitbench show {dir}`; every field is explained in fitbench's tasks/README.md.
# Lengths in metres, angles in radians.
format = 1
name = "{name}"
description = "{grasped_name} into {fixed_name}, drafted from CAD"
success_mm = 2.0
{clearance_line}

[robot]
urdf = "{urdf_rel}"
base_link = "{base}"
tip_link = "{tip}"

[fixed]
name = "fixed"
mesh = "{fixed_rel}"
unit = "{unit}"
collision = "{fk}"
# {placement} with its footprint centred at x = {fx} m, y = {fy} m.
pose = {fixed_pose}

[grasped]
name = "grasped"
mesh = "{grasped_rel}"
unit = "{unit}"
collision = "{gk}"
# The {how} (chosen so the arm reaches the goal and both starts).
grasp = {grasp}
# The centre of the part's leading face and two points 20 mm out across the axis, half-way
# along it.
ee_points = [[{e00}, {e01}, {e02}], [{e10}, {e11}, {e12}], [{e20}, {e21}, {e22}]]

[goal]
# Identity: the assembly frame of both CAD files.
pose = {{ xyz = [0.0, 0.0, 0.0], rpy = [0.0, 0.0, 0.0] }}
# Found from the collision geometry: the direction the grasped part slides out of the fixed
# part in (refined from {axis_source}).
axis = [{a0}, {a1}, {a2}]
# Along the axis, from where the grasped part's leading face passes the fixed part's
# outermost point to the goal.
depth = {depth}

[starts.easy]
description = "{easy_desc}"
pose = {easy}

[starts.hard]
description = "{hard_desc}"
pose = {hard}
"#,
        fixed_file = input.fixed.display(),
        grasped_file = input.grasped.display(),
        fixed_name = file_name(&input.fixed),
        grasped_name = file_name(&input.grasped),
        dir = input.dir.display(),
        fixed_rel = relative(&input.dir, &input.fixed),
        grasped_rel = relative(&input.dir, &input.grasped),
        unit = input.unit.name(),
        fk = d.collision.0.name(),
        gk = d.collision.1.name(),
        placement = if height > 0.0 {
            format!(
                "On a fixture {:.0} mm above the table (so the arm clears the table at the goal),",
                height * 1e3
            )
        } else {
            "On the table (z = 0)".to_string()
        },
        fx = input.fixed_xy[0],
        fy = input.fixed_xy[1],
        fixed_pose = p(&d.fixed_pose),
        grasp = p(&d.grasp),
        e00 = f(d.ee[0][0]),
        e01 = f(d.ee[0][1]),
        e02 = f(d.ee[0][2]),
        e10 = f(d.ee[1][0]),
        e11 = f(d.ee[1][1]),
        e12 = f(d.ee[1][2]),
        e20 = f(d.ee[2][0]),
        e21 = f(d.ee[2][1]),
        e22 = f(d.ee[2][2]),
        depth = f(depth),
        clearance_line = clearance_line,
        how = how,
        axis_source = d.axis_source,
        a0 = fmt_num(axis.x),
        a1 = fmt_num(axis.y),
        a2 = fmt_num(axis.z),
        easy_desc = easy_desc,
        hard_desc = hard_desc,
        easy = p(&d.easy),
        hard = p(&d.hard),
    )
}
