//! Tasks: the task file ([`TaskSpec`]), loading and validating it, and the built-in tasks that
//! are embedded in the binary.
//!
//! A task is read from a `task.toml` on disk or from the copy of `tasks/` compiled into the
//! binary (`peg`, `gear`, `u_shape`). Either way, files the task names (meshes, the URDF) are
//! read through [`LoadedTask::read`], so the later stages never care where a task came from.

mod spec;

pub use spec::*;

use std::borrow::Cow;
use std::fmt;
use std::path::{Component, Path, PathBuf};

mod embedded {
    include!(concat!(env!("OUT_DIR"), "/embedded_tasks.rs"));
}

/// The names of the built-in tasks, default first.
pub const BUILTIN_TASKS: &[&str] = &["peg", "gear", "u_shape"];

/// The default task (`fitbench` with no arguments opens it).
pub const DEFAULT_TASK: &str = "peg";

/// Errors of loading a task. Each names the file, the field and what would fix it.
#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    /// The task name is neither built in nor a path that exists.
    #[error(
        "no task '{name}': it is not a built-in task ({builtins}) and no file {name} exists; give a built-in name or the path of a task.toml"
    )]
    Unknown {
        /// What was asked for.
        name: String,
        /// The built-in names.
        builtins: String,
    },
    /// A file could not be read.
    #[error("{path}: cannot read: {reason}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
    /// The TOML is malformed, has an unknown field, or a value of the wrong type.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// The parser's message (it names the line, the column and the field).
        message: String,
    },
    /// A value is out of range or inconsistent.
    #[error("{path}: field `{field}` = {value}: {reason}")]
    Invalid {
        /// The file.
        path: String,
        /// The field, dotted (`horizon.dt`).
        field: String,
        /// The value as written.
        value: String,
        /// What is wrong and how to fix it.
        reason: String,
    },
}

/// Where a task came from.
#[derive(Debug, Clone, PartialEq)]
pub enum TaskOrigin {
    /// Compiled into the binary from `tasks/<name>/task.toml`.
    Builtin(String),
    /// A task file on disk.
    File(PathBuf),
}

/// A parsed and validated task, with the means to read the files it names.
#[derive(Debug, Clone)]
pub struct LoadedTask {
    /// The task file's contents.
    pub spec: TaskSpec,
    /// Where it came from.
    pub origin: TaskOrigin,
    /// The task file's text exactly as read.
    pub text: String,
}

/// FNV-1a 64-bit hash: a stable content hash for manifests and change detection.
pub fn fnv1a64(bytes: &[u8], mut h: u64) -> u64 {
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    h
}

/// The FNV-1a offset basis (the seed of [`fnv1a64`]).
pub const FNV_OFFSET: u64 = 0xCBF2_9CE4_8422_2325;

/// Normalise `a/b/../c` to `a/c` (no file-system access); `None` if it climbs above the root.
fn normalise(p: &Path) -> Option<String> {
    let mut parts: Vec<String> = Vec::new();
    for c in p.components() {
        match c {
            Component::Normal(s) => parts.push(s.to_string_lossy().into_owned()),
            Component::ParentDir => {
                parts.pop()?;
            }
            Component::CurDir => {}
            _ => return None,
        }
    }
    Some(parts.join("/"))
}

/// An embedded file by its path relative to `tasks/`.
pub fn embedded_file(rel: &str) -> Option<&'static [u8]> {
    embedded::EMBEDDED
        .iter()
        .find(|(k, _)| *k == rel)
        .map(|(_, v)| *v)
}

impl LoadedTask {
    /// Load a task by built-in name or by path. A path that exists wins over a built-in name.
    pub fn load(name_or_path: &str) -> Result<LoadedTask, TaskError> {
        let p = Path::new(name_or_path);
        if p.exists() {
            let file = if p.is_dir() {
                p.join("task.toml")
            } else {
                p.to_path_buf()
            };
            return LoadedTask::from_file(&file);
        }
        LoadedTask::load_builtin(name_or_path)
    }

    /// Load a built-in task by name.
    pub fn load_builtin(name: &str) -> Result<LoadedTask, TaskError> {
        match embedded_file(&format!("{name}/task.toml")) {
            Some(text) => LoadedTask::from_text(
                String::from_utf8_lossy(text).into_owned(),
                TaskOrigin::Builtin(name.to_string()),
            ),
            None => Err(TaskError::Unknown {
                name: name.to_string(),
                builtins: BUILTIN_TASKS.join(", "),
            }),
        }
    }

