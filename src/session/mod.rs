//! Sessions on disk: every workbench run, its actions and outcomes, and its artifacts.
//!
//! A store is a directory (by default the platform data directory of `fitbench`, see
//! [`Store::default_dir`]) with one folder per session, named by a time-sortable id
//! (`20261214-031500-ab12`):
//!
//! ```text
//! <id>/manifest.json   format_version, fitbench_version, id, front, task, task_hash, seed,
//!                      started (RFC 3339 UTC), params
//! <id>/log.jsonl       one {"action": ...} record per action with its outcome or error and its
//!                      wall time, then one {"end": ...} record on a clean finish
//! <id>/artifacts/      files the actions produced (saved parameters, plans' references)
//! ```
//!
//! **Crash safety.** Each log line is written, flushed and fsynced before the next action
//! runs; artifacts and the manifest are written to a temporary name, fsynced and renamed into
//! place (then the directory is fsynced), so a reader sees the old or the new file, never half
//! of one. A last line without its newline is a torn write: it is reported as a warning and
//! ignored, and nothing before it is lost. A session without an `end` record is
//! *interrupted*. The manifest's `task` and `task_hash` are those of the latest task loaded,
//! and its `params` those at the latest task load or, once the session has finished, at its
//! end (every change is in the log); `seed` and `started` are as the session was opened,
//! which is what replay needs ([`replay::verify`]).

pub mod replay;
pub mod time;

use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::seed::{Purpose, SeedTree};
use crate::workbench::{Action, Artifact, Outcome, Params, Progress, Workbench, WorkbenchError};

/// The session format this build reads and writes.
pub const FORMAT_VERSION: u32 = 1;

/// Errors of the session store. Each names the file, the line or field, and what to do.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// A file or directory could not be created, written or read.
    #[error("{path}: cannot {doing}: {reason}")]
    Io {
        /// The file or directory.
        path: String,
        /// What was being done (`create`, `write`, `read`).
        doing: String,
        /// The system's message.
        reason: String,
    },
    /// No session with this id in the store.
    #[error("no session `{id}` in {dir}; `fitbench sessions` lists them (or pass --sessions DIR)")]
    NoSuchSession {
        /// The id asked for.
        id: String,
        /// The store directory.
        dir: String,
    },
    /// A string that is not a session id (`20261214-031500-ab12`).
    #[error("`{id}` is not a session id: ids look like 20261214-031500-ab12")]
    BadId {
        /// What was given.
        id: String,
    },
    /// The manifest's format version is not one this build reads.
    #[error(
        "{path}: field `{field}` = {found}: this fitbench reads session format {supported}; use the fitbench version that wrote it ({writer})"
    )]
    UnknownFormat {
        /// The manifest file.
        path: String,
        /// The field (`format_version`).
        field: String,
        /// The value found.
        found: String,
        /// The version this build reads.
        supported: u32,
        /// The `fitbench_version` of the manifest, if readable.
        writer: String,
    },
    /// The manifest is not valid JSON or lacks a field.
    #[error("{path}: {reason}")]
    BadManifest {
        /// The manifest file.
        path: String,
        /// What is wrong (serde's message names the field, line and column).
        reason: String,
    },
    /// A complete line of the log is not a valid record (not a torn last line).
    #[error(
        "{path}: line {line}: {reason}; the lines before it are intact, the file is damaged from this line on"
    )]
    CorruptLog {
        /// The log file.
        path: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// A record could not be serialised (a bug).
    #[error("cannot serialise {what}: {reason}")]
    Serialize {
        /// What.
        what: String,
        /// The serialiser's message.
        reason: String,
    },
}

impl SessionError {
    /// True when the error is the user's input or environment (exit code 2): everything but
    /// serialisation bugs.
    pub fn is_bad_input(&self) -> bool {
        !matches!(self, SessionError::Serialize { .. })
    }
}

fn io_err(path: &Path, doing: &str, e: std::io::Error) -> SessionError {
    SessionError::Io {
        path: path.display().to_string(),
        doing: doing.to_string(),
        reason: e.to_string(),
    }
}

