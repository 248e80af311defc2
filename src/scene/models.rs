//! Loading a task's models: the robot chain and the two parts' collision geometry, once, shared
//! by reference (`Arc`) by every later stage.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::cad::{self, CadError, MeshReport, MeshWarning, PartGeometry};
use crate::robot::{PackageResolver, RobotError, RobotModel, RobotWarning};
use crate::task::{GoalSpec, LoadedTask, MeshSpec, TaskError};

/// Errors of loading a task's models. Each names the file and what would fix it.
#[derive(Debug, thiserror::Error)]
pub enum AssetError {
    /// The task file or a file it names could not be read.
    #[error(transparent)]
    Task(#[from] TaskError),
    /// A part's mesh is unusable.
    #[error("{file} ({role} part `{part}`): {source}")]
    Cad {
        /// The mesh file.
        file: String,
        /// `fixed` or `grasped`.
        role: &'static str,
        /// The part's name.
        part: String,
        /// What is wrong with it.
        source: Box<CadError>,
    },
    /// The robot is unusable.
    #[error("{file}: {source}")]
    Robot {
        /// The URDF file.
        file: String,
        /// What is wrong with it.
        source: Box<RobotError>,
    },
    /// A collision mesh that a task's robot needs is missing (in a task this is an error).
    #[error(
        "{file}: {warning}; a task's robot needs all its collision meshes: fix the path or the robot's `packages` in the task"
    )]
    MissingRobotMesh {
        /// The URDF file.
        file: String,
        /// The warning the loader gave.
        warning: String,
    },
}

/// What loading a part's mesh said: the file, the mesh report and the warnings.
#[derive(Debug, Clone)]
pub struct PartInfo {
    /// The part's name from the task.
    pub name: String,
    /// The mesh file as a person would look for it.
    pub file: String,
    /// Triangles, bounding box, watertightness, volume.
    pub report: MeshReport,
    /// Mesh warnings (degenerate triangles, open surface, implausible size).
    pub warnings: Vec<MeshWarning>,
}

/// A task's models, loaded once: the robot and both parts' collision geometry. Geometry only:
/// every stage is given the spec it works with (the task's, or a placement's with the goal
/// or the fixed part moved) beside these.
#[derive(Debug)]
pub struct TaskAssets {
    /// The robot chain named by the task.
    pub robot: Arc<RobotModel>,
    /// The fixed part's geometry (part frame, m).
    pub fixed: PartGeometry,
    /// The grasped part's geometry (part frame, m).
    pub grasped: PartGeometry,
    /// How the fixed part's mesh loaded.
    pub fixed_info: PartInfo,
    /// How the grasped part's mesh loaded.
    pub grasped_info: PartInfo,
    /// Capture radii measured so far, by goal ([`TaskAssets::capture_radius`]; at most
    /// [`CAPTURE_CACHE`], the oldest dropped first).
    capture: std::sync::Mutex<Vec<(GoalSpec, Option<f64>)>>,
}

/// Goals whose capture radius [`TaskAssets`] keeps: the task's own and those of a
/// generalization run's moved goals.
const CAPTURE_CACHE: usize = 64;

impl TaskAssets {
    /// How far off the axis (m) the grasped part can meet the fixed part's entry and still
    /// start in ([`cad::capture_radius`] at `goal`, along its `axis`, over its `depth`),
    /// measured once per goal; `None` when the part does not pass the entry on the axis or
    /// the parts have no collision shapes.
    pub fn capture_radius(&self, goal: &GoalSpec) -> Option<f64> {
        let cached =
            |c: &Vec<(GoalSpec, Option<f64>)>| c.iter().find(|(g, _)| g == goal).map(|(_, r)| *r);
        if let Some(r) = self.capture.lock().ok().and_then(|c| cached(&c)) {
            return r;
        }
        let r = self.measure_capture_radius(goal);
        if let Ok(mut c) = self.capture.lock()
            && cached(&c).is_none()
        {
            if c.len() >= CAPTURE_CACHE {
                c.remove(0);
            }
            c.push((goal.clone(), r));
        }
        r
    }

    fn measure_capture_radius(&self, goal: &GoalSpec) -> Option<f64> {
        let tol = super::WorldConfig::default().touch_tolerance;
        let pair = cad::PartPair::from_geometry(&self.grasped, &self.fixed, tol).ok()?;
        let axis = nalgebra::Unit::try_new(nalgebra::Vector3::from(goal.axis), 1e-9)?;
        cad::capture_radius(&pair, &goal.pose.to_isometry(), &axis, goal.depth)
    }

