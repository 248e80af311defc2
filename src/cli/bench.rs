//! `fitbench bench [sim|plan|ilqg|nn|all]`: the speed figures of the hot paths on this machine.

use fitbench::plan::{ReportOptions, plan_report};
use fitbench::seed::SeedTree;
use fitbench::task::LoadedTask;
use serde::Serialize;

use super::print_json;
use crate::Exit;

#[derive(Serialize, Default)]
struct BenchOut {
    #[serde(skip_serializing_if = "Option::is_none")]
    sim: Option<fitbench::sim::bench::SimBenchReport>,
    /// The same rollout with the part pressed against the hole's wall.
    #[serde(skip_serializing_if = "Option::is_none")]
    sim_wall: Option<fitbench::sim::bench::SimBenchReport>,
    #[serde(skip_serializing_if = "Option::is_none")]
    plan: Option<fitbench::plan::PlanReport>,
    #[serde(skip_serializing_if = "Option::is_none")]
    ilqg: Option<fitbench::gps::ilqg::IlqgBenchReport>,
    #[serde(skip_serializing_if = "Option::is_none")]
    nn: Option<fitbench::nn::bench::NnBenchReport>,
}

/// `fitbench bench WHAT [--task T] [--json]`.
pub fn bench(what: &str, task: &str, json: bool, quiet: bool) -> Result<(), Exit> {
    let all = what == "all";
    if !matches!(what, "sim" | "plan" | "ilqg" | "nn" | "all") {
        return Err(Exit::bad_input(format!(
            "bench {what}: unknown; use sim, plan, ilqg, nn or all"
        )));
    }
    let t = LoadedTask::load(task).map_err(Exit::bad_input)?;
    let mut out = BenchOut::default();
    let note = |s: &str| {
        if !quiet && !json {
            eprintln!("{s}");
        }
    };
    if all || what == "sim" {
        use fitbench::sim::bench::{BENCH_REPEATS, Scenario, WALL_FORCE_N};
        note(&format!(
            "sim: a 5 s rollout of a PD controller pushing the part into contact, {BENCH_REPEATS} times (the fastest counts), then the same pressed against the hole's wall ({WALL_FORCE_N} N sideways once it is in) ..."
        ));
        for scenario in [Scenario::Aligned, Scenario::Wall] {
            let r = fitbench::sim::bench::run(&t, scenario).map_err(Exit::bad_input)?;
            if !json {
                print_sim(&r);
            }
            match scenario {
                Scenario::Aligned => out.sim = Some(r),
                Scenario::Wall => out.sim_wall = Some(r),
            }
        }
    }
    if all || what == "plan" {
        note("plan: 20 runs from the hard start ...");
        let opts = ReportOptions {
            start: Some("hard".into()),
            seed: 0,
            repeat: 20,
            ..ReportOptions::default()
        };
        let (r, _) = plan_report(&t, &opts, None).map_err(Exit::bad_input)?;
        if !json {
            println!(
                "plan ({} from {}): {}/{} solved, median {:.1} ms, p90 {:.1} ms",
                r.task, r.start, r.solved, r.runs, r.median_ms, r.p90_ms
            );
        }
        out.plan = Some(r);
    }
    if all || what == "ilqg" {
        note("ilqg: iterations on synthetic samples (dX = 32, dU = 7, T = 100, N = 5) ...");
        let r = fitbench::gps::ilqg::bench_ilqg(SeedTree::new(0), 9).map_err(Exit::failed)?;
        if !json {
            println!(
                "ilqg: fit {:.1} ms, optimise {:.1} ms, iteration {:.1} ms (CPU {}), {} eta rounds, {} EM iterations",
                r.fit_ms,
                r.optimise_ms,
                r.iteration_ms,
                or_dash(r.iteration_cpu_ms, |v| format!("{v:.1} ms")),
                r.rounds,
                r.em_iterations
            );
            println!(
                "ilqg: EM {:.1} ms at {:.1} GFLOP/s, {:.0}% of this machine's f64 matrix-product rate ({:.1} GFLOP/s, same kernels, one thread)",
                r.em_ms,
                r.em_gflops,
                100.0 * r.em_gflops / r.machine_gflops.max(1e-9),
                r.machine_gflops
            );
        }
        out.ilqg = Some(r);
    }
    if all || what == "nn" {
        note("nn: forward passes and training steps of both networks (7 DoF, seeded inputs) ...");
        let r = fitbench::nn::bench::run(SeedTree::new(0), 1).map_err(Exit::failed)?;
        if !json {
            for k in &r.kinds {
                println!(
                    "nn {} ({} parameters): action {:.1} us (policy path; one row through candle {:.0} us, {:.0}x); batch of {} through candle {:.2} ms ({:.1} us/row); training step of {} {:.2} ms (CPU {})",
                    k.kind,
                    k.parameters,
                    k.act_us,
                    k.candle_one_us,
                    k.candle_one_us / k.act_us,
                    r.batch,
                    k.candle_batch_ms,
                    k.candle_batch_row_us,
                    r.train_batch,
                    k.train_step_ms,
                    or_dash(k.train_step_cpu_ms, |v| format!("{v:.2} ms")),
                );
            }
        }
        out.nn = Some(r);
    }
    if json {
        print_json(&out)?;
    }
    Ok(())
}

/// `v` formatted by `f`, or `-` where it is unavailable (CPU time where the platform has none).
fn or_dash(v: Option<f64>, f: impl Fn(f64) -> String) -> String {
    v.map(f).unwrap_or_else(|| "-".into())
}

/// One line of `bench sim`.
fn print_sim(r: &fitbench::sim::bench::SimBenchReport) {
    println!(
        "sim ({}, {}): {:.0} physics steps/s, {:.1}x realtime (wall), {} (CPU); 5 s rollout {:.0} ms (runs: {}); {:.1} contacts per step, in contact {:.0}% of steps; depth {:.1} of {:.1} mm; clone {:.0} us; state hash {:016x}",
        r.task,
        r.scenario.name(),
        r.steps_per_s,
        r.realtime_factor,
        or_dash(r.realtime_factor_cpu, |f| format!("{f:.1}x")),
        r.rollout_ms,
        r.rollout_ms_all
            .iter()
            .map(|m| format!("{m:.0}"))
            .collect::<Vec<_>>()
            .join(", "),
        r.contacts_mean,
        r.contact_fraction * 100.0,
        r.depth_mm.0,
        r.depth_mm.1,
        r.clone_us,
        r.final_state_hash
    );
}
