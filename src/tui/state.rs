//! The TUI's own state (tab, mode, prompt, camera, selections) and the pure key handler:
//! [`on_key`] turns a key into [`UiCommand`]s without touching a terminal or the workbench,
//! so every key sequence can be tested.

use crossterm::event::{Event, KeyCode, KeyEvent, KeyEventKind, KeyModifiers};
use nalgebra::Point3;
use tui_input::Input;
use tui_input::backend::crossterm::EventHandler;

use super::data::GeneralizeSetup;
use super::view3d::Camera;
use crate::workbench::{Action, PARAMS, ParamInfo, ParamKind, ParamValue, Params, command};

/// The screens, in tab order (number keys 1 to 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tab {
    /// The task: parts, fit, robot, wireframe.
    Task,
    /// The geometric plan.
    Plan,
    /// Policy search (iLQG).
    Train,
    /// Generalization to new placements.
    Generalize,
    /// Stored sessions and replay.
    Sessions,
}

impl Tab {
    /// Every tab in order.
    pub const ALL: [Tab; 5] = [
        Tab::Task,
        Tab::Plan,
        Tab::Train,
        Tab::Generalize,
        Tab::Sessions,
    ];

    /// The tab's title.
    pub fn title(self) -> &'static str {
        match self {
            Tab::Task => "Task",
            Tab::Plan => "Plan",
            Tab::Train => "Train",
            Tab::Generalize => "Generalize",
            Tab::Sessions => "Sessions",
        }
    }

    /// Position in [`Tab::ALL`].
    pub fn index(self) -> usize {
        Tab::ALL.iter().position(|t| *t == self).unwrap_or(0)
    }
}

/// What keys currently mean.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Screen keys.
    Normal,
    /// Typing a `:` command.
    Command,
    /// The `?` help overlay is open.
    Help,
    /// The message log overlay (`m`, `:messages`) is open.
    Messages,
    /// `q` was pressed while a job runs: `y` quits (cancelling it), anything else stays.
    ConfirmQuit,
    /// Typing a value for the selected parameter of the Train screen's editor.
    EditParam,
    /// Typing a value for the selected row of the Generalize screen's editor.
    EditSetup,
}

/// A line for the message bar.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Message {
    /// The text.
    pub text: String,
    /// Shown as an error.
    pub error: bool,
}

/// What a key asks the application to do.
#[derive(Debug, Clone, PartialEq)]
pub enum UiCommand {
    /// Run an action through the workbench (as a job; recorded in the session).
    Apply(Action),
    /// Cancel the running job.
    CancelJob,
    /// Leave (cancelling a running job).
    Quit,
    /// Open stored session number `index` of the listing for stepping through.
    OpenSession(usize),
    /// Re-verify stored session number `index` (as `replay --verify`), as a job.
    VerifySession(usize),
    /// Read the session listing again.
    RefreshSessions,
    /// Say which actions wait behind the running job.
    ShowQueue,
    /// Drop the actions waiting behind the running job.
    ClearQueue,
}

/// The TUI's state apart from the workbench. The application keeps the fields that mirror
/// the workbench (`job_running`, `starts`, `start`, `session_count`, ...) up to date.
#[derive(Debug, Clone)]
pub struct UiState {
    /// The screen shown.
    pub tab: Tab,
    /// What keys mean now.
    pub mode: Mode,
    /// The `:` prompt.
    pub input: Input,
    /// Prompt lines entered, oldest first.
    pub history: Vec<String>,
    /// Position while browsing the history with Up / Down.
    pub history_pos: Option<usize>,
    /// Completions of the prompt being cycled with Tab, and the one shown.
    pub completions: Vec<String>,
    /// Index into `completions` of the one shown.
    pub completion_idx: usize,
    /// The 3D camera of the Task and Plan screens.
    pub camera: Camera,
    /// Where `0` puts the camera back: the loaded scene's centre, fitted.
    pub camera_home: Camera,
    /// The message bar.
    pub message: Option<Message>,
    /// Every message of the session, oldest first (the last [`LOG_CAP`]).
    pub log: Vec<Message>,
    /// The first line shown of the help or message overlay (an index into its lines).
    pub overlay_scroll: usize,
    /// Mirrors the application: a job (workbench action or verification) is running.
    pub job_running: bool,
    /// Mirrors the workbench: the loaded task's starts.
    pub starts: Vec<String>,
    /// Mirrors the workbench: the chosen start.
    pub start: Option<String>,
    /// Mirrors the listing: how many stored sessions there are.
    pub session_count: usize,
    /// The selected row of the session listing.
    pub session_sel: usize,
    /// Mirrors the application: records of the opened session (0: none opened).
    pub replay_len: usize,
    /// The record of the opened session shown.
    pub replay_pos: usize,
    /// Mirrors the plan: its steps (0: no plan).
    pub plan_len: usize,
    /// The step the Plan view's time slider is on.
    pub plan_cursor: usize,
    /// No actions: a stored session opened with `--replay`.
    pub read_only: bool,
    /// The parameters as the editor shows them: the workbench's, with the `set`s that are
    /// queued or running applied (the application keeps it up to date; a key that issues a
    /// `set` applies it here at once, so repeated steps add up).
    pub params: Params,
    /// The selected row of the parameter editor (an index into [`PARAMS`]).
    pub param_sel: usize,
    /// The generalization run as the Generalize screen's editor shows it: `train`, `test`
    /// and `policy` are the editor's own (they become the `generalize` action's arguments
    /// when `g` issues it); the application mirrors `task`, `seed` and `max_iterations` from
    /// the workbench (with the queued `set`s applied).
    pub generalize: GeneralizeSetup,
    /// The selected row of the Generalize screen's editor (an index into
    /// [`generalize_rows`]).
    pub gen_sel: usize,
}