    /// The fixed and the grasped part's axial profiles ([`cad::axial_profile`], sampled every
    /// 0.5 mm) along `goal.axis`: the fixed part's through the goal position, the grasped
    /// part's through its own origin, the axis in its frame at the goal.
    pub fn axial_profiles(&self, goal: &GoalSpec) -> [Vec<cad::AxialSegment>; 2] {
        use nalgebra::{Point3, Unit, Vector3};
        let goal_rel = goal.pose.to_isometry();
        let axis = Unit::new_normalize(Vector3::from(goal.axis));
        let grasped_axis = Unit::new_normalize(goal_rel.rotation.inverse() * axis.into_inner());
        [
            (&self.fixed, Point3::from(goal_rel.translation.vector), axis),
            (&self.grasped, Point3::origin(), grasped_axis),
        ]
        .map(|(part, origin, axis)| cad::axial_profile(part, &origin, &axis, 0.0005))
    }
}

fn load_part(
    task: &LoadedTask,
    role: &'static str,
    name: &str,
    spec: &MeshSpec,
) -> Result<(PartGeometry, PartInfo), AssetError> {
    let file = task.file_display(&spec.mesh);
    let bytes = task.read(&spec.mesh)?;
    let wrap = |source: CadError| AssetError::Cad {
        file: file.clone(),
        role,
        part: name.to_string(),
        source: Box::new(source),
    };
    let fname = spec.mesh.to_string_lossy();
    let (mesh, warnings) = cad::load_mesh_bytes(&bytes, &fname, spec.unit).map_err(wrap)?;
    let report = cad::mesh_report(&mesh);
    let geometry =
        cad::part_geometry(mesh, spec.collision, spec.decompose_resolution).map_err(wrap)?;
    Ok((
        geometry,
        PartInfo {
            name: name.to_string(),
            file,
            report,
            warnings,
        },
    ))
}

/// Load the robot of a task (every collision mesh must be found).
pub fn load_robot(task: &LoadedTask) -> Result<RobotModel, AssetError> {
    let r = &task.spec.robot;
    let file = task.file_display(&r.urdf);
    let xml_bytes = task.read(&r.urdf)?;
    let xml = String::from_utf8_lossy(&xml_bytes);
    let urdf_rel_dir: PathBuf = r.urdf.parent().map(Path::to_path_buf).unwrap_or_default();
    let (model, warnings) = match task.dir() {
        Some(dir) => {
            let resolver = PackageResolver {
                urdf_dir: Some(dir.join(&urdf_rel_dir)),
                packages: r
                    .packages
                    .iter()
                    .map(|(k, v)| (k.clone(), dir.join(v)))
                    .collect(),
            };
            RobotModel::from_urdf_str(&xml, &file, &r.base_link, &r.tip_link, &|f| {
                resolver.read(f)
            })
        }
        None => {
            // A built-in task: relative mesh paths are read from the embedded tasks/ copy.
            let read = |f: &str| -> Result<Vec<u8>, String> {
                if f.contains("://") {
                    return Err(format!("{f}: built-in tasks resolve only relative paths"));
                }
                task.read(&urdf_rel_dir.join(f))
                    .map(|c| c.into_owned())
                    .map_err(|e| e.to_string())
            };
            RobotModel::from_urdf_str(&xml, &file, &r.base_link, &r.tip_link, &read)
        }
    }
    .map_err(|source| AssetError::Robot {
        file: file.clone(),
        source: Box::new(source),
    })?;
    if let Some(w) = warnings
        .iter()
        .find(|w| matches!(w, RobotWarning::MissingMesh { .. }))
    {
        return Err(AssetError::MissingRobotMesh {
            file,
            warning: w.to_string(),
        });
    }
    Ok(model)
}

/// Load the robot and both parts of `task` (files relative to the task file, or embedded).
pub fn load_assets(task: &LoadedTask) -> Result<TaskAssets, AssetError> {
    let robot = load_robot(task)?;
    let s = &task.spec;
    let (fixed, fixed_info) = load_part(task, "fixed", &s.fixed.name, &s.fixed.mesh_spec())?;
    let (grasped, grasped_info) =
        load_part(task, "grasped", &s.grasped.name, &s.grasped.mesh_spec())?;
    Ok(TaskAssets {
        robot: Arc::new(robot),
        fixed,
        grasped,
        fixed_info,
        grasped_info,
        capture: std::sync::Mutex::new(Vec::new()),
    })
}