/// The session's manifest (`manifest.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Session format ([`FORMAT_VERSION`]).
    pub format_version: u32,
    /// The fitbench version that wrote it.
    pub fitbench_version: String,
    /// The session id.
    pub id: String,
    /// What opened the session (`run examples/reference.fbs`, `tui`).
    pub front: String,
    /// Name of the task loaded last, if any.
    pub task: Option<String>,
    /// Content hash of that task.
    pub task_hash: Option<String>,
    /// The seed the session's workbench was created with (replay starts from it).
    pub seed: u64,
    /// When the session was opened (RFC 3339 UTC).
    pub started: String,
    /// The parameters at the latest task load, or at the end of a finished session.
    pub params: Params,
}

/// An error as recorded in the log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordedError {
    /// The error's message.
    pub message: String,
    /// Whether it was bad input.
    pub bad_input: bool,
}

/// One action of the log with its outcome or error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActionRecord {
    /// 0-based position in the session.
    pub index: usize,
    /// Script line it came from, if any.
    pub line: Option<usize>,
    /// The action in the command language.
    pub command: String,
    /// The action.
    pub action: Action,
    /// Its outcome, as JSON (kept as written, so replay compares exactly what is on disk).
    pub outcome: Option<serde_json::Value>,
    /// Its error.
    pub error: Option<RecordedError>,
    /// Wall time it took (s); not part of the outcome, so replay never compares it.
    pub wall_s: f64,
}

impl ActionRecord {
    /// The recorded outcome as a typed [`Outcome`] (`Ok(None)` if the action failed).
    pub fn typed_outcome(&self) -> Result<Option<Outcome>, serde_json::Error> {
        self.outcome
            .as_ref()
            .map(|v| serde_json::from_value(v.clone()))
            .transpose()
    }

    /// Whether the outcome is a failed assertion.
    pub fn is_failed_assertion(&self) -> bool {
        self.outcome.as_ref().is_some_and(|o| {
            o.get("kind").and_then(|k| k.as_str()) == Some("assertion")
                && o.get("passed").and_then(|p| p.as_bool()) == Some(false)
        })
    }
}

/// The last record of a cleanly finished session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EndRecord {
    /// Actions recorded.
    pub actions: usize,
    /// Assertions that failed.
    pub assertions_failed: usize,
    /// Actions that ended in an error.
    pub errors: usize,
    /// When it finished (RFC 3339 UTC).
    pub finished: String,
    /// Wall time of the whole session (s).
    pub wall_s: f64,
}

/// A line of `log.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LogRecord {
    /// An action and its result.
    Action(ActionRecord),
    /// The clean end.
    End(EndRecord),
}

/// True for strings shaped like a session id: `YYYYMMDD-HHMMSS-xxxx` (lower-case hex).
pub fn is_session_id(s: &str) -> bool {
    let b = s.as_bytes();
    b.len() == 20
        && b[8] == b'-'
        && b[15] == b'-'
        && b[..8].iter().all(u8::is_ascii_digit)
        && b[9..15].iter().all(u8::is_ascii_digit)
        && b[16..]
            .iter()
            .all(|c| c.is_ascii_digit() || (b'a'..=b'f').contains(c))
}

/// Write `bytes` to `path` atomically: a temporary name in the same directory, fsync,
/// rename, fsync of the directory.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), SessionError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    {
        let mut f = File::create(&tmp).map_err(|e| io_err(&tmp, "create", e))?;
        f.write_all(bytes).map_err(|e| io_err(&tmp, "write", e))?;
        f.sync_all().map_err(|e| io_err(&tmp, "fsync", e))?;
    }
    fs::rename(&tmp, path).map_err(|e| io_err(path, "rename into place", e))?;
    sync_dir(dir)
}

fn sync_dir(dir: &Path) -> Result<(), SessionError> {
    // Directories can be opened read-only and fsynced on Unix; elsewhere this is a no-op.
    #[cfg(unix)]
    {
        let d = File::open(dir).map_err(|e| io_err(dir, "open", e))?;
        d.sync_all().map_err(|e| io_err(dir, "fsync", e))?;
    }
    #[cfg(not(unix))]
    let _ = dir;
    Ok(())
}

