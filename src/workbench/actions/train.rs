//! The training actions: `ilqg N`, `train [METHOD] [N]` and `eval`, and what they share.

use std::sync::Arc;

use super::super::*;

/// `ilqg N`: N iterations of policy search on the current plan, continuing the training.
pub(super) fn ilqg(
    state: &mut State,
    action: &Action,
    n: &u64,
    ctx: &mut JobCtx<'_>,
) -> Result<Outcome, WorkbenchError> {
    let (ts, plan) = task_and_plan(state, action)?;
    let mut trainer = match state.trainer.take() {
        Some(t) => Arc::try_unwrap(t).unwrap_or_else(|a| (*a).clone()),
        None => new_trainer(state, &ts, &plan, state.params.method, action)?,
    };
    let mut rows = Vec::new();
    for k in 0..*n {
        if ctx.stop_here() {
            break;
        }
        ctx.report("ilqg", k, *n, format!("iteration {} of {n}", k + 1));
        rows.push(trainer.iterate().map_err(|e| stage_err(action, e))?);
        ctx.report_train("ilqg", k + 1, *n, &trainer);
    }
    nothing_finished(&rows, ctx)?;
    ctx.report("ilqg", *n, *n, "done");
    let out = trained_outcome(&trainer, rows, None);
    Ok(keep_trained(state, trainer, out, ctx))
}

/// `train [METHOD] [N]`: from scratch on the current plan (planned first when there is none
/// or it is stale) until the noise-free rollout succeeds or N iterations ran, then polished
/// and executed again.
pub(super) fn train(
    state: &mut State,
    action: &Action,
    (method, iterations): (&Option<params::Method>, &Option<u64>),
    ctx: &mut JobCtx<'_>,
    artifacts: &mut Vec<Artifact>,
) -> Result<Outcome, WorkbenchError> {
    let method = method.unwrap_or(state.params.method);
    let max = iterations.unwrap_or(state.params.max_iterations);
    if state.plan.is_none() || state.plan_stale().is_some() {
        let ts = current_task(state, action)?;
        super::plan::make_plan(state, &ts, ctx, artifacts)?;
    }
    let (ts, plan) = task_and_plan(state, action)?;
    state.trainer = None;
    if method.learning().is_none() {
        train_mp_pd(state, action, (&ts, &plan), method, ctx)
    } else {
        train_learning(state, action, (&ts, &plan), (method, max), ctx)
    }
}

/// `train mp-pd`: the 1 kHz PD baseline's noise-free rollout, executed again.
fn train_mp_pd(
    state: &mut State,
    action: &Action,
    (ts, plan): (&Arc<TaskState>, &Arc<crate::plan::Plan>),
    method: params::Method,
    ctx: &mut JobCtx<'_>,
) -> Result<Outcome, WorkbenchError> {
    ctx.report("mp-pd", 0, 1, "1 kHz PD tracking the plan");
    let e = mp_pd_eval(state, ts, plan, action)?;
    let rep = repeat_outcome(state, ts, plan, None, action, ctx)?;
    ctx.report("mp-pd", 1, 1, "done");
    let cancelled = ctx.stopped_at.is_some();
    Ok(Outcome::Trained(Trained {
        method: method.name().to_string(),
        iterations: Vec::new(),
        total_iterations: 0,
        rollouts: 0,
        success: e.success,
        final_distance_mm: e.final_distance_mm,
        depth_mm: e.depth_mm,
        rollouts_to_success: e.success.then_some(0),
        curves: None,
        kept: crate::gps::Kept::new(None, &rep),
        cancelled,
        stopped: None,
    }))
}

