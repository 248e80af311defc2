//! `run`, `sessions`, `replay`: the script runner and the session commands.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};

use clap::Subcommand;
use fitbench::session::{self, RecordedSession, Store, replay};
use fitbench::workbench::{Outcome, Progress, Workbench, command};
use serde::Serialize;

use super::print_json;
use crate::{Cli, Exit};

/// `fitbench sessions` subcommands.
#[derive(Subcommand, Debug)]
pub enum SessionsAction {
    /// A readable report of one session (or --json: the whole record).
    Show {
        /// Session id (or the path of a session folder).
        id: String,
        /// One JSON document on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Delete a session and its artifacts.
    Rm {
        /// Session id.
        id: String,
    },
}

/// The store chosen by `--sessions DIR`, else `FITBENCH_SESSIONS`, else the data directory.
pub fn store(cli: &Cli) -> Result<Store, Exit> {
    if let Some(d) = &cli.sessions {
        return Ok(Store::new(d));
    }
    if let Some(d) = std::env::var_os("FITBENCH_SESSIONS").filter(|d| !d.is_empty()) {
        return Ok(Store::new(PathBuf::from(d)));
    }
    Store::default_dir().map(Store::new).ok_or_else(|| {
        Exit::bad_input(
            "no data directory for sessions on this system; pass --sessions DIR or set FITBENCH_SESSIONS",
        )
    })
}

/// A session by id in the store, or by the path of its folder (`sessions/20261214-...`).
fn read(cli: &Cli, id: &str) -> Result<RecordedSession, Exit> {
    let p = Path::new(id);
    let s = if p.join("manifest.json").is_file() {
        session::read_session_dir(p)
    } else {
        store(cli)?.read(id)
    }
    .map_err(Exit::bad_input)?;
    for w in &s.warnings {
        eprintln!("warning: {w}");
    }
    Ok(s)
}

/// Progress on stderr: an updating line on a terminal, plain lines otherwise, nothing if quiet.
struct Reporter {
    quiet: bool,
    tty: bool,
    dirty: bool,
}

impl Reporter {
    fn new(quiet: bool) -> Reporter {
        Reporter {
            quiet,
            tty: std::io::stderr().is_terminal(),
            dirty: false,
        }
    }

    fn line(&mut self, text: &str) {
        if self.quiet {
            return;
        }
        let mut e = std::io::stderr().lock();
        if self.tty {
            let _ = write!(e, "\r\x1b[2K{text}");
            self.dirty = true;
        } else {
            let _ = writeln!(e, "{text}");
        }
        let _ = e.flush();
    }

    fn progress(&mut self, head: &str, p: &Progress) {
        self.line(&format!(
            "{head}  {} {}/{}  {}",
            p.phase, p.done, p.total, p.message
        ));
    }

