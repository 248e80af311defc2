//! Loading what a cell is built from, straight from a task.

use crate::cad::{PartGeometry, load_mesh_bytes, part_geometry};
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