impl Default for UiState {
    fn default() -> Self {
        UiState {
            tab: Tab::Task,
            mode: Mode::Normal,
            input: Input::default(),
            history: Vec::new(),
            history_pos: None,
            completions: Vec::new(),
            completion_idx: 0,
            camera: Camera::looking_at(Point3::origin()),
            camera_home: Camera::looking_at(Point3::origin()),
            message: None,
            log: Vec::new(),
            overlay_scroll: 0,
            job_running: false,
            starts: Vec::new(),
            start: None,
            session_count: 0,
            session_sel: 0,
            replay_len: 0,
            replay_pos: 0,
            plan_len: 0,
            plan_cursor: 0,
            read_only: false,
            params: Params::default(),
            param_sel: 0,
            generalize: GeneralizeSetup::default(),
            gen_sel: 0,
        }
    }
}

/// Messages the log keeps (the oldest go first).
pub const LOG_CAP: usize = 1000;

/// One line of the help overlay: a heading, or a key or command with what it does.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum HelpLine {
    /// A section's title.
    Heading(String),
    /// Keys (or a command's usage) and what they do.
    Entry(String, String),
}

/// Orbit step of one arrow key (rad).
pub const ORBIT_STEP: f64 = 0.12;
/// Zoom factor of one `+`.
pub const ZOOM_STEP: f64 = 0.8;

impl UiState {
    /// Set an informational message.
    pub fn info(&mut self, text: impl Into<String>) {
        self.say(text.into(), false);
    }

    /// Set an error message.
    pub fn error(&mut self, text: impl Into<String>) {
        self.say(text.into(), true);
    }

    fn say(&mut self, text: String, error: bool) {
        let m = Message { text, error };
        if self.log.len() == LOG_CAP {
            self.log.remove(0);
        }
        self.log.push(m.clone());
        self.message = Some(m);
    }

    /// The help overlay's lines: the keys of the screen shown, those of every screen, the
    /// commands of the language and the parameters.
    pub fn help_lines(&self) -> Vec<HelpLine> {
        let entry = |k: &str, d: &str| HelpLine::Entry(k.to_string(), d.to_string());
        let mut out = vec![HelpLine::Heading(format!("{} screen", self.tab.title()))];
        out.extend(self.screen_keys().iter().map(|(k, d)| entry(k, d)));
        out.push(HelpLine::Heading("every screen".into()));
        for (k, d) in [
            (
                "1-5, Tab",
                "screens: Task, Plan, Train, Generalize, Sessions",
            ),
            (":", "command line (Tab completes, Up/Down history)"),
            ("x, Esc", "cancel the running job"),
            ("m, :messages", "every message of the session"),
            (
                ":queue [clear]",
                "the actions waiting behind the running job (in turn; clear drops them)",
            ),
            ("?, :help [WORD]", "this help (at a command or parameter)"),
            ("q, :q", "quit (asks first while a job runs)"),
        ] {
            out.push(entry(k, d));
        }
        out.push(HelpLine::Heading("commands".into()));
        out.extend(
            command::COMMANDS
                .iter()
                .map(|c| entry(&format!(":{}", c.usage), c.doc)),
        );
        out.push(HelpLine::Heading("parameters (:set NAME VALUE)".into()));
        out.extend(PARAMS.iter().map(|p| {
            entry(
                p.name,
                &format!(
                    "{} ({}, {}, default {})",
                    p.doc,
                    p.unit,
                    p.range(),
                    p.default_value()
                ),
            )
        }));
        out
    }

    /// The help's line for `word` (a command or a parameter), if it has one.
    pub fn help_line_of(&self, word: &str) -> Option<usize> {
        let w = word.trim().to_ascii_lowercase();
        self.help_lines().iter().position(|l| match l {
            HelpLine::Entry(k, _) => {
                let k = k.trim_start_matches(':');
                k == w || k.split_whitespace().next() == Some(w.as_str())
            }
            HelpLine::Heading(_) => false,
        })
    }