/// `train` of a learning method: iterations until the first success, polishing, the
/// executions again.
fn train_learning(
    state: &mut State,
    action: &Action,
    (ts, plan): (&Arc<TaskState>, &Arc<crate::plan::Plan>),
    (method, max): (params::Method, u64),
    ctx: &mut JobCtx<'_>,
) -> Result<Outcome, WorkbenchError> {
    let mut trainer = new_trainer(state, ts, plan, method, action)?;
    let mut rows: Vec<crate::gps::TrainIteration> = Vec::new();
    let (mut first, mut stopped) = (None, None);
    let progress = |k: u64, last: Option<&crate::gps::TrainIteration>| match last {
        None => format!("{method}: iteration 1 of at most {max}"),
        Some(r) => format!(
            "{method}: iteration {} of at most {max} (last: cost {:.2}, {:.2} mm)",
            k + 1,
            r.cost,
            r.final_distance_mm
        ),
    };
    // A stop point before each iteration, as `ilqg N` has them.
    if max > 0 && !ctx.stop_here() {
        ctx.report("train", 0, max, progress(0, None));
        (first, stopped) =
            crate::experiment::train_until_success(&mut trainer, max, &mut |t, row| {
                rows.push(row.clone());
                let k = rows.len() as u64;
                ctx.report_train("train", k, max, t);
                if row.success || k >= max || ctx.stop_here() {
                    return false;
                }
                ctx.report("train", k, max, progress(k, Some(row)));
                true
            })
            .map_err(|e| stage_err(action, e))?;
    }
    nothing_finished(&rows, ctx)?;
    let polish = polish_trained(state, (ts, plan), &mut trainer, &mut rows, action, ctx)?;
    let rep = repeat_outcome(state, ts, plan, Some(trainer.controller()), action, ctx)?;
    ctx.report("train", max, max, "done");
    let mut out = trained_outcome(&trainer, rows, first);
    if let (Some(f), Some(p)) = (first, &polish) {
        out.rollouts = f + p.rollouts;
    }
    out.kept = crate::gps::Kept::new(polish, &rep);
    out.stopped = stopped;
    Ok(keep_trained(state, trainer, out, ctx))
}

/// The outcome of a training job, marked cancelled when the job was stopped, and its trainer
/// kept as the workbench's current one.
fn keep_trained(
    state: &mut State,
    trainer: crate::gps::Trainer,
    mut out: Trained,
    ctx: &JobCtx<'_>,
) -> Outcome {
    out.cancelled = ctx.stopped_at.is_some();
    state.trainer = Some(Arc::new(trainer));
    Outcome::Trained(out)
}

/// `eval`: the noise-free rollout of the current controller (the method's first one when
/// nothing was trained yet).
pub(super) fn eval(
    state: &mut State,
    action: &Action,
    ctx: &mut JobCtx<'_>,
) -> Result<Outcome, WorkbenchError> {
    let (ts, plan) = task_and_plan(state, action)?;
    Ok(
        if state.trainer.is_none() && state.params.method.learning().is_none() {
            let e = mp_pd_eval(state, &ts, &plan, action)?;
            Outcome::Evaluated(evaluated("mp-pd", 0, &e))
        } else {
            let trainer = match &state.trainer {
                Some(t) => t.clone(),
                None => Arc::new(new_trainer(state, &ts, &plan, state.params.method, action)?),
            };
            ctx.report("eval", 0, 1, "noise-free rollout");
            let e = match &trainer.last_eval {
                Some(e) => e.clone(),
                None => trainer.evaluate().map_err(|e| stage_err(action, e))?,
            };
            let name = trainer.method.name();
            Outcome::Evaluated(evaluated(name, trainer.iterations.len() as u64, &e))
        },
    )
}