fn to_json_pretty<T: Serialize>(v: &T, what: &str) -> Result<Vec<u8>, SessionError> {
    let mut b = serde_json::to_vec_pretty(v).map_err(|e| SessionError::Serialize {
        what: what.into(),
        reason: e.to_string(),
    })?;
    b.push(b'\n');
    Ok(b)
}

/// A directory of sessions.
#[derive(Debug, Clone)]
pub struct Store {
    dir: PathBuf,
}

/// One row of [`Store::list`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionSummary {
    /// Session id.
    pub id: String,
    /// Task loaded last.
    pub task: Option<String>,
    /// When it started (RFC 3339 UTC).
    pub started: String,
    /// Actions recorded.
    pub actions: usize,
    /// True when it has no end record (crashed, killed, or still running).
    pub interrupted: bool,
}

/// What [`Store::list`] found.
#[derive(Debug, Clone, Default)]
pub struct Listing {
    /// Readable sessions, oldest first.
    pub sessions: Vec<SessionSummary>,
    /// Sessions that could not be read, and torn lines, one message each.
    pub warnings: Vec<String>,
}

impl Store {
    /// A store at `dir` (created when the first session is).
    pub fn new(dir: impl Into<PathBuf>) -> Store {
        Store { dir: dir.into() }
    }

    /// The default store: `sessions/` under the platform data directory of fitbench
    /// (e.g. `~/.local/share/fitbench/sessions`); `None` if there is no home directory.
    pub fn default_dir() -> Option<PathBuf> {
        directories::ProjectDirs::from("", "", "fitbench").map(|p| p.data_dir().join("sessions"))
    }

    /// The store's directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The folder of session `id` (checked to be an id, and to exist).
    pub fn session_dir(&self, id: &str) -> Result<PathBuf, SessionError> {
        if !is_session_id(id) {
            return Err(SessionError::BadId { id: id.to_string() });
        }
        let d = self.dir.join(id);
        if d.join("manifest.json").is_file() {
            Ok(d)
        } else {
            Err(SessionError::NoSuchSession {
                id: id.to_string(),
                dir: self.dir.display().to_string(),
            })
        }
    }

    /// Open a new session for a workbench created with `seed`; `front` says what opened it.
    pub fn create(&self, seed: u64, front: &str) -> Result<SessionWriter, SessionError> {
        fs::create_dir_all(&self.dir).map_err(|e| io_err(&self.dir, "create", e))?;
        let now = time::Stamp::now();
        let tree = SeedTree::new(seed);
        let pid = std::process::id() as u64;
        let mut attempt = 0u64;
        let (id, dir) = loop {
            let suffix =
                tree.seed_of(Purpose::Misc, &[0x5E55, pid, now.nanos as u64, attempt]) & 0xFFFF;
            let id = format!("{}-{suffix:04x}", now.id_prefix());
            let dir = self.dir.join(&id);
            match fs::create_dir(&dir) {
                Ok(()) => break (id, dir),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && attempt < 1000 => {
                    attempt += 1;
                }
                Err(e) => return Err(io_err(&dir, "create", e)),
            }
        };
        let artifacts = dir.join("artifacts");
        fs::create_dir(&artifacts).map_err(|e| io_err(&artifacts, "create", e))?;
        let manifest = Manifest {
            format_version: FORMAT_VERSION,
            fitbench_version: env!("CARGO_PKG_VERSION").to_string(),
            id: id.clone(),
            front: front.to_string(),
            task: None,
            task_hash: None,
            seed,
            started: now.rfc3339(),
            params: Workbench::new(seed).params().clone(),
        };
        write_atomic(
            &dir.join("manifest.json"),
            &to_json_pretty(&manifest, "the manifest")?,
        )?;
        let log_path = dir.join("log.jsonl");
        let log = OpenOptions::new()
            .create_new(true)
            .append(true)
            .open(&log_path)
            .map_err(|e| io_err(&log_path, "create", e))?;
        sync_dir(&dir)?;
        sync_dir(&self.dir)?;
        Ok(SessionWriter {
            dir,
            log,
            log_path,
            manifest,
            next_index: 0,
            assertions_failed: 0,
            errors: 0,
            opened: std::time::Instant::now(),
            last_params: None,
        })
    }