    /// The keys that apply now, for the status line.
    pub fn status_keys(&self) -> &'static str {
        match self.mode {
            Mode::Command => "Enter run  Tab complete  Up/Down history  Esc close",
            Mode::Help | Mode::Messages => "↑↓ PgUp PgDn Home End scroll  any other key closes",
            Mode::ConfirmQuit => "a job is running: y quit (cancels it)  any other key stays",
            Mode::EditParam | Mode::EditSetup => "type the value  Enter set  Esc leave it as it is",
            Mode::Normal => match self.tab {
                Tab::Task => {
                    "1-5/Tab screens  s next start  arrows/hjkl orbit  +/- zoom  0 reset  : command  ? help  q quit"
                }
                Tab::Plan => {
                    "1-5/Tab screens  p plan  [ ] time  arrows/hjkl orbit  +/- zoom  0 reset  : command  ? help  q quit"
                }
                Tab::Train => {
                    "↑↓ ←→ Enter edit params  r train  n iterate  e eval  x cancel  ? help  q quit"
                }
                Tab::Generalize => {
                    "↑↓ ←→ Enter edit the run  g generalize  x cancel  1-5 screens  ? help  q quit"
                }
                Tab::Sessions if self.replay_len > 0 => {
                    "Left/Right step  Home/End  Esc close  v verify  : command  ? help  q quit"
                }
                Tab::Sessions => {
                    "Up/Down select  Enter open  v verify  r refresh  : command  ? help  q quit"
                }
            },
        }
    }

    /// The keys of the screen shown, for the `?` help: (keys, what they do).
    pub fn screen_keys(&self) -> &'static [(&'static str, &'static str)] {
        match self.tab {
            Tab::Task => &[
                ("s", "the next start of the task"),
                ("arrows, hjkl", "orbit the view about the scene's centre"),
                ("+ -", "zoom in, out"),
                ("0", "the view as on load: centred, the whole scene fitted"),
                (
                    ":task NAME|PATH",
                    "load another task (built-in name or a task.toml)",
                ),
            ],
            Tab::Plan => &[
                ("p", "plan from the chosen start (a job)"),
                ("[ ]", "time slider one step back, forward"),
                ("{ }", "time slider ten steps back, forward"),
                ("arrows, hjkl", "orbit the view; + and - zoom; 0 resets it"),
                (":set seed N", "then p: replan with another seed"),
            ],
            Tab::Train => &[
                ("Up/Down, k j", "select a parameter of the editor"),
                (
                    "Left/Right, h l",
                    "step it down, up (a choice cycles); Shift: 10 steps",
                ),
                (
                    "Enter",
                    "type a value for it (Enter sets it, Esc leaves it)",
                ),
                (
                    "r",
                    "train: from scratch to success or max_iterations (plans first)",
                ),
                ("n", "one more iLQG iteration (ilqg 1)"),
                (
                    "e",
                    "eval: the noise-free rollout of the current controller",
                ),
            ],
            Tab::Generalize => &[
                ("Up/Down, k j", "select a row of the run's editor"),
                (
                    "Left/Right, h l",
                    "step it down, up (task and policy cycle); Shift: 10 steps",
                ),
                (
                    "Enter",
                    "type a value for it (a task: a built-in name or a task.toml)",
                ),
                (
                    "g",
                    "start the run: generalize train=N test=N policy=P (a job)",
                ),
                ("x, Esc", "cancel the run"),
                (
                    "task, seed, iters",
                    "are the workbench's: changing one issues task or set",
                ),
            ],
            Tab::Sessions if self.replay_len > 0 => &[
                ("Left/Right, h l", "the previous, next recorded action"),
                ("Home End", "the first, last recorded action"),
                (
                    "v",
                    "re-verify the session (replay --verify, a job; x cancels it)",
                ),
                ("Esc", "close the session"),
            ],
            Tab::Sessions => &[
                ("Up/Down, k j", "select a stored session"),
                ("Enter", "open it: step through its recorded outcomes"),
                ("v", "re-verify it (replay --verify, a job; x cancels it)"),
                ("r", "read the listing again"),
            ],
        }
    }

    fn completions_for(&self, value: &str) -> Vec<String> {
        let lead = value.trim_start();
        if let Some(rest) = lead
            .strip_prefix("start ")
            .or_else(|| lead.strip_prefix("START "))
        {
            let rest = rest.trim_start();
            return self
                .starts
                .iter()
                .filter(|s| s.starts_with(rest))
                .map(|s| format!("start {s}"))
                .collect();
        }
        command::complete(value)
    }

    fn set_input(&mut self, text: &str) {
        self.input = Input::new(text.to_string());
    }
}

/// Handle one key: update the UI state and say what the application must do.
pub fn on_key(ui: &mut UiState, key: KeyEvent) -> Vec<UiCommand> {
    if key.kind == KeyEventKind::Release {
        return Vec::new();
    }
    let ctrl = key.modifiers.contains(KeyModifiers::CONTROL);
    if ctrl && key.code == KeyCode::Char('c') {
        return quit_or_confirm(ui);
    }
    match ui.mode {
        Mode::Help => {
            let n = ui.help_lines().len();
            overlay_key(ui, key, n);
            Vec::new()
        }
        Mode::Messages => {
            let n = ui.log.len();
            overlay_key(ui, key, n);
            Vec::new()
        }
        Mode::ConfirmQuit => {
            ui.mode = Mode::Normal;
            if matches!(key.code, KeyCode::Char('y') | KeyCode::Char('Y')) {
                vec![UiCommand::Quit]
            } else {
                ui.info("not quitting; the job goes on");
                Vec::new()
            }
        }
        Mode::Command => command_key(ui, key),
        Mode::EditParam => edit_key(ui, key),
        Mode::EditSetup => setup_edit_key(ui, key),
        Mode::Normal => normal_key(ui, key),
    }
}

