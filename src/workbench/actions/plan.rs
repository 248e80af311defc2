//! `plan`: the reference the controllers track, from the chosen start.

use std::sync::Arc;

use super::super::*;

/// `plan`: plan from the chosen start and make the reference; the training starts afresh.
pub(super) fn plan(
    state: &mut State,
    action: &Action,
    ctx: &mut JobCtx<'_>,
    artifacts: &mut Vec<Artifact>,
) -> Result<Outcome, WorkbenchError> {
    let ts = current_task(state, action)?;
    let out = make_plan(state, &ts, ctx, artifacts)?;
    state.trainer = None;
    Ok(Outcome::Planned(out))
}

/// Plan for the state's task `ts` and make the plan the state's, its reference an artifact.
pub(super) fn make_plan(
    state: &mut State,
    ts: &TaskState,
    ctx: &mut JobCtx<'_>,
    artifacts: &mut Vec<Artifact>,
) -> Result<Planned, WorkbenchError> {
    let (out, plan, artifact) = run_plan(state, ts, ctx)?;
    artifacts.push(artifact);
    state.plans += 1;
    state.plan = Some(Arc::new(plan));
    state.plan_inputs = Some(PlanInputs::of(state));
    Ok(out)
}

/// Plan for the state's task and start: trial 0 of the seed tree (its estimation noise).
fn run_plan(
    state: &State,
    ts: &TaskState,
    ctx: &mut JobCtx<'_>,
) -> Result<(Planned, crate::plan::Plan, Artifact), WorkbenchError> {
    use crate::plan::{PlanConfig, PlanRequest, plan};
    use crate::scene::TrialGeometry;
    let start = state.start.clone().unwrap_or_else(|| "easy".to_string());
    let start_spec = ts.task.start(&start)?;
    let spec = effective_spec(state, ts);
    let tree = SeedTree::new(state.params.seed);
    let trial = TrialGeometry::sample(&spec, &ts.assets.robot, &tree, 0);
    let cfg = PlanConfig::from_task(&ts.task).map_err(|e| WorkbenchError::Stage {
        action: "plan".into(),
        reason: e.to_string(),
        bad_input: e.is_bad_input(),
    })?;
    ctx.report("world", 0, 2, "building the collision world");
    let world = ts
        .assets
        .world(&spec, &trial.fixed_est, &trial.grasp_nominal, &cfg.world)
        .map_err(|e| WorkbenchError::Stage {
            action: "plan".into(),
            reason: e.to_string(),
            bad_input: true,
        })?;
    ctx.check_cancel()?;
    ctx.report("plan", 1, 2, format!("planning from {start}"));
    let req = PlanRequest {
        start_name: start.clone(),
        start_pose: start_spec.pose.to_isometry(),
        trial: trial.clone(),
        t_traj: spec.horizon.t_traj,
        t_final: spec.horizon.t_final,
        dt: spec.horizon.dt,
        noise: ts.task.spec.noise.clone(),
    };
    let p =
        plan(&ts.assets, &spec, &world, &req, &cfg, tree).map_err(|e| WorkbenchError::Stage {
            action: "plan".into(),
            reason: e.to_string(),
            bad_input: e.is_bad_input(),
        })?;
    let mut scratch = world.scratch();
    let min_clearance_mm = p.path[..p.insertion_start]
        .iter()
        .map(|q| world.clearance_mm(q, &mut scratch))
        .fold(f64::INFINITY, f64::min);
    let goal_planned = crate::plan::ee_points(
        world.robot(),
        &p.q_goal,
        &trial.grasp_nominal,
        &spec.grasped.ee_points,
    );
    let goal_taught = crate::plan::ee_points(
        world.robot(),
        &p.q_taught,
        &trial.grasp_nominal,
        &spec.grasped.ee_points,
    );
    let taught_offset_mm = (0..3)
        .map(|k| {
            ((0..3)
                .map(|i| (goal_planned[3 * k + i] - goal_taught[3 * k + i]).powi(2))
                .sum::<f64>())
            .sqrt()
                * 1e3
        })
        .fold(0.0, f64::max);
    let name = format!("plan-{:03}.json", state.plans + 1);
    let mut bytes = serde_json::to_vec(&p.reference).map_err(|e| WorkbenchError::Serialize {
        what: "the reference".into(),
        reason: e.to_string(),
    })?;
    bytes.push(b'\n');
    let out = Planned {
        start,
        path_length_rad: p.path_length_rad,
        waypoints: p.path.len() as u64,
        rrt_iterations: p.rrt_iterations as u64,
        shortcuts: p.shortcuts as u64,
        disassembly_mm: p.disassembly.length * 1e3,
        disassembly_direction: p.disassembly.direction,
        disassembly_source: p.disassembly.source.clone(),
        t_traj: p.reference.t_traj as u64,
        t_final: p.reference.t_final as u64,
        insertion_start: p.reference.insertion_start as u64,
        min_clearance_mm,
        estimate_error_mm: trial.fixed_error().0,
        taught_offset_mm,
        artifact: name.clone(),
    };
    ctx.report("plan", 2, 2, "planned");
    Ok((out, p, Artifact { name, bytes }))
}
