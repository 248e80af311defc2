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