/// A key on the help or the message overlay of `n` lines: the arrows, j and k, the page
/// keys, Home and End scroll it; any other key closes it.
fn overlay_key(ui: &mut UiState, key: KeyEvent, n: usize) {
    let last = n.saturating_sub(1);
    let s = ui.overlay_scroll.min(last);
    ui.overlay_scroll = match key.code {
        KeyCode::Up | KeyCode::Char('k') => s.saturating_sub(1),
        KeyCode::Down | KeyCode::Char('j') => (s + 1).min(last),
        KeyCode::PageUp => s.saturating_sub(10),
        KeyCode::PageDown => (s + 10).min(last),
        KeyCode::Home => 0,
        KeyCode::End => last,
        _ => {
            ui.mode = Mode::Normal;
            s
        }
    };
}

/// Open the message log at its newest messages.
fn open_messages(ui: &mut UiState) {
    ui.mode = Mode::Messages;
    ui.overlay_scroll = ui.log.len().saturating_sub(1);
}

/// Open the help, at the line of `word` when it names a command or parameter.
fn open_help(ui: &mut UiState, word: Option<&str>) {
    ui.mode = Mode::Help;
    ui.overlay_scroll = 0;
    if let Some(w) = word {
        match ui.help_line_of(w) {
            Some(i) => ui.overlay_scroll = i,
            None => {
                ui.mode = Mode::Normal;
                ui.error(format!(
                    "no command or parameter `{w}`: `:help` lists them all"
                ));
            }
        }
    }
}

fn quit_or_confirm(ui: &mut UiState) -> Vec<UiCommand> {
    if ui.job_running {
        ui.mode = Mode::ConfirmQuit;
        Vec::new()
    } else {
        vec![UiCommand::Quit]
    }
}

fn command_key(ui: &mut UiState, key: KeyEvent) -> Vec<UiCommand> {
    match key.code {
        KeyCode::Esc => {
            ui.mode = Mode::Normal;
            ui.completions.clear();
            Vec::new()
        }
        KeyCode::Enter => {
            let text = ui.input.value().trim().to_string();
            ui.input.reset();
            ui.mode = Mode::Normal;
            ui.completions.clear();
            ui.history_pos = None;
            if text.is_empty() {
                return Vec::new();
            }
            if ui.history.last() != Some(&text) {
                ui.history.push(text.clone());
            }
            prompt_line(ui, &text)
        }
        KeyCode::Tab => {
            let current = ui.input.value().to_string();
            let cycling = ui.completions.get(ui.completion_idx) == Some(&current);
            if cycling && ui.completions.len() > 1 {
                ui.completion_idx = (ui.completion_idx + 1) % ui.completions.len();
            } else {
                ui.completions = ui.completions_for(&current);
                ui.completion_idx = 0;
            }
            match ui.completions.get(ui.completion_idx).cloned() {
                Some(c) => ui.set_input(&c),
                None => ui.info(format!("no completion of `{}`", current.trim())),
            }
            Vec::new()
        }
        KeyCode::Up | KeyCode::Down => {
            if ui.history.is_empty() {
                return Vec::new();
            }
            let last = ui.history.len() - 1;
            let pos = match (ui.history_pos, key.code == KeyCode::Up) {
                (None, true) => Some(last),
                (None, false) => None,
                (Some(p), true) => Some(p.saturating_sub(1)),
                (Some(p), false) if p < last => Some(p + 1),
                (Some(_), false) => None,
            };
            ui.history_pos = pos;
            let text = pos.map(|p| ui.history[p].clone()).unwrap_or_default();
            ui.set_input(&text);
            Vec::new()
        }
        KeyCode::Backspace if ui.input.value().is_empty() => {
            ui.mode = Mode::Normal;
            Vec::new()
        }
        _ => {
            ui.input.handle_event(&Event::Key(key));
            ui.completions.clear();
            Vec::new()
        }
    }
}

/// A line typed at the `:` prompt: the TUI's own words (`q`, `quit`, `tab NAME`), else a
/// command of the workbench's language. The editors' ways to quit work too (`:wq`, `:x`,
/// `:qa`, `exit`: the session is written as it goes, so they all mean `q`; `:q!` quits without
/// asking, cancelling a running job).
fn prompt_line(ui: &mut UiState, text: &str) -> Vec<UiCommand> {
    let lower = text.to_ascii_lowercase();
    if matches!(
        lower.as_str(),
        "q" | "quit" | "exit" | "wq" | "x" | "qa" | "wqa" | "xa"
    ) {
        return quit_or_confirm(ui);
    }
    if matches!(lower.as_str(), "q!" | "qa!" | "quit!") {
        return vec![UiCommand::Quit];
    }
    if lower == "cancel" {
        return vec![UiCommand::CancelJob];
    }
    if lower == "queue" {
        return vec![UiCommand::ShowQueue];
    }
    if matches!(lower.as_str(), "queue clear" | "clear") {
        return vec![UiCommand::ClearQueue];
    }
    if matches!(lower.as_str(), "messages" | "msgs" | "log") {
        open_messages(ui);
        return Vec::new();
    }
    if lower == "help" || lower.starts_with("help ") {
        let word = lower
            .strip_prefix("help")
            .map(str::trim)
            .filter(|w| !w.is_empty());
        open_help(ui, word);
        return Vec::new();
    }
    if let Some(name) = lower.strip_prefix("tab ") {
        match Tab::ALL
            .iter()
            .find(|t| t.title().to_ascii_lowercase().starts_with(name.trim()))
        {
            Some(t) => ui.tab = *t,
            None => ui.error(format!(
                "no tab `{}`: task, plan, train, generalize, sessions",
                name.trim()
            )),
        }
        return Vec::new();
    }
    match command::parse_line(1, text) {
        Ok(Some(a)) => vec![UiCommand::Apply(a)],
        Ok(None) => Vec::new(),
        Err(e) => {
            ui.error(e.to_string());
            Vec::new()
        }
    }
}