    /// End an updating line so that what follows starts on its own line.
    fn done(&mut self) {
        if self.dirty {
            eprintln!();
            self.dirty = false;
        }
    }
}

#[derive(Serialize)]
struct RunAction {
    line: usize,
    command: String,
    action: serde_json::Value,
    outcome: Option<serde_json::Value>,
    error: Option<String>,
}

#[derive(Serialize)]
struct RunReport {
    session: String,
    actions: Vec<RunAction>,
    assertions_failed: usize,
}

/// `fitbench run SCRIPT [--json]`.
pub fn run(cli: &Cli, script: &Path, json: bool) -> Result<(), Exit> {
    let text = std::fs::read_to_string(script)
        .map_err(|e| Exit::bad_input(format!("{}: cannot read: {e}", script.display())))?;
    let lines = command::parse_script(&text)
        .map_err(|e| Exit::bad_input(format!("{}: {e}", script.display())))?;
    let store = store(cli)?;
    let mut wb = Workbench::new(0);
    let mut writer = store
        .create(wb.params().seed, &format!("run {}", script.display()))
        .map_err(Exit::bad_input)?;
    let mut rep = Reporter::new(cli.quiet);
    let mut report = RunReport {
        session: writer.id().to_string(),
        actions: Vec::new(),
        assertions_failed: 0,
    };
    let mut failed_lines = Vec::new();
    let mut error: Option<(usize, String)> = None;
    let n = lines.len();
    for (i, l) in lines.into_iter().enumerate() {
        let head = format!("[{}/{n}] line {}: {}", i + 1, l.line, l.text);
        rep.line(&head);
        let result = writer
            .apply(&mut wb, Some(l.line), l.action.clone(), &mut |p| {
                rep.progress(&head, p)
            })
            .map_err(Exit::bad_input)?;
        let action = serde_json::to_value(&l.action).unwrap_or(serde_json::Value::Null);
        match result {
            Ok(o) => {
                if o.is_failed_assertion() {
                    rep.done();
                    failed_lines.push(l.line);
                    eprintln!(
                        "{}: line {}: assertion failed: {}",
                        script.display(),
                        l.line,
                        o.summary()
                    );
                }
                report.actions.push(RunAction {
                    line: l.line,
                    command: l.action.to_string(),
                    action,
                    outcome: serde_json::to_value(&o).ok(),
                    error: None,
                });
            }
            Err(e) => {
                let msg = format!("{}: line {}: {e}", script.display(), l.line);
                report.actions.push(RunAction {
                    line: l.line,
                    command: l.action.to_string(),
                    action,
                    outcome: None,
                    error: Some(e.to_string()),
                });
                error = Some((l.line, msg));
                break;
            }
        }
    }
    rep.done();
    report.assertions_failed = writer.assertions_failed();
    let dir = writer.dir().display().to_string();
    writer.finish().map_err(Exit::bad_input)?;
    if json {
        print_json(&report)?;
    } else {
        println!("session {} ({dir})", report.session);
        for a in &report.actions {
            let what = match (&a.outcome, &a.error) {
                (Some(o), _) => serde_json::from_value::<Outcome>(o.clone())
                    .map(|o| o.summary())
                    .unwrap_or_default(),
                (None, Some(e)) => format!("error: {e}"),
                (None, None) => String::new(),
            };
            println!("line {:>3}  {:<28}  {what}", a.line, a.command);
            if let Some(Ok(Outcome::Help(h))) = a
                .outcome
                .as_ref()
                .map(|o| serde_json::from_value::<Outcome>(o.clone()))
            {
                print!("{}", h.render());
            }
        }
        println!(
            "{} actions, {} assertion{} failed",
            report.actions.len(),
            report.assertions_failed,
            if report.assertions_failed == 1 {
                ""
            } else {
                "s"
            }
        );
    }
    if let Some((_, msg)) = error {
        return Err(Exit::bad_input(msg));
    }
    if !failed_lines.is_empty() {
        let l: Vec<String> = failed_lines.iter().map(|l| l.to_string()).collect();
        return Err(Exit::failed(format!(
            "{}: {} assertion{} failed (line {})",
            script.display(),
            failed_lines.len(),
            if failed_lines.len() == 1 { "" } else { "s" },
            l.join(", ")
        )));
    }
    Ok(())
}

/// `fitbench sessions [--json]`, `sessions show ID`, `sessions rm ID`.
pub fn sessions(cli: &Cli, action: &Option<SessionsAction>, json: bool) -> Result<(), Exit> {
    match action {
        None => {
            let store = store(cli)?;
            let listing = store.list().map_err(Exit::bad_input)?;
            for w in &listing.warnings {
                eprintln!("warning: {w}");
            }
            if json {
                #[derive(Serialize)]
                struct Out {
                    sessions: Vec<session::SessionSummary>,
                }
                print_json(&Out {
                    sessions: listing.sessions,
                })
            } else {
                println!("sessions in {}", store.dir().display());
                println!(
                    "{:<20}  {:<12}  {:<27}  {:>7}  STATE",
                    "ID", "TASK", "STARTED", "ACTIONS"
                );
                for s in &listing.sessions {
                    println!(
                        "{:<20}  {:<12}  {:<27}  {:>7}  {}",
                        s.id,
                        s.task.as_deref().unwrap_or("-"),
                        s.started,
                        s.actions,
                        if s.interrupted {
                            "interrupted"
                        } else {
                            "finished"
                        }
                    );
                }
                Ok(())
            }
        }
        Some(SessionsAction::Show { id, json: j }) => {
            let s = read(cli, id)?;
            if *j || json {
                print_json(&recorded_json(&s))
            } else {
                print!("{}", report(&s));
                Ok(())
            }
        }
        Some(SessionsAction::Rm { id }) => {
            store(cli)?.remove(id).map_err(Exit::bad_input)?;
            println!("removed session {id}");
            Ok(())
        }
    }
}

fn recorded_json(s: &RecordedSession) -> serde_json::Value {
    serde_json::json!({
        "session": s.id,
        "manifest": s.manifest,
        "actions": s.records,
        "end": s.end,
        "interrupted": s.interrupted(),
        "warnings": s.warnings,
    })
}

/// A readable report of a recorded session.
fn report(s: &RecordedSession) -> String {
    let m = &s.manifest;
    let mut out = String::new();
    out += &format!("session {}  ({})\n", s.id, s.dir.display());
    out += &format!(
        "  opened {} by `{}` with fitbench {}, seed {}\n",
        m.started, m.front, m.fitbench_version, m.seed
    );
    out += &format!(
        "  task {} (hash {})\n",
        m.task.as_deref().unwrap_or("-"),
        m.task_hash.as_deref().unwrap_or("-")
    );
    for r in &s.records {
        let what = match (&r.error, r.typed_outcome()) {
            (Some(e), _) => format!("error: {}", e.message),
            (None, Ok(Some(o))) => o.summary(),
            (None, Ok(None)) => "(no outcome)".into(),
            (None, Err(e)) => format!("(outcome this build cannot read: {e})"),
        };
        let line = r.line.map(|l| format!("line {l}")).unwrap_or_default();
        out += &format!(
            "  {:>3}  {:<9} {:<28} {:>8.3} s  {what}\n",
            r.index, line, r.command, r.wall_s
        );
    }
    match &s.end {
        Some(e) => {
            out += &format!(
                "  finished {}: {} actions, {} assertions failed, {} errors, {:.3} s\n",
                e.finished, e.actions, e.assertions_failed, e.errors, e.wall_s
            )
        }
        None => {
            out +=
                "  interrupted: no end record (the run crashed, was killed, or is still running)\n"
        }
    }
    out
}

/// `fitbench replay ID [--verify] [--json]`.
pub fn replay(cli: &Cli, id: &str, verify: bool, json: bool) -> Result<(), Exit> {
    let s = read(cli, id)?;
    if !verify {
        if json {
            return print_json(&recorded_json(&s));
        }
        print!("{}", report(&s));
        return Ok(());
    }
    let mut rep = Reporter::new(cli.quiet);
    let n = s.records.len();
    let r = replay::verify(&s, &mut |i, rec| {
        rep.line(&format!("[{}/{n}] replaying {}", i + 1, rec.command))
    });
    rep.done();
    if json {
        print_json(&r)?;
    } else if r.mismatches.is_empty() {
        println!(
            "session {}: {} actions replayed, 0 mismatches (every outcome identical, bit for bit)",
            r.session, r.actions
        );
    } else {
        println!(
            "session {}: {} actions replayed, {} mismatch{}",
            r.session,
            r.actions,
            r.mismatches.len(),
            if r.mismatches.len() == 1 { "" } else { "es" }
        );
    }
    if let Some(m) = r.mismatches.first() {
        let line = m.line.map(|l| format!(", line {l}")).unwrap_or_default();
        return Err(Exit::failed(format!(
            "first difference at action {}{line} (`{}`), field {}: recorded {}, recomputed {}",
            m.index, m.command, m.path, m.recorded, m.recomputed
        )));
    }
    Ok(())
}

/// What [`run_actions`] returns: the session id, the outcomes with their wall-clock times (s)
/// and the whole run's wall-clock time (s).
type RunOutcomes = (String, Vec<(Outcome, f64)>, f64);

/// Run `actions` as one recorded session (named `what` in the manifest), with progress on
/// stderr: the session id, the outcomes in order (each with its wall-clock time, s) and the
/// whole run's wall-clock time (s). A failing action stops the run with its error (exit 2 for
/// bad input, 1 otherwise).
fn run_actions(
    cli: &Cli,
    what: &str,
    actions: Vec<fitbench::workbench::Action>,
) -> Result<RunOutcomes, Exit> {
    let start = std::time::Instant::now();
    let store = store(cli)?;
    let mut wb = Workbench::new(0);
    let mut writer = store
        .create(wb.params().seed, what)
        .map_err(Exit::bad_input)?;
    let id = writer.id().to_string();
    let mut rep = Reporter::new(cli.quiet);
    let mut out = Vec::new();
    for a in actions {
        let head = a.to_string();
        rep.line(&head);
        let t0 = std::time::Instant::now();
        let r = writer
            .apply(&mut wb, None, a, &mut |p| rep.progress(&head, p))
            .map_err(Exit::bad_input)?;
        let wall = t0.elapsed().as_secs_f64();
        match r {
            Ok(o) => out.push((o, wall)),
            Err(e) => {
                rep.done();
                let bad = e.is_bad_input();
                let _ = writer.finish();
                // A stage error names its action already.
                let e = e.to_string();
                let msg = if e.starts_with(&head) {
                    format!("{e} (session {id})")
                } else {
                    format!("{head}: {e} (session {id})")
                };
                return Err(if bad {
                    Exit::bad_input(msg)
                } else {
                    Exit::failed(msg)
                });
            }
        }
    }
    rep.done();
    writer.finish().map_err(Exit::bad_input)?;
    Ok((id, out, start.elapsed().as_secs_f64()))
}

#[derive(Serialize)]
struct TrainIterOut {
    cost: f64,
    kl: f64,
    eta: f64,
    step_mult: f64,
    final_distance_mm: f64,
    depth_mm: f64,
    success: bool,
    rollouts: u64,
    samples_successes: u64,
}

#[derive(Serialize)]
struct TrainOut {
    session: String,
    task: String,
    start: String,
    method: String,
    seed: u64,
    success: bool,
    final_distance_mm: f64,
    depth_mm: f64,
    rollouts: u64,
    rollouts_to_success: Option<u64>,
    #[serde(flatten)]
    kept: fitbench::gps::Kept,
    /// Why the policy search gave out before a success, if it did.
    #[serde(skip_serializing_if = "Option::is_none")]
    stopped: Option<String>,
    iterations: Vec<TrainIterOut>,
    wall_s: f64,
}

/// `fitbench train TASK [--start S] [--method M] [--seed N] [--iterations N] [--json]`: a
/// session of `task`, `start`, `set seed`, `plan`, `train`; exit 1 when it did not succeed.
pub fn train(
    cli: &Cli,
    task: &str,
    start: Option<&str>,
    method: Option<&str>,
    seed: u64,
    (iterations, repeats, perturb): (Option<u64>, Option<u64>, Option<f64>),
    json: bool,
) -> Result<(), Exit> {
    use fitbench::workbench::{Action, ParamValue};
    let method = match method {
        None => None,
        Some(m) => Some(fitbench::experiment::Method::parse(m).ok_or_else(|| {
            Exit::bad_input(format!(
                "--method {m}: unknown method (methods: {})",
                fitbench::experiment::Method::NAMES.join(", ")
            ))
        })?),
    };
    if let Some(n) = iterations
        && !(1..=1000).contains(&n)
    {
        return Err(Exit::bad_input(format!("--iterations {n}: give 1 to 1000")));
    }
    let start = start.unwrap_or("easy").to_string();
    let mut actions = vec![
        Action::LoadTask {
            task: task.to_string(),
        },
        Action::SetStart {
            start: start.clone(),
        },
        Action::SetParam {
            name: "seed".into(),
            value: ParamValue::Integer(seed),
        },
    ];
    actions.extend(repeat_params(repeats, perturb));
    actions.extend([Action::Plan, Action::train(method, iterations)]);
    let (session, outs, wall_s) = run_actions(cli, &format!("train {task}"), actions)?;
    let Some((Outcome::Trained(t), _)) = outs.last() else {
        return Err(Exit::failed("train: no training outcome"));
    };
    let task_name = match outs.first() {
        Some((Outcome::TaskLoaded(l), _)) => l.name.clone(),
        _ => task.to_string(),
    };
    let out = TrainOut {
        session,
        task: task_name,
        start,
        method: t.method.clone(),
        seed,
        success: t.success,
        final_distance_mm: t.final_distance_mm,
        depth_mm: t.depth_mm,
        rollouts: t.rollouts,
        rollouts_to_success: t.rollouts_to_success,
        kept: t.kept.clone(),
        stopped: t.stopped.clone(),
        iterations: t
            .iterations
            .iter()
            .map(|i| TrainIterOut {
                cost: i.cost,
                kl: i.kl,
                eta: i.eta,
                step_mult: i.step_mult,
                final_distance_mm: i.final_distance_mm,
                depth_mm: i.depth_mm,
                success: i.success,
                rollouts: i.rollouts,
                samples_successes: i.samples_successes,
            })
            .collect(),
        wall_s,
    };
    if json {
        print_json(&out)?;
    } else {
        println!(
            "{} from {}, {} (seed {}), session {}",
            out.task, out.start, out.method, seed, out.session
        );
        if !out.iterations.is_empty() {
            println!(
                "{:>4} {:>10} {:>8} {:>9} {:>6} {:>9} {:>8} {:>8} {:>7}",
                "it", "cost", "kl", "eta", "mult", "final mm", "depth", "rollouts", "samples"
            );
        }
        for (k, i) in out.iterations.iter().enumerate() {
            println!(
                "{k:>4} {:>10.3} {:>8.2} {:>9.4} {:>6.2} {:>9.2} {:>8.2} {:>8} {:>7}{}",
                i.cost,
                i.kl,
                i.eta,
                i.step_mult,
                i.final_distance_mm,
                i.depth_mm,
                i.rollouts,
                format!("{} in", i.samples_successes),
                if i.success { "  success" } else { "" }
            );
        }
        if let Some(why) = &out.stopped {
            println!(
                "the policy search gave out at {why}: the training failed at its last controller"
            );
        }
        if let Some(p) = &out.kept.polish {
            println!(
                "polished: {} iterations after the first success; kept the controller after \
                 iteration {} ({} of its {} rehearsals on a perturbed cell in)",
                p.iterations,
                p.kept_iterations.saturating_sub(1),
                p.rehearsal_successes,
                p.rehearsals
            );
        }
        println!(
            "{}: final distance {:.2} mm, depth {:.2} mm, {} rollouts, {:.1} s",
            if out.success { "SUCCESS" } else { "NO SUCCESS" },
            out.final_distance_mm,
            out.depth_mm,
            out.rollouts,
            out.wall_s
        );
        if out.kept.repeats > 0 {
            println!(
                "executed again on a perturbed cell: {}/{} succeeded",
                out.kept.repeat_successes, out.kept.repeats
            );
        }
    }
    if out.success {
        Ok(())
    } else {
        Err(Exit::failed(format!(
            "{} from {} with {}: no success after {} rollouts (final distance {:.2} mm)",
            out.task, out.start, out.method, out.rollouts, out.final_distance_mm
        )))
    }
}

/// The `set repeats` and `set perturb` actions of `--repeats` and `--perturb`, when given.
fn repeat_params(repeats: Option<u64>, perturb: Option<f64>) -> Vec<fitbench::workbench::Action> {
    use fitbench::workbench::{Action, ParamValue};
    let mut out = Vec::new();
    if let Some(n) = repeats {
        out.push(Action::SetParam {
            name: "repeats".into(),
            value: ParamValue::Integer(n),
        });
    }
    if let Some(p) = perturb {
        out.push(Action::SetParam {
            name: "perturb".into(),
            value: ParamValue::Real(p),
        });
    }
    out
}

#[derive(Serialize)]
struct FixedStartsOut<'a> {
    session: String,
    seed: u64,
    cells: Vec<CellOut<'a>>,
    wall_s: f64,
}