/// A fresh trainer of `method` on `plan`: trial 0 of the seed tree, as `plan` used.
fn new_trainer(
    state: &State,
    ts: &TaskState,
    plan: &crate::plan::Plan,
    method: params::Method,
    action: &Action,
) -> Result<crate::gps::Trainer, WorkbenchError> {
    let Some(m) = method.learning() else {
        return Err(WorkbenchError::Stage {
            action: action.to_string(),
            reason: "method mp-pd does not learn: `train mp-pd` runs it; `set method mp-ilqg` (or ilqg, mp-cost, pd-warm) before `ilqg N`".into(),
            bad_input: true,
        });
    };
    let parts = SetupParts::of(state, ts)?;
    crate::gps::Trainer::new(
        &parts.setup(ts, plan),
        m,
        gps_config(&state.params, &parts.spec).map_err(|e| input_err(action, e))?,
    )
    .map_err(|e| stage_err(action, e))
}

/// What a [`crate::gps::TrialSetup`] of the workbench's one trial (trial 0 of its seed) refers
/// to.
struct SetupParts {
    spec: crate::task::TaskSpec,
    tree: SeedTree,
    trial: crate::scene::TrialGeometry,
    pose: nalgebra::Isometry3<f64>,
}

impl SetupParts {
    fn of(state: &State, ts: &TaskState) -> Result<SetupParts, WorkbenchError> {
        let spec = effective_spec(state, ts);
        let tree = SeedTree::new(state.params.seed);
        let trial = crate::scene::TrialGeometry::sample(&spec, &ts.assets.robot, &tree, 0);
        let pose = start_pose(state, ts)?;
        Ok(SetupParts {
            spec,
            tree,
            trial,
            pose,
        })
    }

    fn setup<'a>(
        &'a self,
        ts: &'a TaskState,
        plan: &'a crate::plan::Plan,
    ) -> crate::gps::TrialSetup<'a> {
        crate::gps::TrialSetup {
            assets: &ts.assets,
            spec: &self.spec,
            trial: &self.trial,
            start_pose: &self.pose,
            plan,
            tree: &self.tree,
            trial_index: 0,
        }
    }
}

/// The final controller of `train` (`None`: the `mp-pd` baseline) executed `repeats` times on
/// a cell perturbed by `perturb`: trial 0 of the seed tree, as `plan` and the trainer used.
fn repeat_outcome(
    state: &State,
    ts: &TaskState,
    plan: &crate::plan::Plan,
    controller: Option<&crate::control::LinearGaussian>,
    action: &Action,
    ctx: &mut JobCtx<'_>,
) -> Result<crate::gps::Repeats, WorkbenchError> {
    let n = state.params.repeats;
    if ctx.stop_here() {
        return Ok(crate::gps::Repeats {
            successes: 0,
            repeats: 0,
            final_distance_mm: Vec::new(),
        });
    }
    ctx.report(
        "repeat",
        0,
        n,
        format!("executing the final controller {n} times on a perturbed cell"),
    );
    let parts = SetupParts::of(state, ts)?;
    let setup = parts.setup(ts, plan);
    let repeat = crate::gps::Repeat {
        executions: n,
        scale: state.params.perturb,
    };
    let g;
    let what = match controller {
        Some(c) => crate::gps::Executed::Controller(c),
        None => {
            g = pd_baseline(&setup, action)?.1;
            crate::gps::Executed::Pd(&g)
        }
    };
    crate::gps::repeat_executions(&setup, what, repeat).map_err(|e| stage_err(action, e))
}

fn trained_outcome(
    trainer: &crate::gps::Trainer,
    rows: Vec<crate::gps::TrainIteration>,
    rollouts_to_success: Option<u64>,
) -> Trained {
    let eval = trainer.last_eval.as_ref();
    Trained {
        method: trainer.method.name().to_string(),
        iterations: rows,
        total_iterations: trainer.iterations.len() as u64,
        rollouts: trainer.rollouts(),
        success: eval.is_some_and(|e| e.success),
        final_distance_mm: eval.map_or(f64::NAN, |e| e.final_distance_mm),
        depth_mm: eval.map_or(f64::NAN, |e| e.depth_mm),
        rollouts_to_success,
        curves: (!trainer.iterations.is_empty()).then(|| TrainCurves::of(trainer)),
        kept: crate::gps::Kept::default(),
        cancelled: false,
        stopped: None,
    }
}