fn normal_key(ui: &mut UiState, key: KeyEvent) -> Vec<UiCommand> {
    ui.message = None;
    match key.code {
        KeyCode::Char(c @ '1'..='5') => {
            ui.tab = Tab::ALL[(c as u8 - b'1') as usize];
            return Vec::new();
        }
        KeyCode::Tab => {
            ui.tab = Tab::ALL[(ui.tab.index() + 1) % Tab::ALL.len()];
            return Vec::new();
        }
        KeyCode::BackTab => {
            ui.tab = Tab::ALL[(ui.tab.index() + Tab::ALL.len() - 1) % Tab::ALL.len()];
            return Vec::new();
        }
        KeyCode::Char('?') => {
            open_help(ui, None);
            return Vec::new();
        }
        KeyCode::Char('m') => {
            open_messages(ui);
            return Vec::new();
        }
        KeyCode::Char(':') => {
            ui.mode = Mode::Command;
            ui.input.reset();
            ui.completions.clear();
            ui.history_pos = None;
            return Vec::new();
        }
        KeyCode::Char('q') => return quit_or_confirm(ui),
        KeyCode::Esc if ui.job_running && !(ui.tab == Tab::Sessions && ui.replay_len > 0) => {
            return vec![UiCommand::CancelJob];
        }
        KeyCode::Char('x') => return vec![UiCommand::CancelJob],
        _ => {}
    }
    match ui.tab {
        Tab::Task | Tab::Plan => view_key(ui, key),
        Tab::Train => train_key(ui, key),
        Tab::Generalize => generalize_key(ui, key),
        Tab::Sessions => sessions_key(ui, key),
    }
}

fn view_key(ui: &mut UiState, key: KeyEvent) -> Vec<UiCommand> {
    match key.code {
        KeyCode::Left | KeyCode::Char('h') => ui.camera.orbit(-ORBIT_STEP, 0.0),
        KeyCode::Right | KeyCode::Char('l') => ui.camera.orbit(ORBIT_STEP, 0.0),
        KeyCode::Up | KeyCode::Char('k') => ui.camera.orbit(0.0, ORBIT_STEP),
        KeyCode::Down | KeyCode::Char('j') => ui.camera.orbit(0.0, -ORBIT_STEP),
        KeyCode::Char('+') | KeyCode::Char('=') => ui.camera.zoom(ZOOM_STEP),
        KeyCode::Char('-') => ui.camera.zoom(1.0 / ZOOM_STEP),
        KeyCode::Char('0') => ui.camera = ui.camera_home,
        KeyCode::Char('s') if ui.tab == Tab::Task => {
            if ui.starts.is_empty() {
                ui.error("no task loaded: `:task NAME` first");
                return Vec::new();
            }
            let next = match ui
                .start
                .as_ref()
                .and_then(|s| ui.starts.iter().position(|x| x == s))
            {
                Some(i) => (i + 1) % ui.starts.len(),
                None => 0,
            };
            return vec![UiCommand::Apply(Action::SetStart {
                start: ui.starts[next].clone(),
            })];
        }
        KeyCode::Char('p') if ui.tab == Tab::Plan => {
            return vec![UiCommand::Apply(Action::Plan)];
        }
        KeyCode::Char('{') if ui.tab == Tab::Plan => {
            ui.plan_cursor = ui.plan_cursor.saturating_sub(10)
        }
        KeyCode::Char('}') if ui.tab == Tab::Plan => {
            ui.plan_cursor = (ui.plan_cursor + 10).min(ui.plan_len.saturating_sub(1))
        }
        KeyCode::Char('[') if ui.tab == Tab::Plan => {
            ui.plan_cursor = ui.plan_cursor.saturating_sub(1)
        }
        KeyCode::Char(']') if ui.tab == Tab::Plan => {
            ui.plan_cursor = (ui.plan_cursor + 1).min(ui.plan_len.saturating_sub(1))
        }
        _ => {}
    }
    Vec::new()
}

