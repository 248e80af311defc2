//! One handler per workbench action, each a plain function of the state it changes; the
//! workbench's [`super::execute`] dispatches to them.

mod experiments;
mod help;
mod plan;
mod task;
mod train;

use super::*;

/// Run `action` on `state`, pushing the files it produced onto `artifacts`.
pub(super) fn run(
    state: &mut State,
    action: &Action,
    ctx: &mut JobCtx<'_>,
    artifacts: &mut Vec<Artifact>,
) -> Result<Outcome, WorkbenchError> {
    match action {
        Action::LoadTask { task } => task::load_task(state, task, ctx),
        Action::SetStart { start } => task::set_start(state, action, start),
        Action::SetParam { name, value } => task::set_param(state, name, value),
        Action::Assert { expr } => Ok(Outcome::Assertion(check_assert(
            state.latest.as_ref(),
            expr,
        )?)),
        Action::SaveArtifact { name } => task::save_artifact(state, action, name, artifacts),
        Action::Plan => plan::plan(state, action, ctx, artifacts),
        Action::Ilqg { n, .. } => train::ilqg(state, action, n, ctx),
        Action::Train {
            method, iterations, ..
        } => train::train(state, action, (method, iterations), ctx, artifacts),
        Action::Eval => train::eval(state, action, ctx),
        Action::FixedStarts(job) => Ok(Outcome::FixedStarts(experiments::run_fixed_starts(
            state, job, ctx,
        )?)),
        Action::Generalize(job) => Ok(Outcome::Generalized(experiments::run_generalize(
            state, job, action, ctx,
        )?)),
        Action::Help => help::help(state),
    }
}
