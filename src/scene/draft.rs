//! Drafting a task from the operator's own CAD (`fitbench new-task`).
//!
//! CAD tools export each part of an assembly in the assembly's frame, so the two files already
//! say where the grasped part sits on the fixed one: the goal is the identity between the two
//! mesh frames. The draft puts the fixed part on the table in front of the arm, picks a top
//! grasp over the grasped part that the arm can reach at the goal and at both starts, and writes
//! an `easy` start (lifted straight up from the goal) and a `hard` start (on the table beside the
//! fixed part, turned).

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

fn bbox(m: &Mesh) -> (Point3<f64>, Point3<f64>) {
    let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let mut hi = Point3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    for v in &m.vertices {
        for k in 0..3 {
            lo[k] = lo[k].min(v[k]);
            hi[k] = hi[k].max(v[k]);
        }
    }
    (lo, hi)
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

/// The palm pointing down (tip x = -z of the part), fingers closing along the part's x.
fn top_grasp(tool_point: &Point3<f64>) -> Isometry3<f64> {
    // Tip axes in the part frame: x = (0, 0, -1), y = (1, 0, 0), z = (0, -1, 0).
    let r_part_tip = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
        0.0, 1.0, 0.0, 0.0, 0.0, -1.0, -1.0, 0.0, 0.0,
    ));
    let tip_in_part = Isometry3::from_parts(
        Translation3::from(tool_point.coords),
        UnitQuaternion::from_rotation_matrix(&r_part_tip),
    );
    tip_in_part.inverse()
}

