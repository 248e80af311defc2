//! The scene: the cell as the planner sees it (collision world) and what is true against what
//! is estimated in each trial (estimation noise).
//!
//! * [`load_assets`] reads a task's robot and parts (robot model, collision geometry);
//! * [`CollisionWorld`] checks arm configurations against the fixed part, the table and the
//!   arm itself, with the grasped part in the hand;
//! * [`TrialGeometry`] holds the true and estimated fixed-part pose and grasp of one trial.

mod estimate;
mod world;

use std::sync::Arc;

pub use estimate::*;
pub use world::*;

use crate::cad::PartGeometry;
use crate::robot::RobotModel;
use crate::task::LoadedTask;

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
}

/// Errors of loading a task's models for the scene: the file and what went wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AssetError {
    /// A file named by the task could not be read or understood.
    #[error("{file}: {message}")]
    File {
        /// The file, as a person would look for it.
        file: String,
        /// What is wrong and how to fix it (from the stage that read it).
        message: String,
    },
}

/// Load the robot and both parts of `task` (files relative to the task file, or embedded).
pub fn load_assets(task: &LoadedTask) -> Result<TaskAssets, AssetError> {
    let spec = &task.spec;
    let err = |rel: &std::path::Path, message: String| AssetError::File {
        file: task.file_display(rel),
        message,
    };
    let urdf_rel = &spec.robot.urdf;
    let urdf = task
        .read(urdf_rel)
        .map_err(|e| err(urdf_rel, e.to_string()))?;
    let xml = String::from_utf8_lossy(&urdf).into_owned();
    let urdf_dir = urdf_rel
        .parent()
        .map(|p| p.to_path_buf())
        .unwrap_or_default();
    let files = |f: &str| -> Result<Vec<u8>, String> {
        let rel = urdf_dir.join(f.trim_start_matches("file://"));
        task.read(&rel)
            .map(|c| c.into_owned())
            .map_err(|e| e.to_string())
    };
    let (robot, _warnings) = RobotModel::from_urdf_str(
        &xml,
        &task.file_display(urdf_rel),
        &spec.robot.base_link,
        &spec.robot.tip_link,
        &files,
    )
    .map_err(|e| err(urdf_rel, e.to_string()))?;
    let part = |ms: crate::task::MeshSpec| -> Result<PartGeometry, AssetError> {
        let bytes = task
            .read(&ms.mesh)
            .map_err(|e| err(&ms.mesh, e.to_string()))?;
        let (mesh, _w) = crate::cad::load_mesh_bytes(&bytes, &ms.mesh.to_string_lossy(), ms.unit)
            .map_err(|e| err(&ms.mesh, e.to_string()))?;
        crate::cad::part_geometry(mesh, ms.collision, ms.decompose_resolution)
            .map_err(|e| err(&ms.mesh, e.to_string()))
    };
    Ok(TaskAssets {
        fixed: part(spec.fixed.mesh_spec())?,
        grasped: part(spec.grasped.mesh_spec())?,
        robot: Arc::new(robot),
        task: task.clone(),
    })
}

impl TaskAssets {
    /// The collision world of this task with the fixed part at `fixed_pose` (the estimate)
    /// and the grasped part held at `grasp` (the nominal grasp).
    pub fn world(
        &self,
        fixed_pose: &nalgebra::Isometry3<f64>,
        grasp: &nalgebra::Isometry3<f64>,
        cfg: &WorldConfig,
    ) -> Result<CollisionWorld, SceneError> {
        let spec = &self.task.spec;
        CollisionWorld::new(
            self.robot.clone(),
            &self.grasped,
            &spec.grasped.name,
            grasp,
            &self.fixed,
            &spec.fixed.name,
            fixed_pose,
            &spec.table,
            cfg,
        )
    }
}