#[derive(Serialize)]
struct CellOut<'a> {
    task: &'a str,
    start: &'a str,
    method: &'a str,
    successes: u64,
    trials: u64,
    median_rollouts: Option<f64>,
    median_polished_rollouts: Option<f64>,
    repeats: u64,
    repeat_successes: u64,
    trial_results: &'a [fitbench::experiment::TrialResult],
}

/// `fitbench experiment fixed-starts [--tasks a,b] [--methods m,n] [--trials N]
/// [--iterations N] [--seed N] [--shard I/N --out DIR] [--json]`: the paper's Tables I and
/// II, as one session; with a shard, its share of the trials, also written into DIR.
pub fn fixed_starts(
    cli: &Cli,
    (tasks, methods): (&str, &str),
    (trials, iterations): (u64, u64),
    seed: u64,
    (repeats, perturb): (Option<u64>, Option<f64>),
    shard: Option<(fitbench::experiment::Shard, &std::path::Path)>,
    json: bool,
) -> Result<(), Exit> {
    use fitbench::workbench::{Action, FixedStartsJob, ParamValue};
    let methods = fitbench::experiment::Method::parse_list(methods)
        .map_err(|e| Exit::bad_input(format!("--methods: {e}")))?;
    let tasks: Vec<String> = tasks
        .split(',')
        .map(str::trim)
        .filter(|t| !t.is_empty())
        .map(String::from)
        .collect();
    if tasks.is_empty() || methods.is_empty() {
        return Err(Exit::bad_input(
            "--tasks and --methods need at least one name each",
        ));
    }
    for (what, n) in [("--trials", trials), ("--iterations", iterations)] {
        if !(1..=1000).contains(&n) {
            return Err(Exit::bad_input(format!("{what} {n}: give 1 to 1000")));
        }
    }
    let mut actions = vec![Action::SetParam {
        name: "seed".into(),
        value: ParamValue::Integer(seed),
    }];
    actions.extend(repeat_params(repeats, perturb));
    let run = |shard| {
        Action::FixedStarts(FixedStartsJob {
            tasks: tasks.clone(),
            methods: methods.clone(),
            trials,
            iterations,
            shard,
        })
    };
    // What every shard of one run shares: the actions as the unsharded run has them.
    let settings: Vec<String> = actions
        .iter()
        .chain(std::iter::once(&run(None)))
        .map(|a| a.to_string())
        .collect();
    actions.push(run(shard.map(|(s, _)| s)));
    let (session, outs, wall_s) = run_actions(cli, "experiment fixed-starts", actions)?;
    let Some((Outcome::FixedStarts(r), _)) = outs.last() else {
        return Err(Exit::failed("experiment: no report"));
    };
    let run = RunInfo::new(&session, seed, wall_s);
    if let Some((s, dir)) = shard {
        write_shard(
            cli,
            &tasks,
            settings.into_iter().map(serde_json::Value::from).collect(),
            (s, dir),
            &run,
            fitbench::experiment::shard::ShardWork::FixedStarts {
                trials,
                report: r.clone(),
            },
        )?;
    }
    print_fixed_starts(r, &run, json)
}