    /// Read session `id`.
    pub fn read(&self, id: &str) -> Result<RecordedSession, SessionError> {
        let d = self.session_dir(id)?;
        read_session_dir(&d)
    }

    /// Every session, oldest first; unreadable ones become warnings.
    pub fn list(&self) -> Result<Listing, SessionError> {
        let mut out = Listing::default();
        let rd = match fs::read_dir(&self.dir) {
            Ok(rd) => rd,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(out),
            Err(e) => return Err(io_err(&self.dir, "read", e)),
        };
        let mut ids: Vec<String> = rd
            .flatten()
            .filter_map(|e| e.file_name().into_string().ok())
            .filter(|n| is_session_id(n))
            .collect();
        ids.sort();
        for id in ids {
            match self.read(&id) {
                Ok(s) => {
                    for w in &s.warnings {
                        out.warnings.push(format!("session {id}: {w}"));
                    }
                    out.sessions.push(SessionSummary {
                        interrupted: s.interrupted(),
                        id,
                        task: s.manifest.task,
                        started: s.manifest.started,
                        actions: s.records.len(),
                    });
                }
                Err(e) => out.warnings.push(format!("session {id} skipped: {e}")),
            }
        }
        out.sessions
            .sort_by(|a, b| (&a.started, &a.id).cmp(&(&b.started, &b.id)));
        Ok(out)
    }

    /// Delete session `id` and everything in it.
    pub fn remove(&self, id: &str) -> Result<(), SessionError> {
        let d = self.session_dir(id)?;
        fs::remove_dir_all(&d).map_err(|e| io_err(&d, "remove", e))
    }
}

/// Read a session folder directly (e.g. a reference session under `sessions/`).
pub fn read_session_dir(dir: &Path) -> Result<RecordedSession, SessionError> {
    let mpath = dir.join("manifest.json");
    let mtext = fs::read(&mpath).map_err(|e| io_err(&mpath, "read", e))?;
    let mdisplay = mpath.display().to_string();
    let raw: serde_json::Value =
        serde_json::from_slice(&mtext).map_err(|e| SessionError::BadManifest {
            path: mdisplay.clone(),
            reason: format!("not valid JSON: {e}"),
        })?;
    let writer = raw
        .get("fitbench_version")
        .and_then(|v| v.as_str())
        .unwrap_or("unknown")
        .to_string();
    match raw.get("format_version") {
        Some(v) if v.as_u64() == Some(FORMAT_VERSION as u64) => {}
        Some(v) => {
            return Err(SessionError::UnknownFormat {
                path: mdisplay,
                field: "format_version".into(),
                found: v.to_string(),
                supported: FORMAT_VERSION,
                writer,
            });
        }
        None => {
            return Err(SessionError::UnknownFormat {
                path: mdisplay,
                field: "format_version".into(),
                found: "(missing)".into(),
                supported: FORMAT_VERSION,
                writer,
            });
        }
    }
    let manifest: Manifest =
        serde_json::from_value(raw).map_err(|e| SessionError::BadManifest {
            path: mdisplay,
            reason: e.to_string(),
        })?;
    let lpath = dir.join("log.jsonl");
    let bytes = fs::read(&lpath).map_err(|e| io_err(&lpath, "read", e))?;
    let (records, end, warnings) = parse_log(&lpath.display().to_string(), &bytes)?;
    Ok(RecordedSession {
        id: manifest.id.clone(),
        dir: dir.to_path_buf(),
        manifest,
        records,
        end,
        warnings,
    })
}

type ParsedLog = (Vec<ActionRecord>, Option<EndRecord>, Vec<String>);

