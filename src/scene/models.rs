//! Loading a task's models: the robot chain and the two parts' collision geometry, once, shared
//! by reference (`Arc`) by every later stage.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::cad::{self, CadError, MeshReport, MeshWarning, PartGeometry};
use crate::robot::{PackageResolver, RobotError, RobotModel, RobotWarning};
use crate::task::{LoadedTask, MeshSpec, TaskError};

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

/// A task's models, loaded once: the robot and both parts' collision geometry.
#[derive(Debug, Clone)]
pub struct TaskAssets {
    /// The task file.
    pub task: LoadedTask,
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
    /// The entry's capture radius, measured on first use ([`TaskAssets::capture_radius`]).
    capture: std::sync::OnceLock<Option<f64>>,
}

impl TaskAssets {
    /// These models with the task's spec replaced by `spec` (a moved goal or fixed part), and
    /// what is measured at the goal measured again on first use.
    pub fn with_spec(&self, spec: crate::task::TaskSpec) -> TaskAssets {
        let mut own = self.clone();
        own.task.spec = spec;
        own.capture = std::sync::OnceLock::new();
        own
    }

    /// How far off the axis (m) the grasped part can meet the fixed part's entry and still
    /// start in ([`cad::capture_radius`] at the task's goal, along its `goal.axis`, over its
    /// `goal.depth`), measured once per loaded task; `None` when the part does not pass the
    /// entry on the axis or the parts have no collision shapes.
    pub fn capture_radius(&self) -> Option<f64> {
        *self.capture.get_or_init(|| {
            let spec = &self.task.spec;
            let tol = super::WorldConfig::default().touch_tolerance;
            let pair = cad::PartPair::from_geometry(&self.grasped, &self.fixed, tol).ok()?;
            let axis = nalgebra::Unit::try_new(nalgebra::Vector3::from(spec.goal.axis), 1e-9)?;
            cad::capture_radius(&pair, &spec.goal.pose.to_isometry(), &axis, spec.goal.depth)
        })
    }

    /// The fixed and the grasped part's axial profiles ([`cad::axial_profile`], sampled every
    /// 0.5 mm) along the task's `goal.axis`: the fixed part's through the goal position, the
    /// grasped part's through its own origin, the axis in its frame at the goal.
    pub fn axial_profiles(&self) -> [Vec<cad::AxialSegment>; 2] {
        use nalgebra::{Point3, Unit, Vector3};
        let goal = &self.task.spec.goal;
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
        task: task.clone(),
        robot: Arc::new(robot),
        fixed,
        grasped,
        fixed_info,
        grasped_info,
        capture: std::sync::OnceLock::new(),
    })
}