/// The content hash of each of `tasks` (built-in names or task files), by name.
fn task_hashes(tasks: &[String]) -> Result<serde_json::Map<String, serde_json::Value>, Exit> {
    let mut hashes = serde_json::Map::new();
    for t in tasks {
        let h = fitbench::task::LoadedTask::load(t)
            .and_then(|l| l.content_hash())
            .map_err(|e| Exit::bad_input(format!("{t}: {e}")))?;
        hashes.insert(t.clone(), h.into());
    }
    Ok(hashes)
}

/// The session(s) a report comes from, its root seed and its wall-clock time (s): what a
/// printed report names besides its results.
#[derive(Clone, Copy)]
struct RunInfo<'a> {
    session: &'a str,
    seed: u64,
    wall_s: f64,
}

impl<'a> RunInfo<'a> {
    fn new(session: &'a str, seed: u64, wall_s: f64) -> RunInfo<'a> {
        RunInfo {
            session,
            seed,
            wall_s,
        }
    }

    /// The line that ends a report printed as text.
    fn line(&self) -> String {
        format!(
            "session {}, seed {}, {:.0} s",
            self.session, self.seed, self.wall_s
        )
    }
}

/// Write shard `s` of a run into `dir`: its `work`, with the settings every shard of the run
/// shares (`actions`, the fitbench version, the tasks' content hashes), and say so on stderr.
fn write_shard(
    cli: &Cli,
    tasks: &[String],
    actions: Vec<serde_json::Value>,
    (s, dir): (fitbench::experiment::Shard, &std::path::Path),
    run: &RunInfo<'_>,
    work: fitbench::experiment::shard::ShardWork,
) -> Result<std::path::PathBuf, Exit> {
    use fitbench::experiment::shard::{SHARD_FORMAT, ShardError, ShardFile};
    let hashes = task_hashes(tasks)?;
    let settings = [
        ("fitbench", env!("CARGO_PKG_VERSION").into()),
        ("actions", actions.into()),
        ("task_hashes", hashes.into()),
    ]
    .into_iter()
    .map(|(k, v): (&str, serde_json::Value)| (k.to_string(), v))
    .collect();
    let file = ShardFile {
        format: SHARD_FORMAT.into(),
        shard: s,
        settings,
        seed: run.seed,
        session: run.session.to_string(),
        wall_s: run.wall_s,
        work,
    };
    let path = file.write(dir).map_err(|e| match e {
        ShardError::BadInput(m) => Exit::bad_input(m),
        ShardError::Io(m) => Exit::failed(m),
    })?;
    if !cli.quiet {
        eprintln!(
            "shard {s}: wrote {}; once every shard is there, `fitbench merge {}`",
            path.display(),
            dir.display()
        );
    }
    Ok(path)
}

/// Tables I and II of `r` on stdout as `experiment fixed-starts` prints them: JSON, or the
/// tables and a line naming the session(s), the seed and the wall-clock time.
fn print_fixed_starts(
    r: &fitbench::experiment::FixedStartsReport,
    run: &RunInfo<'_>,
    json: bool,
) -> Result<(), Exit> {
    if json {
        print_json(&FixedStartsOut {
            session: run.session.to_string(),
            seed: run.seed,
            cells: r
                .cells
                .iter()
                .map(|c| CellOut {
                    task: &c.task,
                    start: &c.start,
                    method: c.method.name(),
                    successes: c.successes,
                    trials: c.trials,
                    median_rollouts: c.median_rollouts,
                    median_polished_rollouts: c.median_polished_rollouts,
                    repeats: c.repeats,
                    repeat_successes: c.repeat_successes,
                    trial_results: &c.results,
                })
                .collect(),
            wall_s: run.wall_s,
        })?;
    } else {
        print!("{}", fitbench::experiment::render_tables(r));
        println!("{}", run.line());
    }
    Ok(())
}

/// `fitbench merge DIR [--json]`: the report of the shards in DIR, as the unsharded command
/// prints it; exit 2 when a shard is missing, doubled or from another run.
pub fn merge(cli: &Cli, dir: &std::path::Path, json: bool) -> Result<(), Exit> {
    use fitbench::experiment::shard::{ShardError, ShardFile, merge_fixed_starts};
    let err = |e: ShardError| match e {
        ShardError::BadInput(m) => Exit::bad_input(m),
        ShardError::Io(m) => Exit::failed(m),
    };
    let files = ShardFile::read_dir(dir).map_err(err)?;
    if files.first().map(|(_, f)| f.work.experiment()) == Some("generalize") {
        return merge_generalize(cli, dir, &files, json);
    }
    let m = merge_fixed_starts(dir, &files).map_err(err)?;
    let sessions = m.sessions.join(",");
    print_fixed_starts(&m.report, &RunInfo::new(&sessions, m.seed, m.wall_s), json)
}

/// The merge of a generalization run's shards `files` (in `dir`): the run's actions as its
/// shards recorded them, the run cloning from the shards' teachers, as a session of its own.
fn merge_generalize(
    cli: &Cli,
    dir: &std::path::Path,
    files: &[(std::path::PathBuf, fitbench::experiment::shard::ShardFile)],
    json: bool,
) -> Result<(), Exit> {
    use fitbench::workbench::Action;
    let m = fitbench::experiment::shard::merge_generalize(dir, files)
        .map_err(|e| Exit::bad_input(e.to_string()))?;
    let shard_file = &files[0].0;
    let recorded: Vec<Action> = m
        .settings
        .get("actions")
        .cloned()
        .and_then(|v| serde_json::from_value(v).ok())
        .ok_or_else(|| {
            Exit::bad_input(format!(
                "{}: its settings hold no actions this fitbench reads; run the shards again",
                shard_file.display()
            ))
        })?;
    let recorded_hashes = m.settings.get("task_hashes").and_then(|v| v.as_object());
    for (task, hash) in recorded_hashes.into_iter().flatten() {
        let now = task_hashes(std::slice::from_ref(task))?;
        if now.get(task) != Some(hash) {
            return Err(Exit::bad_input(format!(
                "{task}: its content hash is {} now, the shards in {} were run with {hash}; \
                 merge with the task file they ran",
                now.get(task).cloned().unwrap_or_default(),
                dir.display()
            )));
        }
    }
    let mut actions = recorded;
    match actions.last_mut() {
        Some(Action::Generalize(job)) => {
            job.teachers = Some(dir.display().to_string());
        }
        _ => {
            return Err(Exit::bad_input(format!(
                "{}: its actions do not end in a generalization; run the shards again",
                shard_file.display()
            )));
        }
    }
    let (session, outs, merge_s) = run_actions(cli, "merge generalize", actions)?;
    let wall_s = m.wall_s + merge_s;
    let Some((Outcome::Generalized(r), _)) = outs.last() else {
        return Err(Exit::failed("merge: no report"));
    };
    print_generalize(r, &RunInfo::new(&session, m.seed, wall_s), json)
}

/// `fitbench experiment generalize [--task u_shape] [--train 10] [--test 20] [--policy
/// attention|mlp|both] [--seed N] [--iterations N] [--pretrain N] [--pretrain-goals
/// free|task|moved] [--dagger N] [--gps-rounds N] [--gps-weight W] [--noise none|task]
/// [--shard I/N --out DIR] [--json]`: the paper's Table III, as one session; with a shard,
/// its share of the teachers, written into DIR.
pub fn generalize(cli: &Cli, args: &crate::GeneralizeArgs) -> Result<(), Exit> {
    use fitbench::workbench::{Action, ParamValue};
    let seed = super::root_seed(args.seed.seed, args.seed.reporting)?;
    let (task, train, test, policy) = (&args.task, args.train, args.test, args.policy.as_str());
    let (iterations, pretrain, gps_rounds) = (args.iterations, args.pretrain, args.gps_rounds);
    let (json, exact_poses) = (args.json, args.noise == "none");
    let shard = args.shard.shard.zip(args.shard.out.as_deref());
    // A named protocol's settings (clap refuses them given beside it).
    let (dagger, pretrain_goals) = match args.protocol.as_deref() {
        Some("paper") => (Some(0), Some("free")),
        Some("fitbench") => (
            Some(fitbench::experiment::generalize::DEFAULT_DAGGER as u64),
            Some("moved"),
        ),
        _ => (args.dagger, args.pretrain_goals.as_deref()),
    };
    if fitbench::experiment::generalize::parse_policies(policy).is_none() {
        return Err(Exit::bad_input(format!(
            "--policy {policy}: attention, mlp or both"
        )));
    }
    if !(1..=1000).contains(&train) || test > 1000 {
        return Err(Exit::bad_input(format!(
            "--train {train} --test {test}: give 1 to 1000 training and 0 to 1000 test placements"
        )));
    }
    if let Some(n) = iterations
        && !(1..=1000).contains(&n)
    {
        return Err(Exit::bad_input(format!("--iterations {n}: give 1 to 1000")));
    }
    let mut actions = vec![
        Action::LoadTask {
            task: task.to_string(),
        },
        Action::SetParam {
            name: "seed".into(),
            value: ParamValue::Integer(seed),
        },
    ];
    // The flags given, as parameters; `pretrain`, `dagger`, `gps_rounds` and `gps_weight` are
    // range-checked by the parameters themselves (a bad value is exit 2 naming the parameter
    // and its range).
    let given = [
        ("max_iterations", iterations.map(ParamValue::Integer)),
        ("pretrain", pretrain.map(ParamValue::Integer)),
        ("dagger", dagger.map(ParamValue::Integer)),
        (
            "gps_rounds",
            (gps_rounds > 0).then_some(ParamValue::Integer(gps_rounds)),
        ),
        ("gps_weight", args.gps_weight.map(ParamValue::Real)),
        (
            "pretrain_goals",
            pretrain_goals.map(|g| ParamValue::Choice(g.to_string())),
        ),
    ];
    for (name, value) in given {
        if let Some(value) = value {
            actions.push(Action::SetParam {
                name: name.into(),
                value,
            });
        }
    }
    // `--noise none` (the default): the poses known exactly (the four estimation-noise
    // parameters at 0, recorded in the session like any `set`).
    if exact_poses {
        for name in [
            "fixed_pos_mm",
            "fixed_rot_deg",
            "grasp_pos_mm",
            "grasp_rot_deg",
        ] {
            actions.push(Action::SetParam {
                name: name.into(),
                value: ParamValue::Real(0.0),
            });
        }
    }
    actions.push(Action::generalize(train, test, policy.to_string()));
    // What every shard of one run shares: the actions as the unsharded run has them.
    let settings: Vec<serde_json::Value> = actions
        .iter()
        .map(|a| serde_json::to_value(a).unwrap_or_default())
        .collect();
    if let (Some((s, _)), Some(Action::Generalize(job))) = (shard, actions.last_mut()) {
        job.shard = Some(s);
    }
    let (session, outs, wall_s) =
        run_actions(cli, &format!("experiment generalize {task}"), actions)?;
    let Some((Outcome::Generalized(r), _)) = outs.last() else {
        return Err(Exit::failed("experiment generalize: no report"));
    };
    let run = RunInfo::new(&session, seed, wall_s);
    if let Some((s, dir)) = shard {
        write_shard(
            cli,
            &[task.to_string()],
            settings,
            (s, dir),
            &run,
            fitbench::experiment::shard::ShardWork::Generalize {
                units: r.shard.as_ref().map_or(0, |p| p.of),
                teachers: r.shard_teachers.clone(),
            },
        )?;
        return print_generalize_shard(r, &run, json);
    }
    print_generalize(r, &run, json)
}

/// What a generalization shard `r` trained, on stdout: JSON, or a line.
fn print_generalize_shard(
    r: &fitbench::experiment::generalize::GeneralizeReport,
    run: &RunInfo<'_>,
    json: bool,
) -> Result<(), Exit> {
    let Some(part) = &r.shard else {
        return Err(Exit::failed(
            "experiment generalize: the shard's run reports no shard",
        ));
    };
    if json {
        return print_json(&serde_json::json!({
            "task": r.task,
            "session": run.session,
            "seed": run.seed,
            "shard": part.shard.to_string(),
            "units": part.units,
            "of": part.of,
            "teacher": r.teacher,
            "teacher_rollouts": r.teacher_rollouts,
            "pretrain_teacher": r.pretrain_teacher,
            "wall_s": run.wall_s,
        }));
    }
    println!(
        "shard {}: {} of the run's {} teachers: training {}/{} succeeded, auxiliary {}/{}",
        part.shard,
        part.units.len(),
        part.of,
        r.teacher.successes,
        r.teacher.total,
        r.pretrain_teacher.successes,
        r.pretrain_teacher.total
    );
    println!("{}", run.line());
    Ok(())
}

/// The report `r` on stdout as `experiment generalize` prints it: JSON (the report's
/// document(s) plus fields that are not compared between runs), or the table and a line
/// naming the session, the seed and the wall-clock time.
fn print_generalize(
    r: &fitbench::experiment::generalize::GeneralizeReport,
    run: &RunInfo<'_>,
    json: bool,
) -> Result<(), Exit> {
    if json {
        // The report's document(s), plus fields that are not compared between runs.
        let mut doc = if r.results.len() == 1 {
            serde_json::to_value(&r.results[0])
        } else {
            serde_json::to_value(serde_json::json!({ "results": r.results }))
        }
        .map_err(|e| Exit::failed(format!("cannot serialise output: {e}")))?;
        if let Some(m) = doc.as_object_mut() {
            m.insert("task".into(), r.task.clone().into());
            m.insert("session".into(), run.session.into());
            m.insert("seed".into(), run.seed.into());
            m.insert("rejected".into(), r.rejected.into());
            m.insert("protocol".into(), r.protocol.name().into());
            m.insert("warm_teachers".into(), r.warm_teachers.into());
            if let Some(mp_pd) = &r.mp_pd {
                m.insert(
                    "mp_pd".into(),
                    serde_json::to_value(mp_pd).unwrap_or_default(),
                );
            }
            m.insert(
                "noise".into(),
                serde_json::to_value(&r.noise).unwrap_or_default(),
            );
            for (name, c) in [
                ("teacher", r.teacher),
                ("teacher_rollouts", r.teacher_rollouts),
                ("pretrain_teacher", r.pretrain_teacher),
            ] {
                m.insert(
                    name.into(),
                    serde_json::json!({"successes": c.successes, "total": c.total}),
                );
            }
            m.insert(
                "timings".into(),
                serde_json::to_value(r.timings).unwrap_or_default(),
            );
            m.insert("wall_s".into(), run.wall_s.into());
        }
        print_json(&doc)?;
    } else {
        print!("{}", fitbench::experiment::generalize::render_table(r));
        println!("{}", run.line());
    }
    Ok(())
}