    /// Load a task file from disk.
    pub fn from_file(path: &Path) -> Result<LoadedTask, TaskError> {
        let text = std::fs::read_to_string(path).map_err(|e| TaskError::Read {
            path: path.display().to_string(),
            reason: format!("{e}"),
        })?;
        LoadedTask::from_text(text, TaskOrigin::File(path.to_path_buf()))
    }

    /// Parse and validate task text from `origin`.
    pub fn from_text(text: String, origin: TaskOrigin) -> Result<LoadedTask, TaskError> {
        let display = origin_display(&origin);
        let spec: TaskSpec = toml::from_str(&text).map_err(|e| TaskError::Parse {
            path: display.clone(),
            message: format!("{e}").trim_end().replace('\n', "\n  "),
        })?;
        let t = LoadedTask { spec, origin, text };
        t.validate()?;
        Ok(t)
    }

    /// The task file's name for messages (`tasks/peg/task.toml (built in)` or the path).
    pub fn display(&self) -> String {
        origin_display(&self.origin)
    }

    /// The directory relative paths in the task resolve against (None for built-ins).
    pub fn dir(&self) -> Option<PathBuf> {
        match &self.origin {
            TaskOrigin::File(p) => Some(p.parent().map(Path::to_path_buf).unwrap_or_default()),
            TaskOrigin::Builtin(_) => None,
        }
    }

    /// A name for a file the task refers to, as a person would look for it.
    pub fn file_display(&self, rel: &Path) -> String {
        match &self.origin {
            TaskOrigin::File(_) => self.resolve_path(rel).display().to_string(),
            TaskOrigin::Builtin(name) => {
                let joined = Path::new(name).join(rel);
                format!(
                    "tasks/{} (built in)",
                    normalise(&joined).unwrap_or_else(|| joined.display().to_string())
                )
            }
        }
    }

    /// A disk path for a file the task refers to (for built-ins, the path inside `tasks/`).
    pub fn resolve_path(&self, rel: &Path) -> PathBuf {
        match &self.origin {
            TaskOrigin::File(_) => {
                if rel.is_absolute() {
                    rel.to_path_buf()
                } else {
                    self.dir().unwrap_or_default().join(rel)
                }
            }
            TaskOrigin::Builtin(name) => Path::new("tasks").join(name).join(rel),
        }
    }

