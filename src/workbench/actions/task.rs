//! The actions on the task and the parameters: `task`, `start`, `set`, `save`.

use std::sync::Arc;

use serde::Serialize;

use super::super::*;

/// `task PATH|NAME`: load the task, its robot and parts, and take its parameters.
pub(super) fn load_task(
    state: &mut State,
    task: &String,
    ctx: &mut JobCtx<'_>,
) -> Result<Outcome, WorkbenchError> {
    ctx.report("load", 0, 3, format!("reading {task}"));
    let loaded = LoadedTask::load(task)?;
    ctx.check_cancel()?;
    ctx.report("hash", 1, 3, format!("hashing {}", loaded.display()));
    let content_hash = loaded.content_hash()?;
    ctx.check_cancel()?;
    ctx.report(
        "models",
        2,
        3,
        format!("loading the robot and parts of {}", loaded.display()),
    );
    let assets = Arc::new(crate::scene::load_assets(&loaded)?);
    ctx.check_cancel()?;
    let s = &loaded.spec;
    let p = &mut state.params;
    p.kp = s.controller.kp;
    p.kd = s.controller.kd;
    p.t_traj = s.horizon.t_traj as u64;
    p.t_final = s.horizon.t_final as u64;
    p.fixed_pos_mm = s.noise.fixed_pos_mm;
    p.fixed_rot_deg = s.noise.fixed_rot_deg;
    p.grasp_pos_mm = s.noise.grasp_pos_mm;
    p.grasp_rot_deg = s.noise.grasp_rot_deg;
    params_from_gps_table(p, s).map_err(|e| input_err(format!("task {task}"), e))?;
    let out = TaskLoaded {
        name: s.name.clone(),
        origin: loaded.display(),
        content_hash: content_hash.clone(),
        starts: s.starts.keys().cloned().collect(),
        horizon: s.horizon.steps() as u64,
        dt: s.horizon.dt,
        success_mm: s.success_mm,
        params: state.params.clone(),
    };
    state.task = Some(Arc::new(TaskState {
        task: loaded,
        content_hash,
        assets,
    }));
    state.start = None;
    state.plan = None;
    state.plan_inputs = None;
    state.trainer = None;
    ctx.report("done", 3, 3, format!("loaded {}", out.name));
    Ok(Outcome::TaskLoaded(out))
}

/// `start NAME`: choose the start the next plan starts from.
pub(super) fn set_start(
    state: &mut State,
    action: &Action,
    start: &str,
) -> Result<Outcome, WorkbenchError> {
    let ts = current_task(state, action)?;
    let spec = ts.task.start(start)?;
    let out = StartSet {
        name: start.to_string(),
        description: spec.description.clone(),
        xyz: spec.pose.xyz,
        rpy: spec.pose.rpy,
    };
    state.start = Some(start.to_string());
    state.trainer = None;
    Ok(Outcome::StartSet(out))
}

/// `set NAME VALUE`: change one parameter; the training starts afresh.
pub(super) fn set_param(
    state: &mut State,
    name: &str,
    value: &ParamValue,
) -> Result<Outcome, WorkbenchError> {
    let info = param_info(name)?;
    let old = state.params.set(info.name, value)?;
    state.trainer = None;
    Ok(Outcome::ParamSet(ParamSet {
        name: info.name.to_string(),
        unit: info.unit.to_string(),
        old,
        new: state.params.get(info.name)?,
    }))
}

/// `save [NAME]`: the parameters and the task as an artifact.
pub(super) fn save_artifact(
    state: &mut State,
    action: &Action,
    name: &Option<String>,
    artifacts: &mut Vec<Artifact>,
) -> Result<Outcome, WorkbenchError> {
    let ts = current_task(state, action)?;
    let base = match name {
        Some(n) => {
            let ok = !n.is_empty()
                && n.len() <= 64
                && n.chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
            if !ok {
                return Err(WorkbenchError::BadArtifactName { name: n.clone() });
            }
            n.clone()
        }
        None => format!("save-{:03}", state.saves + 1),
    };
    #[derive(Serialize)]
    struct SaveFile<'a> {
        format_version: u32,
        task: &'a str,
        task_origin: String,
        task_hash: &'a str,
        task_text: &'a str,
        start: Option<&'a str>,
        params: &'a Params,
    }
    let file = SaveFile {
        format_version: 1,
        task: &ts.task.spec.name,
        task_origin: ts.task.display(),
        task_hash: &ts.content_hash,
        task_text: &ts.task.text,
        start: state.start.as_deref(),
        params: &state.params,
    };
    let mut bytes = serde_json::to_vec_pretty(&file).map_err(|e| WorkbenchError::Serialize {
        what: "the saved parameters".into(),
        reason: e.to_string(),
    })?;
    bytes.push(b'\n');
    let artifact = format!("{base}.json");
    let out = Saved {
        artifact: artifact.clone(),
        bytes: bytes.len() as u64,
        hash: format!(
            "{:016x}",
            crate::task::fnv1a64(&bytes, crate::task::FNV_OFFSET)
        ),
    };
    artifacts.push(Artifact {
        name: artifact,
        bytes,
    });
    state.saves += 1;
    Ok(Outcome::Saved(out))
}