/// Draft a task from two meshes in the assembly frame.
pub fn draft_task(input: &DraftInput) -> Result<Draft, DraftError> {
    let load = |p: &Path| {
        cad::load_mesh_file(p, input.unit).map_err(|e| DraftError::Cad {
            file: p.display().to_string(),
            source: Box::new(e),
        })
    };
    let (fixed, _) = load(&input.fixed)?;
    let (grasped, _) = load(&input.grasped)?;
    let (flo, fhi) = bbox(&fixed);
    let (glo, ghi) = bbox(&grasped);
    let mut notes = Vec::new();

    #[allow(clippy::type_complexity)]
    let (robot, urdf_rel, base, tip, files): (
        RobotModel,
        String,
        String,
        String,
        Vec<(PathBuf, Vec<u8>)>,
    ) = match &input.robot {
        None => {
            let r = default_robot().map_err(|e| DraftError::Robot {
                file: "tasks/robots/fitarm.urdf (built in)".into(),
                message: e.to_string(),
            })?;
            notes.push(
                "robot: fitbench's default arm, written as fitarm.urdf next to the task".into(),
            );
            (
                r,
                "fitarm.urdf".into(),
                crate::robot::DEFAULT_BASE_LINK.into(),
                crate::robot::DEFAULT_TIP_LINK.into(),
                vec![(
                    PathBuf::from("fitarm.urdf"),
                    crate::robot::DEFAULT_ROBOT_URDF.as_bytes().to_vec(),
                )],
            )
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
            (r, relative(&input.dir, p), b, t, Vec::new())
        }
    };

    // The fixed part stands on the table (z = 0) with its footprint centred at fixed_xy.
    let fc = Vector3::new((flo.x + fhi.x) / 2.0, (flo.y + fhi.y) / 2.0, flo.z);
    let fixed_pose =
        Isometry3::translation(input.fixed_xy[0] - fc.x, input.fixed_xy[1] - fc.y, -fc.z);
    // Both meshes are in the assembly frame: the goal is the identity between them.
    let goal_world = fixed_pose;
    let depth = (fhi.z - glo.z).clamp(0.005, 0.5);
    let lift = depth + 0.02;
    let easy = Isometry3::translation(0.0, 0.0, lift) * goal_world;
    // Hard: on the table 15 cm towards the robot and 20 cm to the left, turned 1.2 rad about z.
    let gc = Vector3::new((glo.x + ghi.x) / 2.0, (glo.y + ghi.y) / 2.0, glo.z);
    let hard = Isometry3::translation(input.fixed_xy[0] - 0.15, input.fixed_xy[1] + 0.20, 0.0005)
        * Isometry3::rotation(Vector3::z() * 1.2)
        * Isometry3::translation(-gc.x, -gc.y, -gc.z);

    // Grasp: palm down over the part, 6 mm below its top, the first point the arm reaches at
    // the goal and both starts; the centre first, then outwards.
    let h = (ghi.z - glo.z).max(1e-3);
    let zt = ghi.z - (0.006f64).min(h / 3.0);
    let (cx, cy) = ((glo.x + ghi.x) / 2.0, (glo.y + ghi.y) / 2.0);
    let (hx, hy) = ((ghi.x - glo.x) / 2.0, (ghi.y - glo.y) / 2.0);
    let mut candidates = vec![Point3::new(cx, cy, zt)];
    for f in [0.5, 0.8] {
        for (dx, dy) in [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
            candidates.push(Point3::new(cx + dx * f * hx, cy + dy * f * hy, zt));
        }
    }
    let tree = SeedTree::new(0);
    let opts = IkOptions::default();
    let mut chosen = None;
    for (i, p) in candidates.iter().enumerate() {
        let grasp = top_grasp(p);
        let ok = [goal_world, easy, hard]
            .iter()
            .enumerate()
            .all(|(k, pose)| {
                let mut rng = tree.rng(Purpose::Ik, &[i as u64, k as u64]);
                robot
                    .config_for_part_pose(pose, &grasp, &opts, &mut rng, None)
                    .is_ok()
            });
        if ok {
            chosen = Some((*p, grasp));
            break;
        }
    }
    let Some((tool, grasp)) = chosen else {
        return Err(DraftError::NoGrasp {
            grasped: input.grasped.display().to_string(),
            fixed_xy: input.fixed_xy,
            tried: candidates.len(),
        });
    };
    notes.push(format!("grasp: palm down over [{:.1}, {:.1}, {:.1}] mm of the grasped part (edit grasped.grasp to change it)", tool.x * 1e3, tool.y * 1e3, tool.z * 1e3));
    let fk = choose_collision(&fixed);
    let gk = match choose_collision(&grasped) {
        CollisionKind::Trimesh => CollisionKind::Decompose,
        k => k,
    };
    notes.push(format!(
        "collision: fixed {}, grasped {}",
        fk.name(),
        gk.name()
    ));
    let ee = [
        [cx, cy, glo.z],
        [cx + 0.02, cy, glo.z + h / 2.0],
        [cx, cy + 0.02, glo.z + h / 2.0],
    ];
    let name = input
        .dir
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "my_task".into());
    let p = |iso: &Isometry3<f64>| fmt_pose(&PoseSpec::from_isometry(iso));
    let f = |v: f64| format!("{:?}", (v * 1e6).round() / 1e6);
    let toml = format!(
        r#"# Drafted by `fitbench new-task` from {fixed_file} and {grasped_file}.
# Both meshes are in the assembly's frame, so the goal is the identity between them.
# Check it with `fitbench show {dir}`; every field is explained in fitbench's tasks/README.md.
# Lengths in metres, angles in radians.
format = 1
name = "{name}"
description = "{name}: drafted from CAD"
success_mm = 2.0

[robot]
urdf = "{urdf_rel}"
base_link = "{base}"
tip_link = "{tip}"

[fixed]
name = "fixed"
mesh = "{fixed_rel}"
unit = "{unit}"
collision = "{fk}"
# On the table (z = 0) with its footprint centred at x = {fx} m, y = {fy} m.
pose = {fixed_pose}

[grasped]
name = "grasped"
mesh = "{grasped_rel}"
unit = "{unit}"
collision = "{gk}"
# Palm pointing down over the part (chosen so the arm reaches the goal and both starts).
grasp = {grasp}
# The part's bottom centre and two points 20 mm out, half-way up.
ee_points = [[{e00}, {e01}, {e02}], [{e10}, {e11}, {e12}], [{e20}, {e21}, {e22}]]

[goal]
# Identity: the assembly frame of both CAD files.
pose = {{ xyz = [0.0, 0.0, 0.0], rpy = [0.0, 0.0, 0.0] }}
axis = [0.0, 0.0, 1.0]
# From where the grasped part's bottom meets the fixed part's top down to the goal.
depth = {depth}

[starts.easy]
description = "lifted straight up {lift_mm:.0} mm from the goal"
pose = {easy}

[starts.hard]
description = "on the table beside the fixed part, turned 1.2 rad"
pose = {hard}
"#,
        fixed_file = input.fixed.display(),
        grasped_file = input.grasped.display(),
        dir = input.dir.display(),
        fixed_rel = relative(&input.dir, &input.fixed),
        grasped_rel = relative(&input.dir, &input.grasped),
        unit = input.unit.name(),
        fk = fk.name(),
        gk = gk.name(),
        fx = input.fixed_xy[0],
        fy = input.fixed_xy[1],
        fixed_pose = p(&fixed_pose),
        grasp = p(&grasp),
        e00 = f(ee[0][0]),
        e01 = f(ee[0][1]),
        e02 = f(ee[0][2]),
        e10 = f(ee[1][0]),
        e11 = f(ee[1][1]),
        e12 = f(ee[1][2]),
        e20 = f(ee[2][0]),
        e21 = f(ee[2][1]),
        e22 = f(ee[2][2]),
        depth = f(depth),
        lift_mm = lift * 1e3,
        easy = p(&easy),
        hard = p(&hard),
    );
    Ok(Draft {
        task_toml: toml,
        files,
        notes,
    })
}