/// The Train screen: the parameter editor and the training keys.
fn train_key(ui: &mut UiState, key: KeyEvent) -> Vec<UiCommand> {
    match key.code {
        KeyCode::Up | KeyCode::Char('k') => ui.param_sel = ui.param_sel.saturating_sub(1),
        KeyCode::Down | KeyCode::Char('j') => {
            ui.param_sel = (ui.param_sel + 1).min(PARAMS.len() - 1)
        }
        KeyCode::Home => ui.param_sel = 0,
        KeyCode::End => ui.param_sel = PARAMS.len() - 1,
        KeyCode::Left | KeyCode::Char('h') | KeyCode::Right | KeyCode::Char('l') => {
            let info = &PARAMS[ui.param_sel.min(PARAMS.len() - 1)];
            let Ok(current) = ui.params.get(info.name) else {
                return Vec::new();
            };
            return step_row(ui, key, (info, current), set_param);
        }
        KeyCode::Enter => {
            let info = &PARAMS[ui.param_sel.min(PARAMS.len() - 1)];
            let text = ui
                .params
                .get(info.name)
                .map(|v| v.to_string())
                .unwrap_or_default();
            ui.set_input(&text);
            ui.mode = Mode::EditParam;
        }
        KeyCode::Char('r') => {
            return vec![UiCommand::Apply(Action::train(None, None))];
        }
        KeyCode::Char('n') => return vec![UiCommand::Apply(Action::ilqg(1))],
        KeyCode::Char('e') => return vec![UiCommand::Apply(Action::Eval)],
        _ => {}
    }
    Vec::new()
}

/// Typing a parameter value: Enter checks it as the workbench does and issues the `set`.
fn edit_key(ui: &mut UiState, key: KeyEvent) -> Vec<UiCommand> {
    let parse = |ui: &UiState, text: &str| {
        let info = &PARAMS[ui.param_sel.min(PARAMS.len() - 1)];
        // The workbench's own message (name, value, range, unit) on a bad value.
        let v = info.parse_value(text).map_err(|e| e.to_string())?;
        Ok((info.name, v, ui.params.get(info.name).ok()))
    };
    value_prompt_key(ui, key, parse, set_param)
}