/// Parse the bytes of a `log.jsonl`: complete lines must be records; a last line without its
/// newline is torn and ignored with a warning.
pub fn parse_log(path: &str, bytes: &[u8]) -> Result<ParsedLog, SessionError> {
    let mut records = Vec::new();
    let mut end = None;
    let mut warnings = Vec::new();
    let mut rest = bytes;
    let mut n = 0;
    while !rest.is_empty() {
        n += 1;
        let Some(nl) = rest.iter().position(|&b| b == b'\n') else {
            warnings.push(format!(
                "{path}: line {n} is incomplete ({} bytes without a newline: the session stopped while writing it); ignored",
                rest.len()
            ));
            break;
        };
        let line = &rest[..nl];
        rest = &rest[nl + 1..];
        if line.iter().all(u8::is_ascii_whitespace) {
            continue;
        }
        let corrupt = |reason: String| SessionError::CorruptLog {
            path: path.to_string(),
            line: n,
            reason,
        };
        if end.is_some() {
            return Err(corrupt("a record after the end record".into()));
        }
        let rec: LogRecord =
            serde_json::from_slice(line).map_err(|e| corrupt(format!("not a log record: {e}")))?;
        match rec {
            LogRecord::Action(a) => {
                if a.index != records.len() {
                    return Err(corrupt(format!(
                        "action index {} where {} was expected (a line is missing or repeated)",
                        a.index,
                        records.len()
                    )));
                }
                records.push(a);
            }
            LogRecord::End(e) => end = Some(e),
        }
    }
    Ok((records, end, warnings))
}

/// A session as read back from disk.
#[derive(Debug, Clone)]
pub struct RecordedSession {
    /// The id.
    pub id: String,
    /// Its folder.
    pub dir: PathBuf,
    /// The manifest.
    pub manifest: Manifest,
    /// The action records, in order.
    pub records: Vec<ActionRecord>,
    /// The end record, if it finished cleanly.
    pub end: Option<EndRecord>,
    /// Torn lines that were ignored.
    pub warnings: Vec<String>,
}

impl RecordedSession {
    /// True when the session has no end record.
    pub fn interrupted(&self) -> bool {
        self.end.is_none()
    }

    /// Failed assertions recorded.
    pub fn assertions_failed(&self) -> usize {
        self.records
            .iter()
            .filter(|r| r.is_failed_assertion())
            .count()
    }

    /// The recorded outcomes without recomputing anything (what the TUI steps through):
    /// `Ok(outcome)` or the recorded error's message, per action.
    pub fn outcomes(&self) -> Result<Vec<Result<Outcome, String>>, SessionError> {
        let path = self.dir.join("log.jsonl").display().to_string();
        self.records
            .iter()
            .map(|r| match (&r.error, r.typed_outcome()) {
                (Some(e), _) => Ok(Err(e.message.clone())),
                (None, Ok(Some(o))) => Ok(Ok(o)),
                (None, Ok(None)) => Err(SessionError::CorruptLog {
                    path: path.clone(),
                    line: r.index + 1,
                    reason: "an action record with neither outcome nor error".into(),
                }),
                (None, Err(e)) => Err(SessionError::CorruptLog {
                    path: path.clone(),
                    line: r.index + 1,
                    reason: format!("the outcome is not one this build knows: {e}"),
                }),
            })
            .collect()
    }

    /// The path of an artifact of this session.
    pub fn artifact_path(&self, name: &str) -> PathBuf {
        self.dir.join("artifacts").join(name)
    }
}

/// An open session being written. Dropping it without [`SessionWriter::finish`] leaves the
/// session interrupted (as a crash would).
#[derive(Debug)]
pub struct SessionWriter {
    dir: PathBuf,
    log: File,
    log_path: PathBuf,
    manifest: Manifest,
    next_index: usize,
    assertions_failed: usize,
    errors: usize,
    opened: std::time::Instant,
    last_params: Option<Params>,
}

impl SessionWriter {
    /// The session id.
    pub fn id(&self) -> &str {
        &self.manifest.id
    }

    /// The session folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The manifest as last written.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// Failed assertions recorded so far.
    pub fn assertions_failed(&self) -> usize {
        self.assertions_failed
    }

    /// Actions recorded so far.
    pub fn actions(&self) -> usize {
        self.next_index
    }

