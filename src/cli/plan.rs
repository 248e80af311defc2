//! `fitbench plan TASK`: plan from a start to the goal, repeatedly, and report.

use std::path::Path;

use fitbench::plan::{ReportOptions, plan_report};
use fitbench::task::LoadedTask;

use super::print_json;
use crate::Exit;

/// `fitbench plan TASK [--start S] [--seed N] [--repeat N] [--out FILE] [--json]`.
pub fn plan(
    task: &str,
    start: Option<&str>,
    seed: u64,
    repeat: usize,
    out: Option<&Path>,
    json: bool,
) -> Result<(), Exit> {
    if repeat == 0 {
        return Err(Exit::bad_input("--repeat must be at least 1"));
    }
    let t = LoadedTask::load(task).map_err(Exit::bad_input)?;
    let opts = ReportOptions {
        start: start.map(str::to_string),
        seed,
        repeat,
        ..ReportOptions::default()
    };
    let (report, first) = plan_report(&t, &opts, None).map_err(|e| {
        if e.is_bad_input() {
            Exit::bad_input(&e)
        } else {
            Exit::failed(&e)
        }
    })?;
    if let (Some(path), Some(p)) = (out, &first) {
        let text = serde_json::to_string_pretty(&p.reference)
            .map_err(|e| Exit::failed(format!("cannot serialise the reference: {e}")))?;
        std::fs::write(path, text)
            .map_err(|e| Exit::bad_input(format!("{}: cannot write: {e}", path.display())))?;
    }
    if json {
        print_json(&report)?;
    } else {
        println!(
            "{} from {}: {}/{} solved",
            report.task, report.start, report.solved, report.runs
        );
        println!(
            "  planning time   median {:.1} ms, p90 {:.1} ms (collision world built once in {:.1} ms)",
            report.median_ms, report.p90_ms, report.world_ms
        );
        println!(
            "  path            {:.3} rad in joint space, {} waypoints",
            report.path_length_rad, report.waypoints
        );
        println!(
            "  clearance       {:.2} mm at the least, away from the insertion stretch",
            report.min_clearance_mm
        );
        if let Some(p) = &first {
            println!(
                "  disassembly     {:.1} mm along [{:.3}, {:.3}, {:.3}] ({})",
                p.disassembly.length * 1e3,
                p.disassembly.direction[0],
                p.disassembly.direction[1],
                p.disassembly.direction[2],
                p.disassembly.source
            );
            println!(
                "  reference       T = {} + {} points of {} s",
                p.reference.t_traj, p.reference.t_final, p.reference.dt
            );
            match &p.entry_search {
                Some(e) => println!(
                    "  entry search    {} points from t = {}: a spiral out to {:.2} mm ({:.1} sigma of \
                     {:.2} mm), {} passes {:.2} mm apart from {:.2} mm below the entry; the \
                     entry captures the part within {:.2} mm of the axis",
                    e.points,
                    e.start,
                    e.radius_mm,
                    e.radius_mm / e.sigma_mm,
                    e.sigma_mm,
                    e.passes,
                    e.press_mm,
                    e.press_mm,
                    e.capture_mm
                ),
                None => println!(
                    "  entry search    none (the entry captures the offsets the line leaves there)"
                ),
            }
        }
        if let Some(path) = out {
            println!("  wrote the reference to {}", path.display());
        }
        for (s, e) in &report.failures {
            println!("  seed {s} failed: {e}");
        }
    }
    if report.solved < report.runs {
        return Err(Exit::failed(format!(
            "{} of {} runs found no plan",
            report.runs - report.solved,
            report.runs
        )));
    }
    Ok(())
}