/// A value typed at a prompt: the name of what it sets, the value, and the current value if
/// there is one.
type PromptValue = (&'static str, ParamValue, Option<ParamValue>);

/// Typing a value at a prompt: Esc leaves it as it is; Enter reads the text with `parse`,
/// closes the prompt and `apply`s the value unless it is the current one already; a message
/// from `parse` is shown and the prompt stays open to correct it.
fn value_prompt_key(
    ui: &mut UiState,
    key: KeyEvent,
    parse: impl FnOnce(&UiState, &str) -> Result<PromptValue, String>,
    apply: fn(&mut UiState, &str, ParamValue) -> Vec<UiCommand>,
) -> Vec<UiCommand> {
    match key.code {
        KeyCode::Esc => {
            ui.mode = Mode::Normal;
            ui.input.reset();
        }
        KeyCode::Enter => {
            let text = ui.input.value().trim().to_string();
            match parse(ui, &text) {
                Ok((name, v, current)) => {
                    ui.mode = Mode::Normal;
                    ui.input.reset();
                    if current.as_ref() != Some(&v) {
                        return apply(ui, name, v);
                    }
                    ui.info(format!("{name} is {v} already"));
                }
                Err(e) => ui.error(e),
            }
        }
        _ => {
            ui.input.handle_event(&Event::Key(key));
        }
    }
    Vec::new()
}

/// Left or Right (h, l) on an editor row holding `current`: one step of its value (ten with
/// Shift) `apply`d, or a message when it is at that end of its range already.
fn step_row(
    ui: &mut UiState,
    key: KeyEvent,
    (info, current): (&ParamInfo, ParamValue),
    apply: fn(&mut UiState, &str, ParamValue) -> Vec<UiCommand>,
) -> Vec<UiCommand> {
    let up = matches!(key.code, KeyCode::Right | KeyCode::Char('l'));
    let shift = key.modifiers.contains(KeyModifiers::SHIFT);
    let next = step_value(&info.kind, &current, up, if shift { 10 } else { 1 });
    if next == current {
        ui.info(format!(
            "{} is at the {} of {}",
            info.name,
            if up { "top" } else { "bottom" },
            info.range()
        ));
        return Vec::new();
    }
    apply(ui, info.name, next)
}

/// Issue `set NAME VALUE` and show the value at once (the application confirms or reverts
/// it when the workbench has run the action).
fn set_param(ui: &mut UiState, name: &str, value: ParamValue) -> Vec<UiCommand> {
    // A value out of range is not shown (the workbench says why, and records the error).
    let _ = ui.params.set(name, &value);
    vec![UiCommand::Apply(Action::SetParam {
        name: name.to_string(),
        value,
    })]
}

/// One step of a parameter's value, `times` steps at once, kept in its range. Whole numbers
/// step by 1; real numbers by half of their decade (50 -> 55, 0.2 -> 0.25, 1e-5 -> 1.5e-5),
/// rounded to that step so repeated steps land on round values; a choice cycles.
pub fn step_value(kind: &ParamKind, v: &ParamValue, up: bool, times: u32) -> ParamValue {
    match (kind, v) {
        (ParamKind::Integer { min, max, .. }, ParamValue::Integer(i)) => {
            let t = times as u64;
            ParamValue::Integer(if up {
                i.saturating_add(t).min(*max)
            } else {
                i.saturating_sub(t).max(*min)
            })
        }
        (ParamKind::Real { min, max, .. }, ParamValue::Real(x)) => {
            let mut x = *x;
            for _ in 0..times {
                x = real_step(x, *min, *max, up);
            }
            ParamValue::Real(x)
        }
        (ParamKind::Real { .. }, ParamValue::Integer(i)) => {
            step_value(kind, &ParamValue::Real(*i as f64), up, times)
        }
        (ParamKind::Choice { choices, .. }, ParamValue::Choice(c)) => {
            let n = choices.len();
            let i = choices.iter().position(|x| x == c).unwrap_or(0);
            let j = if up {
                (i + times as usize) % n
            } else {
                (i + n * times as usize - times as usize) % n
            };
            ParamValue::Choice(choices[j].to_string())
        }
        _ => v.clone(),
    }
}

fn real_step(x: f64, min: f64, max: f64, up: bool) -> f64 {
    // The step is half the decade of the value (of the value just below it going down, so
    // 10 steps down to 9.5, not to 5); from 0 it is a hundredth of the range's top decade.
    let probe = if up { x } else { x * (1.0 - 1e-9) };
    let step = if probe.abs() > 0.0 && probe.is_finite() {
        10f64.powf(probe.abs().log10().floor()) / 2.0
    } else {
        10f64.powf((max.abs().max(min.abs()) / 100.0).log10().floor())
    };
    let next = if up { x + step } else { x - step };
    let digits = (-(step.log10().floor()) as i32 + 1).clamp(0, 15) as usize;
    let rounded = format!("{:.*}", digits, (next / step).round() * step)
        .parse::<f64>()
        .unwrap_or(next);
    if rounded < min {
        // Going below the range: its bottom, unless that is where the value is (then 0 is
        // not a step for a range that starts above it).
        min
    } else {
        rounded.min(max)
    }
}

/// The task row of the Generalize screen's editor: a built-in task (a path is typed with
/// Enter). The workbench's: a change loads the task with `task NAME`.
pub const GEN_TASK: ParamInfo = ParamInfo {
    name: "task",
    unit: "-",
    kind: ParamKind::Choice {
        choices: crate::task::BUILTIN_TASKS,
        default: "u_shape",
    },
    doc: "the task the run is on: the workbench's (a change loads it with `task NAME`); Enter types a built-in name or the path of a task.toml",
};

/// The training placements row of the Generalize screen's editor (the range of the
/// command language's `generalize train=N`).
pub const GEN_TRAIN: ParamInfo = ParamInfo {
    name: "train",
    unit: "placements",
    kind: ParamKind::Integer {
        min: 1,
        max: 1000,
        default: 10,
    },
    doc: "training placements: an iLQG teacher on each, cloned into the network (the paper: 10)",
};

/// The test placements row of the Generalize screen's editor (`generalize test=N`).
pub const GEN_TEST: ParamInfo = ParamInfo {
    name: "test",
    unit: "placements",
    kind: ParamKind::Integer {
        min: 0,
        max: 1000,
        default: 20,
    },
    doc: "test placements: unseen in training, only the network runs there (the paper: 20)",
};

/// The policy row of the Generalize screen's editor (`generalize policy=P`).
pub const GEN_POLICY: ParamInfo = ParamInfo {
    name: "policy",
    unit: "-",
    kind: ParamKind::Choice {
        choices: &["attention", "mlp", "both"],
        default: "attention",
    },
    doc: "the network cloned and evaluated: the attention network, the MLP, or both (Table III's columns)",
};

fn workbench_row(name: &str) -> &'static ParamInfo {
    PARAMS.iter().find(|p| p.name == name).unwrap_or(&PARAMS[0])
}

/// The rows of the Generalize screen's editor, in order: the task, the run's own train, test
/// and policy, and the workbench's seed, max_iterations (iLQG iterations per placement),
/// pretrain (auxiliary placements), pretrain_goals (where their references end) and dagger
/// (data-aggregation rounds after cloning).
pub fn generalize_rows() -> [&'static ParamInfo; 9] {
    [
        &GEN_TASK,
        &GEN_TRAIN,
        &GEN_TEST,
        &GEN_POLICY,
        workbench_row("seed"),
        workbench_row("max_iterations"),
        workbench_row("pretrain"),
        workbench_row("pretrain_goals"),
        workbench_row("dagger"),
    ]
}

/// The value row `i` of the Generalize screen's editor shows.
pub fn generalize_value(ui: &UiState, i: usize) -> ParamValue {
    let rows = generalize_rows();
    let g = &ui.generalize;
    match rows[i.min(rows.len() - 1)].name {
        "task" => ParamValue::Choice(g.task.clone()),
        "train" => ParamValue::Integer(g.train),
        "test" => ParamValue::Integer(g.test),
        "policy" => ParamValue::Choice(g.policy.clone()),
        name => ui.params.get(name).unwrap_or(ParamValue::Integer(0)),
    }
}

/// The `generalize` action the Generalize screen's editor describes.
pub fn generalize_action(ui: &UiState) -> Action {
    Action::generalize(
        ui.generalize.train,
        ui.generalize.test,
        ui.generalize.policy.clone(),
    )
}

