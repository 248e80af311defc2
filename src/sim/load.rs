//! Loading what a cell is built from, straight from a task.

use std::path::Path;

use crate::cad::{PartGeometry, load_mesh_bytes, part_geometry};
use crate::robot::RobotModel;
use crate::task::{LoadedTask, MeshSpec};

use super::SimError;

/// Load one part's collision geometry from the mesh a task names.
pub fn load_part(task: &LoadedTask, mesh: &MeshSpec) -> Result<PartGeometry, SimError> {
    let name = task.file_display(&mesh.mesh);
    let bytes = task
        .read(&mesh.mesh)
        .map_err(|e| SimError::Load(e.to_string()))?;
    let (m, _warnings) = load_mesh_bytes(&bytes, &mesh.mesh.to_string_lossy(), mesh.unit)
        .map_err(|e| SimError::Load(format!("{name}: {e}")))?;
    part_geometry(m, mesh.collision, mesh.decompose_resolution)
        .map_err(|e| SimError::Load(format!("{name}: {e}")))
}

/// Load the fixed and the grasped part of a task: (fixed, grasped).
pub fn load_parts(task: &LoadedTask) -> Result<(PartGeometry, PartGeometry), SimError> {
    Ok((
        load_part(task, &task.spec.fixed.mesh_spec())?,
        load_part(task, &task.spec.grasped.mesh_spec())?,
    ))
}

/// Load the task's robot: the URDF it names, the chain from its base to its tip link. Mesh
/// files the URDF names are read relative to the URDF's directory.
pub fn load_robot(task: &LoadedTask) -> Result<RobotModel, SimError> {
    let r = &task.spec.robot;
    let bytes = task
        .read(&r.urdf)
        .map_err(|e| SimError::Load(e.to_string()))?;
    let xml = String::from_utf8_lossy(&bytes).into_owned();
    let dir = r.urdf.parent().map(Path::to_path_buf).unwrap_or_default();
    let files = |f: &str| -> Result<Vec<u8>, String> {
        let rel = f.strip_prefix("file://").unwrap_or(f);
        task.read(&dir.join(rel))
            .map(|c| c.into_owned())
            .map_err(|e| e.to_string())
    };
    let (model, _warnings) = RobotModel::from_urdf_str(
        &xml,
        &task.file_display(&r.urdf),
        &r.base_link,
        &r.tip_link,
        &files,
    )
    .map_err(|e| SimError::Load(e.to_string()))?;
    Ok(model)
}

/// Everything a cell of a task is built from: the robot and both parts' collision geometry.
#[derive(Debug, Clone)]
pub struct TaskModels {
    /// The robot chain.
    pub robot: RobotModel,
    /// The fixed part.
    pub fixed: PartGeometry,
    /// The grasped part.
    pub grasped: PartGeometry,
}

impl TaskModels {
    /// Load the robot and the parts a task names.
    pub fn load(task: &LoadedTask) -> Result<TaskModels, SimError> {
        let (fixed, grasped) = load_parts(task)?;
        Ok(TaskModels {
            robot: load_robot(task)?,
            fixed,
            grasped,
        })
    }
}