/// [`crate::gps::Trainer::polish`] with the task's `[gps] polish_iterations`, rehearsing on
/// trial 0's cell, with progress and cancellation; every iteration it runs is added to `rows`.
fn polish_trained(
    state: &State,
    (ts, plan): (&TaskState, &crate::plan::Plan),
    trainer: &mut crate::gps::Trainer,
    rows: &mut Vec<crate::gps::TrainIteration>,
    action: &Action,
    ctx: &mut JobCtx<'_>,
) -> Result<Option<crate::gps::Polish>, WorkbenchError> {
    let parts = SetupParts::of(state, ts)?;
    let max = gps_config(&state.params, &parts.spec)
        .map_err(|e| input_err(action, e))?
        .polish_iterations;
    let setup = parts.setup(ts, plan);
    if max > 0 && trainer.last_eval.as_ref().is_some_and(|e| e.success) {
        ctx.report(
            "polish",
            0,
            max as u64,
            format!(
                "rehearsing the successful controller {} times on a perturbed cell",
                crate::gps::REHEARSALS
            ),
        );
    }
    let mut k = 0;
    let polish = trainer
        .polish(
            max,
            &mut |t, candidate| crate::gps::rehearse(&setup, t.controller(), candidate),
            &mut |t| {
                k += 1;
                if let Some(r) = t.iterations.last() {
                    rows.push(r.clone());
                    ctx.report(
                        "polish",
                        k,
                        max as u64,
                        format!(
                            "after the first success: iteration {k} of at most {max}, {:.2} mm{}",
                            r.final_distance_mm,
                            if r.success { ", rehearsing it" } else { "" }
                        ),
                    );
                }
                !ctx.stop_here()
            },
        )
        .map_err(|e| stage_err(action, e))?;
    Ok(polish)
}

/// `Err(Cancelled)` when the job was cancelled before it finished an iteration: then it keeps
/// nothing and is not recorded.
fn nothing_finished(
    rows: &[crate::gps::TrainIteration],
    ctx: &JobCtx<'_>,
) -> Result<(), WorkbenchError> {
    match ctx.stopped_at {
        Some(_) if rows.is_empty() => Err(WorkbenchError::Cancelled {
            action: ctx.action.clone(),
        }),
        _ => Ok(()),
    }
}

fn evaluated(method: &str, iterations: u64, e: &crate::sim::Rollout) -> Evaluated {
    Evaluated {
        method: method.to_string(),
        iterations,
        success: e.success,
        final_distance_mm: e.final_distance_mm,
        depth_mm: e.depth_mm,
        distance_mm: e.distance_mm.clone(),
        max_contacts: e.contacts.iter().copied().max().unwrap_or(0) as u64,
    }
}

/// The 1 kHz PD baseline's noise-free rollout on the current plan (trial 0).
fn mp_pd_eval(
    state: &State,
    ts: &TaskState,
    plan: &crate::plan::Plan,
    action: &Action,
) -> Result<crate::sim::Rollout, WorkbenchError> {
    let parts = SetupParts::of(state, ts)?;
    let (cell, g) = pd_baseline(&parts.setup(ts, plan), action)?;
    crate::gps::mp_pd_rollout(&cell, plan, &g, None).map_err(|e| stage_err(action, e))
}

/// The cell of `setup` and the 1 kHz PD baseline's gains on it (the task's G, or the cell's
/// default), as the baseline's rollout and its executions again use them.
fn pd_baseline(
    setup: &crate::gps::TrialSetup<'_>,
    action: &Action,
) -> Result<(crate::sim::Cell, Vec<f64>), WorkbenchError> {
    let sim_cfg = crate::sim::SimConfig::from_task(setup.spec).map_err(|e| stage_err(action, e))?;
    crate::gps::pd_baseline(setup, &sim_cfg).map_err(|e| stage_err(action, e))
}