/// The Generalize screen: the run's editor and `g`.
fn generalize_key(ui: &mut UiState, key: KeyEvent) -> Vec<UiCommand> {
    let rows = generalize_rows();
    let sel = ui.gen_sel.min(rows.len() - 1);
    match key.code {
        KeyCode::Up | KeyCode::Char('k') => ui.gen_sel = sel.saturating_sub(1),
        KeyCode::Down | KeyCode::Char('j') => ui.gen_sel = (sel + 1).min(rows.len() - 1),
        KeyCode::Home => ui.gen_sel = 0,
        KeyCode::End => ui.gen_sel = rows.len() - 1,
        KeyCode::Left | KeyCode::Char('h') | KeyCode::Right | KeyCode::Char('l') => {
            let current = generalize_value(ui, sel);
            return step_row(ui, key, (rows[sel], current), set_generalize);
        }
        KeyCode::Enter => {
            let text = generalize_value(ui, sel).to_string();
            ui.set_input(&text);
            ui.mode = Mode::EditSetup;
        }
        KeyCode::Char('g') => return vec![UiCommand::Apply(generalize_action(ui))],
        _ => {}
    }
    Vec::new()
}

/// A new value for a row of the Generalize screen's editor: the run's own rows change the
/// editor (the action `g` issues carries them); the task and the workbench's parameters
/// issue `task NAME` or `set NAME VALUE`.
fn set_generalize(ui: &mut UiState, name: &str, value: ParamValue) -> Vec<UiCommand> {
    let g = &mut ui.generalize;
    match (name, value) {
        ("task", ParamValue::Choice(task)) => {
            g.task = task.clone();
            vec![UiCommand::Apply(Action::LoadTask { task })]
        }
        ("train", ParamValue::Integer(n)) => {
            g.train = n;
            ui.info(format!("the run: {n} training placements (g starts it)"));
            Vec::new()
        }
        ("test", ParamValue::Integer(n)) => {
            g.test = n;
            ui.info(format!("the run: {n} test placements (g starts it)"));
            Vec::new()
        }
        ("policy", ParamValue::Choice(p)) => {
            ui.info(format!("the run: policy {p} (g starts it)"));
            ui.generalize.policy = p;
            Vec::new()
        }
        (name, value) => set_param(ui, name, value),
    }
}

/// Typing a value for a row of the Generalize screen's editor: Enter checks its range and
/// applies it (a task is any name or path: the workbench checks it when it loads it).
fn setup_edit_key(ui: &mut UiState, key: KeyEvent) -> Vec<UiCommand> {
    let parse = |ui: &UiState, text: &str| {
        let rows = generalize_rows();
        let sel = ui.gen_sel.min(rows.len() - 1);
        let info = rows[sel];
        let v = if info.name != "task" {
            info.parse_value(text).map_err(|e| e.to_string())?
        } else if text.is_empty() {
            return Err(
                "task: type a built-in name (peg, gear, u_shape) or a task.toml path".to_string(),
            );
        } else {
            ParamValue::Choice(text.to_string())
        };
        Ok((info.name, v, Some(generalize_value(ui, sel))))
    };
    value_prompt_key(ui, key, parse, set_generalize)
}

fn sessions_key(ui: &mut UiState, key: KeyEvent) -> Vec<UiCommand> {
    if ui.replay_len > 0 {
        match key.code {
            KeyCode::Left | KeyCode::Char('h') | KeyCode::Up | KeyCode::Char('k') => {
                ui.replay_pos = ui.replay_pos.saturating_sub(1)
            }
            KeyCode::Right | KeyCode::Char('l') | KeyCode::Down | KeyCode::Char('j') => {
                ui.replay_pos = (ui.replay_pos + 1).min(ui.replay_len - 1)
            }
            KeyCode::Home => ui.replay_pos = 0,
            KeyCode::End => ui.replay_pos = ui.replay_len - 1,
            KeyCode::Esc | KeyCode::Backspace => {
                ui.replay_len = 0;
                ui.replay_pos = 0;
            }
            KeyCode::Char('v') if ui.session_count > 0 => {
                return vec![UiCommand::VerifySession(ui.session_sel)];
            }
            _ => {}
        }
        return Vec::new();
    }
    match key.code {
        KeyCode::Up | KeyCode::Char('k') => ui.session_sel = ui.session_sel.saturating_sub(1),
        KeyCode::Down | KeyCode::Char('j') => {
            ui.session_sel = (ui.session_sel + 1).min(ui.session_count.saturating_sub(1))
        }
        KeyCode::Home => ui.session_sel = 0,
        KeyCode::End => ui.session_sel = ui.session_count.saturating_sub(1),
        KeyCode::Enter if ui.session_count > 0 => {
            return vec![UiCommand::OpenSession(ui.session_sel)];
        }
        KeyCode::Char('v') if ui.session_count > 0 => {
            return vec![UiCommand::VerifySession(ui.session_sel)];
        }
        KeyCode::Char('r') => return vec![UiCommand::RefreshSessions],
        _ => {}
    }
    Vec::new()
}