    /// Read a file the task refers to (relative to the task file).
    pub fn read(&self, rel: &Path) -> Result<Cow<'static, [u8]>, TaskError> {
        match &self.origin {
            TaskOrigin::File(_) => {
                let p = self.resolve_path(rel);
                std::fs::read(&p)
                    .map(Cow::Owned)
                    .map_err(|e| TaskError::Read {
                        path: p.display().to_string(),
                        reason: format!("{e}"),
                    })
            }
            TaskOrigin::Builtin(name) => {
                let key = normalise(&Path::new(name).join(rel));
                key.as_deref()
                    .and_then(embedded_file)
                    .map(Cow::Borrowed)
                    .ok_or_else(|| TaskError::Read {
                        path: self.file_display(rel),
                        reason: "not embedded in this binary".into(),
                    })
            }
        }
    }

    /// Content hash of the task: the task text and every file it names (hex, 16 digits).
    pub fn content_hash(&self) -> Result<String, TaskError> {
        let mut h = fnv1a64(self.text.as_bytes(), FNV_OFFSET);
        for rel in [
            &self.spec.robot.urdf,
            &self.spec.fixed.mesh,
            &self.spec.grasped.mesh,
        ] {
            h = fnv1a64(&self.read(rel)?, h);
        }
        Ok(format!("{h:016x}"))
    }

    /// The start named `name`, or an error listing the starts there are.
    pub fn start(&self, name: &str) -> Result<&StartSpec, TaskError> {
        self.spec
            .starts
            .get(name)
            .ok_or_else(|| TaskError::Invalid {
                path: self.display(),
                field: "starts".into(),
                value: name.into(),
                reason: format!(
                    "no such start; this task has: {}",
                    self.spec
                        .starts
                        .keys()
                        .cloned()
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            })
    }

    fn invalid(&self, field: &str, value: impl fmt::Display, reason: &str) -> TaskError {
        TaskError::Invalid {
            path: self.display(),
            field: field.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    /// Check every value's range and the consistency of the task (the parser checked types).
    pub fn validate(&self) -> Result<(), TaskError> {
        self.validate_names()?;
        self.validate_geometry()?;
        self.validate_horizon()?;
        self.validate_controller()?;
        self.validate_noise()?;
        self.validate_cell()
    }

    /// The format, the name, the robot chain, the grasped part's collision kind and the
    /// decomposition resolutions.
    fn validate_names(&self) -> Result<(), TaskError> {
        let s = &self.spec;
        if s.format != TASK_FORMAT {
            return Err(self.invalid(
                "format",
                s.format,
                &format!("this fitbench reads task format {TASK_FORMAT}; upgrade fitbench or rewrite the task in format {TASK_FORMAT}"),
            ));
        }
        if s.name.trim().is_empty() {
            return Err(self.invalid("name", "\"\"", "give the task a name"));
        }
        if s.robot.base_link.is_empty() || s.robot.tip_link.is_empty() {
            return Err(self.invalid(
                "robot.base_link / robot.tip_link",
                "\"\"",
                "name the chain's base and tip links of the URDF",
            ));
        }
        if s.grasped.collision == CollisionKind::Trimesh {
            return Err(self.invalid(
                "grasped.collision",
                "\"trimesh\"",
                "a moving part needs convex geometry: use convex_hull, convex_pieces or decompose",
            ));
        }
        for (field, r) in [
            ("fixed.decompose_resolution", s.fixed.decompose_resolution),
            (
                "grasped.decompose_resolution",
                s.grasped.decompose_resolution,
            ),
        ] {
            if !(8..=512).contains(&r) {
                return Err(self.invalid(
                    field,
                    r,
                    "VHACD resolution must be between 8 and 512 (64 is a good start)",
                ));
            }
        }
        Ok(())
    }

    /// The poses, the end-effector points, the starts, the goal's axis and depth.
    fn validate_geometry(&self) -> Result<(), TaskError> {
        let s = &self.spec;
        let poses: Vec<(String, &PoseSpec)> = [
            ("fixed.pose".to_string(), &s.fixed.pose),
            ("grasped.grasp".into(), &s.grasped.grasp),
            ("goal.pose".into(), &s.goal.pose),
        ]
        .into_iter()
        .chain(
            s.starts
                .iter()
                .map(|(k, v)| (format!("starts.{k}.pose"), &v.pose)),
        )
        .collect();
        for (field, p) in poses {
            if !p.is_finite() {
                return Err(self.invalid(
                    &field,
                    format!("{p:?}"),
                    "every number of a pose must be finite",
                ));
            }
            if p.xyz.iter().any(|v| v.abs() > 10.0) {
                return Err(self.invalid(&field, format!("{:?}", p.xyz), "a position over 10 m from the robot base: positions are in metres, not millimetres"));
            }
        }
        for (i, p) in s.grasped.ee_points.iter().enumerate() {
            if p.iter().any(|v| !v.is_finite() || v.abs() > 1.0) {
                return Err(self.invalid(
                    &format!("grasped.ee_points[{i}]"),
                    format!("{p:?}"),
                    "end-effector points are in metres in the part frame, finite and within 1 m",
                ));
            }
        }
        let e = s.ee_points();
        let area = (e[1] - e[0]).cross(&(e[2] - e[0])).norm();
        if area < 1e-6 {
            return Err(self.invalid("grasped.ee_points", format!("{:?}", s.grasped.ee_points), "the three points are (nearly) collinear, so they do not fix the part's orientation; spread them a few centimetres apart"));
        }
        for required in ["easy", "hard"] {
            if !s.starts.contains_key(required) {
                return Err(self.invalid("starts", s.starts.keys().cloned().collect::<Vec<_>>().join(", "), &format!("a task needs at least the starts `easy` and `hard`; add [starts.{required}]")));
            }
        }
        let a = s.goal.axis;
        let an = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        if !(an.is_finite() && an > 1e-9) {
            return Err(self.invalid(
                "goal.axis",
                format!("{a:?}"),
                "give a non-zero direction, e.g. [0, 0, 1]",
            ));
        }
        if !(s.goal.depth.is_finite() && s.goal.depth > 0.0 && s.goal.depth < 1.0) {
            return Err(self.invalid(
                "goal.depth",
                s.goal.depth,
                "the insertion depth is in metres, in (0, 1)",
            ));
        }
        Ok(())
    }

    /// The horizon: its steps, the control period and the physics step within it.
    fn validate_horizon(&self) -> Result<(), TaskError> {
        let s = &self.spec;
        let h = &s.horizon;
        if !(1..=2000).contains(&h.t_traj) {
            return Err(self.invalid("horizon.t_traj", h.t_traj, "must be 1 to 2000 steps"));
        }
        if h.t_final > 2000 {
            return Err(self.invalid("horizon.t_final", h.t_final, "must be 0 to 2000 steps"));
        }
        if !(h.dt > 0.0 && h.dt <= 1.0) {
            return Err(self.invalid(
                "horizon.dt",
                h.dt,
                "the control period must be in (0, 1] s; the method uses 0.05",
            ));
        }
        if !(h.physics_dt > 0.0 && h.physics_dt <= h.dt) {
            return Err(self.invalid("horizon.physics_dt", h.physics_dt, "the physics step must be positive and at most the control period; the method uses 0.001"));
        }
        let ratio = h.dt / h.physics_dt;
        if (ratio - ratio.round()).abs() > 1e-6 {
            return Err(self.invalid(
                "horizon.physics_dt",
                h.physics_dt,
                "the control period must be a whole number of physics steps",
            ));
        }
        Ok(())
    }

    /// The warm start's gains.
    fn validate_controller(&self) -> Result<(), TaskError> {
        let s = &self.spec;
        let c = &s.controller;
        if !(c.kp.is_finite() && c.kp >= 0.0 && c.kp <= 1e4) {
            return Err(self.invalid(
                "controller.kp",
                c.kp,
                "must be in [0, 10000]; the method uses 50",
            ));
        }
        if !(c.kd.is_finite() && c.kd >= 0.0 && c.kd <= 1e3) {
            return Err(self.invalid(
                "controller.kd",
                c.kd,
                "must be in [0, 1000]; the method uses 9",
            ));
        }
        if let Some(g) = &c.g
            && g.iter().any(|v| !v.is_finite() || *v <= 0.0)
        {
            return Err(self.invalid(
                "controller.g",
                format!("{g:?}"),
                "every gain must be positive and finite",
            ));
        }
        Ok(())
    }

    /// The estimation noise and the cell's errors.
    fn validate_noise(&self) -> Result<(), TaskError> {
        let s = &self.spec;
        let n = &s.noise;
        for (f, v, max) in [
            ("noise.fixed_pos_mm", n.fixed_pos_mm, 50.0),
            ("noise.fixed_rot_deg", n.fixed_rot_deg, 30.0),
            ("noise.grasp_pos_mm", n.grasp_pos_mm, 50.0),
            ("noise.grasp_rot_deg", n.grasp_rot_deg, 30.0),
        ] {
            if !(v.is_finite() && (0.0..=max).contains(&v)) {
                return Err(self.invalid(f, v, &format!("a standard deviation in [0, {max}]")));
            }
        }
        if !(n.taught_pos_mm.is_finite() && (0.0..=10.0).contains(&n.taught_pos_mm)) {
            return Err(self.invalid(
                "noise.taught_pos_mm",
                n.taught_pos_mm,
                "a standard deviation in [0, 10] mm; 0.1 is the default, 0 teaches the true goal",
            ));
        }
        if !(n.payload_mass_frac.is_finite() && (0.0..=1.0).contains(&n.payload_mass_frac)) {
            return Err(self.invalid(
                "noise.payload_mass_frac",
                n.payload_mass_frac,
                "a relative standard deviation in [0, 1]; 0.2 is the default, 0 compensates the part's true mass",
            ));
        }
        for (f, v) in [
            ("noise.joint_friction_frac", n.joint_friction_frac),
            ("noise.joint_stiction_frac", n.joint_stiction_frac),
        ] {
            if !(v.is_finite() && (0.0..=0.5).contains(&v)) {
                return Err(self.invalid(
                    f,
                    v,
                    "a fraction of each joint's effort limit in [0, 0.5]; the defaults are 0.01 (friction) and 0.015 (stiction), 0 turns it off",
                ));
            }
        }
        if n.joint_stiction_frac < n.joint_friction_frac {
            return Err(self.invalid(
                "noise.joint_stiction_frac",
                n.joint_stiction_frac,
                &format!(
                    "the breakaway friction must be at least the Coulomb friction (noise.joint_friction_frac = {}); raise it or lower joint_friction_frac",
                    n.joint_friction_frac
                ),
            ));
        }
        Ok(())
    }

    /// The success distance and the table.
    fn validate_cell(&self) -> Result<(), TaskError> {
        let s = &self.spec;
        if !(s.success_mm.is_finite() && s.success_mm > 0.0 && s.success_mm <= 100.0) {
            return Err(self.invalid(
                "success_mm",
                s.success_mm,
                "must be in (0, 100] mm; the paper uses 2",
            ));
        }
        if s.table
            .half_extents
            .iter()
            .any(|v| !(v.is_finite() && *v > 0.0))
            || !s.table.z.is_finite()
        {
            return Err(self.invalid(
                "table",
                format!("{:?}", s.table),
                "table height and half extents must be finite, half extents positive",
            ));
        }
        Ok(())
    }
}

fn origin_display(origin: &TaskOrigin) -> String {
    match origin {
        TaskOrigin::Builtin(name) => format!("tasks/{name}/task.toml (built in)"),
        TaskOrigin::File(p) => p.display().to_string(),
    }
}
