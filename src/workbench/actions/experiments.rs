//! The experiments run from the workbench: `experiment fixed-starts` and `generalize`.

use std::sync::atomic::AtomicBool;

use super::super::*;

/// `generalize`: the current task with the parameters applied (seed, samples, kl_step,
/// alpha, max_iterations per placement), the default pre-training and cloning settings;
/// the placements, policies and part of the run as `job` gives them.
pub(super) fn run_generalize(
    state: &State,
    job: &GeneralizeJob,
    action: &Action,
    ctx: &mut JobCtx<'_>,
) -> Result<crate::experiment::generalize::GeneralizeReport, WorkbenchError> {
    use crate::experiment::generalize::{GeneralizeOptions, generalize, parse_policies};
    let ts = current_task(state, action)?;
    let policy = &job.policy;
    let policies = parse_policies(policy).ok_or_else(|| WorkbenchError::Stage {
        action: action.to_string(),
        reason: format!("policy '{policy}': attention, mlp or both"),
        bad_input: true,
    })?;
    let spec = effective_spec(state, &ts);
    let plan_cfg =
        crate::plan::PlanConfig::from_task(&ts.task).map_err(|e| WorkbenchError::Stage {
            action: action.to_string(),
            reason: e.to_string(),
            bad_input: e.is_bad_input(),
        })?;
    let gps = gps_config(&state.params, &spec).map_err(|e| input_err(action, e))?;
    let tctx = crate::experiment::TrialContext {
        assets: &ts.assets,
        spec: &spec,
        plan_noise: &ts.task.spec.noise,
        plan_cfg: &plan_cfg,
        gps: &gps,
        max_iterations: state.params.max_iterations,
        repeat: crate::gps::Repeat::NONE,
    };
    let nn = crate::nn::NnSettings::from_task(&spec).map_err(|e| input_err(action, e))?;
    let (pretrain_goals, pretrain_fixed) = state.params.pretrain_goals.boxes();
    let opts = GeneralizeOptions {
        net: nn.net,
        bc: nn.bc,
        data: nn.data,
        train: job.train as usize,
        test: job.test as usize,
        policies,
        max_iterations: state.params.max_iterations,
        pretrain: state.params.pretrain as usize,
        pretrain_goals,
        pretrain_fixed,
        dagger: state.params.dagger as usize,
        gps_rounds: state.params.gps_rounds as usize,
        gps_weight: state.params.gps_weight,
        teachers_only: job
            .kept_teachers
            .as_ref()
            .map(|k| k.iter().map(|&i| i as usize).collect()),
        shard: job.shard,
        teachers_given: match job.teachers.as_deref() {
            Some(dir) => Some(std::sync::Arc::new(shard_teachers(dir, action)?)),
            None => None,
        },
        ..GeneralizeOptions::default()
    };
    let tree = SeedTree::new(state.params.seed);
    let cancel: &AtomicBool = ctx.cancel;
    generalize(&tctx, &opts, &tree, cancel, &mut |p| {
        (ctx.progress)(&Progress {
            phase: p.phase.to_string(),
            done: p.done,
            total: p.total,
            message: p.message,
            train: None,
            map: p.map,
        })
    })
    .map_err(|e| experiment_err(&action.to_string(), e))
}

/// The teachers of the generalization shards in `dir`, every unit once.
fn shard_teachers(
    dir: &str,
    action: &Action,
) -> Result<Vec<crate::experiment::generalize::TeacherRecord>, WorkbenchError> {
    use crate::experiment::shard::{ShardError, ShardFile, merge_generalize};
    let path = std::path::Path::new(dir);
    ShardFile::read_dir(path)
        .and_then(|files| merge_generalize(path, &files))
        .map(|m| m.teachers)
        .map_err(|e| WorkbenchError::Stage {
            action: action.to_string(),
            bad_input: matches!(e, ShardError::BadInput(_)),
            reason: e.to_string(),
        })
}

/// `experiment fixed-starts`: every task loaded fresh (with the workbench's parameters
/// applied except those a task file sets per task: kp, kd, horizon and noise come from
/// each task), the seed from the parameters; the trials of `shard` only, when set.
pub(super) fn run_fixed_starts(
    state: &State,
    job: &FixedStartsJob,
    ctx: &mut JobCtx<'_>,
) -> Result<crate::experiment::FixedStartsReport, WorkbenchError> {
    let (tasks, methods, trials) = (&job.tasks, &job.methods, job.trials);
    let action = "experiment fixed-starts";
    let mut loaded = Vec::new();
    for t in tasks {
        ctx.report("load", 0, tasks.len() as u64, format!("loading {t}"));
        let task = crate::task::LoadedTask::load(t)?;
        let assets = crate::scene::load_assets(&task)?;
        let cfg = crate::plan::PlanConfig::from_task(&task).map_err(|e| WorkbenchError::Stage {
            action: action.into(),
            reason: e.to_string(),
            bad_input: e.is_bad_input(),
        })?;
        // Each task file's own [gps] values win for that task over the parameters (which
        // follow the loaded task, if any).
        let mut p = state.params.clone();
        params_from_gps_table(&mut p, &task.spec).map_err(|e| input_err(action, e))?;
        let gps = gps_config(&p, &task.spec).map_err(|e| input_err(action, e))?;
        loaded.push((task, assets, cfg, gps));
    }
    let pairs: Vec<(&crate::task::LoadedTask, &crate::scene::TaskAssets)> =
        loaded.iter().map(|(t, a, _, _)| (t, a)).collect();
    let cfgs: Vec<crate::plan::PlanConfig> = loaded.iter().map(|(_, _, c, _)| c.clone()).collect();
    let gps: Vec<crate::gps::GpsConfig> = loaded.iter().map(|(_, _, _, g)| g.clone()).collect();
    let opts = crate::experiment::FixedStartsOptions {
        methods: methods.to_vec(),
        trials,
        max_iterations: job.iterations,
        repeat: crate::gps::Repeat {
            executions: state.params.repeats,
            scale: state.params.perturb,
        },
        shard: job.shard,
        ..Default::default()
    };
    let total = (tasks.len() * opts.starts.len() * methods.len()) as u64;
    ctx.report(
        "fixed-starts",
        0,
        total,
        format!("{total} cells of {trials} trials"),
    );
    let cancel: &AtomicBool = ctx.cancel;
    let tree = SeedTree::new(state.params.seed);
    crate::experiment::fixed_starts(&pairs, &cfgs, &gps, &opts, &tree, cancel, &mut |d| {
        ctx.report(
            "fixed-starts",
            d.done,
            d.total,
            format!(
                "{} {} {}: {}/{} (median rollouts {})",
                d.cell.task,
                d.cell.start,
                d.cell.method,
                d.cell.successes,
                d.cell.trials,
                d.cell.median_rollouts.map_or("-".into(), |m| m.to_string())
            ),
        )
    })
    .map_err(|e| experiment_err(action, e))
}

/// The workbench's error for experiment `action` failing with `e`: cancelled, or a stage error
/// with the experiment's reason (bad input when the experiment says so).
fn experiment_err(action: &str, e: crate::experiment::ExperimentError) -> WorkbenchError {
    match e {
        crate::experiment::ExperimentError::Cancelled => WorkbenchError::Cancelled {
            action: action.to_string(),
        },
        e => WorkbenchError::Stage {
            action: action.to_string(),
            bad_input: e.is_bad_input(),
            reason: e.to_string(),
        },
    }
}