    /// Append one line to the log, then flush and fsync it.
    pub fn append(&mut self, record: &LogRecord) -> Result<(), SessionError> {
        let mut line = serde_json::to_vec(record).map_err(|e| SessionError::Serialize {
            what: "a log record".into(),
            reason: e.to_string(),
        })?;
        line.push(b'\n');
        self.log
            .write_all(&line)
            .map_err(|e| io_err(&self.log_path, "append to", e))?;
        self.log
            .flush()
            .map_err(|e| io_err(&self.log_path, "flush", e))?;
        self.log
            .sync_data()
            .map_err(|e| io_err(&self.log_path, "fsync", e))
    }

    /// Record an action that ran on `wb` (by any path: blocking or a finished job): write the
    /// artifacts it produced, update the manifest if the task or parameters changed, and append
    /// the log line. `wall_s` is the time it took.
    pub fn record(
        &mut self,
        wb: &mut Workbench,
        line: Option<usize>,
        action: &Action,
        result: &Result<Outcome, WorkbenchError>,
        wall_s: f64,
    ) -> Result<(), SessionError> {
        for Artifact { name, bytes } in wb.take_artifacts() {
            let p = self.dir.join("artifacts").join(&name);
            write_atomic(&p, &bytes)?;
        }
        let st = wb.state();
        let task = st.task.as_ref().map(|t| t.task.spec.name.clone());
        let hash = st.task.as_ref().map(|t| t.content_hash.clone());
        if task != self.manifest.task || hash != self.manifest.task_hash {
            // Parameters alone do not rewrite the manifest (the log has every change, and
            // three fsyncs per `set` would triple its cost); finish() brings them up to date.
            self.update_manifest(task, hash, st.params.clone())?;
        }
        self.last_params = Some(st.params.clone());
        let (outcome, error) = match result {
            Ok(o) => (
                Some(
                    serde_json::to_value(o).map_err(|e| SessionError::Serialize {
                        what: "an outcome".into(),
                        reason: e.to_string(),
                    })?,
                ),
                None,
            ),
            Err(e) => (
                None,
                Some(RecordedError {
                    message: e.to_string(),
                    bad_input: e.is_bad_input(),
                }),
            ),
        };
        let rec = ActionRecord {
            index: self.next_index,
            line,
            command: action.to_string(),
            action: action.clone(),
            outcome,
            error,
            wall_s,
        };
        self.append(&LogRecord::Action(rec))?;
        self.next_index += 1;
        match result {
            Ok(o) if o.is_failed_assertion() => self.assertions_failed += 1,
            Err(_) => self.errors += 1,
            _ => {}
        }
        Ok(())
    }

    /// Run `action` on `wb` on this thread and record it. The outer error is the store's;
    /// the inner result is the action's.
    pub fn apply(
        &mut self,
        wb: &mut Workbench,
        line: Option<usize>,
        action: Action,
        on_progress: &mut dyn FnMut(&Progress),
    ) -> Result<Result<Outcome, WorkbenchError>, SessionError> {
        let t0 = std::time::Instant::now();
        let result = wb.apply_with_progress(action.clone(), on_progress);
        let wall = t0.elapsed().as_secs_f64();
        self.record(wb, line, &action, &result, wall)?;
        Ok(result)
    }

    fn update_manifest(
        &mut self,
        task: Option<String>,
        task_hash: Option<String>,
        params: Params,
    ) -> Result<(), SessionError> {
        let mut m = self.manifest.clone();
        m.task = task;
        m.task_hash = task_hash;
        m.params = params;
        write_atomic(
            &self.dir.join("manifest.json"),
            &to_json_pretty(&m, "the manifest")?,
        )?;
        self.manifest = m;
        Ok(())
    }

    /// Write the end record: the session finished cleanly. The manifest's parameters are
    /// brought up to date first.
    pub fn finish(mut self) -> Result<EndRecord, SessionError> {
        if let Some(p) = self.last_params.take()
            && p != self.manifest.params
        {
            let (t, h) = (self.manifest.task.clone(), self.manifest.task_hash.clone());
            self.update_manifest(t, h, p)?;
        }
        let end = EndRecord {
            actions: self.next_index,
            assertions_failed: self.assertions_failed,
            errors: self.errors,
            finished: time::Stamp::now().rfc3339(),
            wall_s: self.opened.elapsed().as_secs_f64(),
        };
        self.append(&LogRecord::End(end.clone()))?;
        Ok(end)
    }
}
