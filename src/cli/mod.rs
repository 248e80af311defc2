//! Subcommand handlers, one module per area. Each returns `Result<(), Exit>`.

mod bench;
mod cad;
mod plan;
mod robot;
pub mod session;
mod task;
mod tui;

use crate::{Cli, Command, Exit};

/// Run the subcommand the user asked for.
pub fn dispatch(cli: &Cli) -> Result<(), Exit> {
    match &cli.command {
        Some(Command::Tasks { json }) => task::tasks(*json),
        Some(Command::Run { script, json }) => session::run(cli, script, *json),
        Some(Command::Sessions { action, json }) => session::sessions(cli, action, *json),
        Some(Command::Replay { id, verify, json }) => session::replay(cli, id, *verify, *json),
        Some(Command::Merge { dir, json }) => session::merge(cli, dir, *json),
        Some(Command::Cad {
            file,
            unit,
            collision,
            resolution,
            json,
        }) => cad::cad(file, unit, collision, *resolution, *json),
        Some(Command::Robot {
            urdf,
            base,
            tip,
            package,
            json,
        }) => robot::robot(urdf, base.as_deref(), tip.as_deref(), package, *json),
        Some(Command::Show { task, json }) => task::show(task, *json),
        Some(Command::NewTask {
            dir,
            fixed,
            grasped,
            unit,
            robot,
            force,
            family,
            width_mm,
            thickness_mm,
            clearance_mm,
            depth_mm,
            chamfer_mm,
            peg_length_mm,
            tilt_deg,
        }) => match family {
            Some(name) => task::new_family_task(
                dir,
                name,
                &task::FamilyFlags {
                    width_mm: *width_mm,
                    thickness_mm: *thickness_mm,
                    clearance_mm: *clearance_mm,
                    depth_mm: *depth_mm,
                    chamfer_mm: *chamfer_mm,
                    peg_length_mm: *peg_length_mm,
                    tilt_deg: *tilt_deg,
                },
                robot.as_deref(),
                *force,
            ),
            None => match (fixed, grasped) {
                (Some(f), Some(g)) => task::new_task(dir, f, g, unit, robot.as_deref(), *force),
                _ => Err(Exit::bad_input(
                    "new-task: --fixed FILE and --grasped FILE are both required (or --family NAME to generate the two parts; --family list prints the sample)",
                )),
            },
        },
        Some(Command::Plan {
            task,
            start,
            seed,
            repeat,
            out,
            json,
        }) => plan::plan(
            task,
            start.as_deref(),
            *seed,
            *repeat,
            out.as_deref(),
            *json,
        ),
        Some(Command::Train {
            task,
            start,
            method,
            seed,
            reporting,
            iterations,
            repeats,
            perturb,
            json,
        }) => session::train(
            cli,
            task,
            start.as_deref(),
            method.as_deref(),
            root_seed(*seed, *reporting)?,
            (*iterations, *repeats, *perturb),
            *json,
        ),
        Some(Command::Experiment { which }) => experiment(cli, which),
        Some(Command::Tui { task, replay }) => tui::tui(cli, task.as_deref(), replay.as_deref()),
        // With no subcommand: the workbench on a terminal, the task list otherwise.
        None if std::io::IsTerminal::is_terminal(&std::io::stdout()) => tui::tui(cli, None, None),
        Some(Command::Bench { what, task, json }) => bench::bench(what, task, *json, cli.quiet),
        None => task::tasks(false),
    }
}

/// `fitbench experiment ...`.
fn experiment(cli: &Cli, which: &crate::ExperimentKind) -> Result<(), Exit> {
    match which {
        crate::ExperimentKind::FixedStarts {
            tasks,
            methods,
            trials,
            iterations,
            seed,
            repeats,
            perturb,
            shard,
            json,
        } => session::fixed_starts(
            cli,
            (tasks, methods),
            (*trials, *iterations),
            root_seed(seed.seed, seed.reporting)?,
            (*repeats, *perturb),
            shard.shard.zip(shard.out.as_deref()),
            *json,
        ),
        crate::ExperimentKind::Generalize(args) => session::generalize(cli, args),
    }
}

/// The root seed of `--seed K` in the development stream, or with `--reporting` in the
/// reporting stream; exit 2 for a K that is not below 2^63.
pub(crate) fn root_seed(k: u64, reporting: bool) -> Result<u64, Exit> {
    fitbench::seed::stream_root(k, reporting).ok_or_else(|| {
        Exit::bad_input(format!(
            "--seed {k}: give a seed below 2^63 = {} (add --reporting for the reporting stream)",
            fitbench::seed::REPORTING_BASE
        ))
    })
}

/// Print a serialisable value as one pretty JSON document on stdout.
pub fn print_json<T: serde::Serialize>(v: &T) -> Result<(), Exit> {
    let s = serde_json::to_string_pretty(v)
        .map_err(|e| Exit::failed(format!("cannot serialise output: {e}")))?;
    println!("{s}");
    Ok(())
}
